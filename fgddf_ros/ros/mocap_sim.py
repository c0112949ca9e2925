"""Motion-capture simulator: vrpn_client_ros-shaped poses of simulated targets and robots.

Publishes ``<topic_prefix>/<body>/pose`` (geometry_msgs/PoseStamped, frame
``vicon.frame_id``) for every target body and every robot's ``vicon_body``, at
``t_k = start_time + k dt`` (stamped exactly so), from the scenario's truth simulation
(seeded; hardware targets drive straight, then turn right by a random angle). Robot
bodies stand still at ``(3 i, -3)``, but a robot with a pose variable (the nonlinear scenarios) moves with its
simulated pose, yaw included. With ``truth.mocap_outliers.radius`` > 0 a target near a
robot is sometimes published at the robot's position (:mod:`fgddf_ros.sim.mocap`), and the clean
truth goes to ``/mocap_truth/<body>/pose`` for the evaluation.

Private parameters: ``~scenario`` (required), ``~seed`` (int, 0), ``~start_time`` (float
s, 0 = the next multiple of dt), ``~duration`` (float s, steps x dt of the scenario),
``~topic_prefix`` (scenario's). With ``truth.mocap_outliers.topic_prefix`` the confused poses are
published there and the scenario's prefix carries the clean ones (one robot's motion capture
goes wrong, the others' does not).

Odometry and controls (:mod:`fgddf_ros.sim.odometry`), published right after the poses of step
``k + 1`` and stamped ``t_{k+1}``, for the interval ``(t_k, t_{k+1}]``:

- every robot whose pose variable has a bicycle or unicycle dynamics: ``/<robot>/odom``
  (nav_msgs/Odometry, ``header.frame_id`` ``<robot>/odom``, ``child_frame_id``
  ``<robot>/base_link``) with its body velocities ``twist.twist.linear.x`` = v and
  ``twist.twist.angular.z`` = omega (a bicycle's ``v tan(phi) / L``), plus zero-mean Gaussian
  noise of standard deviations ``truth.robots.odometry_std: [sigma_v, sigma_omega]`` (default
  ``[0, 0]``); ``twist.covariance`` holds ``sigma_v^2`` at [0] and ``sigma_omega^2`` at [35],
  0 elsewhere. ``pose`` is the pose dead-reckoned from the published velocities in the
  ``<robot>/odom`` frame (the robot's pose at step 0); its covariance is left 0 (not estimated).
- every ``controlled_position`` target: ``<topic_prefix>/<body>/twist``
  (geometry_msgs/TwistStamped, frame ``vicon.frame_id``) with ``twist.linear.x, .y`` = its known
  displacement of the step / dt (world frame, exact).
"""
import math

import rospy
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import Odometry

from ..engine.errors import FgddfError
from ..sim.mocap import TRUTH_PREFIX, mocap_frames
from ..sim.odometry import base_frame, odom_frame, odom_topic, simulated_odometry, twist_topic
from ..sim.recording import simulate
from . import convert, params

NODE = "fgddf_mocap_sim"


def main():
    rospy.init_node(NODE)
    try:
        sc = params.scenario()
        seed = int(params.number("seed", 0))
        start = params.number("start_time", 0.0, low=0.0)
        duration = params.number("duration", sc.steps * sc.dt, 0.0)
        prefix = params.get("topic_prefix", sc.vicon.topic_prefix)
    except (params.ParamError, FgddfError) as e:
        params.fail(rospy.get_name(), e)
    steps = int(math.ceil(duration / sc.dt)) + 1
    rec = simulate(sc, seed, steps=steps)
    fr = mocap_frames(sc, rec)
    odo = simulated_odometry(sc, rec)
    frame = sc.vicon.frame_id
    bodies = [b for b, _, _ in fr.targets] + [b for b, _ in fr.robots]
    pubs = {b: rospy.Publisher("%s/%s/pose" % (prefix, b), PoseStamped, queue_size=10) for b in bodies}
    inject = sc.truth.mocap_outliers.radius > 0.0
    alt = sc.truth.mocap_outliers.topic_prefix if inject else ""
    # with truth.mocap_outliers.topic_prefix the confusions go there only; the scenario's prefix is clean
    alt_pubs = {b: rospy.Publisher("%s/%s/pose" % (alt, b), PoseStamped, queue_size=10) for b in bodies} if alt else {}
    truth_pubs = {b: rospy.Publisher("%s/%s/pose" % (TRUTH_PREFIX, b), PoseStamped, queue_size=10)
                  for b in bodies} if inject else {}
    odom_pubs = [(o, rospy.Publisher(odom_topic(o.robot), Odometry, queue_size=10)) for o in odo.robots]
    twist_pubs = [(tw, rospy.Publisher(twist_topic(prefix, tw.body), TwistStamped, queue_size=10))
                  for tw in odo.targets]
    while rospy.get_rostime().to_sec() == 0 and not rospy.is_shutdown():
        rospy.sleep(0.01)
    if not start:
        start = math.ceil(rospy.get_rostime().to_sec() / sc.dt) * sc.dt
    rospy.loginfo("mocap simulator: %d target bodies, %d robot bodies, start %.3f, %d steps, seed %d%s"
                  % (len(fr.targets), len(fr.robots), start, steps, seed,
                     ", %d marker confusions within %g m of a robot (clean truth on %s)"
                     % (fr.outliers, sc.truth.mocap_outliers.radius, TRUTH_PREFIX) if inject else ""))
    k = max(0, int(math.ceil((rospy.get_rostime().to_sec() - start) / sc.dt)))
    while not rospy.is_shutdown() and k < steps:
        t = start + k * sc.dt
        try:
            rospy.sleep(max(0.0, t - rospy.get_rostime().to_sec()))
        except (rospy.ROSInterruptException, rospy.ROSTimeMovedBackwardsException):
            break
        for b in bodies:
            yaw = None if fr.yaw[b] is None else float(fr.yaw[b][k])
            if alt:
                pubs[b].publish(_pose(t, frame, fr.truth[b][k], yaw))
                alt_pubs[b].publish(_pose(t, frame, fr.published[b][k], yaw))
            else:
                pubs[b].publish(_pose(t, frame, fr.published[b][k], yaw))
            if inject:
                truth_pubs[b].publish(_pose(t, frame, fr.truth[b][k], yaw))
        if 1 <= k <= odo.steps:   # the interval (t_{k-1}, t_k], stamped t_k with the poses of step k
            for o, pub in odom_pubs:
                pub.publish(_odometry(t, o, k - 1))
            for tw, pub in twist_pubs:
                pub.publish(_twist(t, frame, tw.velocity[k - 1]))
        k += 1
    rospy.loginfo("mocap simulator: done after %d steps" % k)


def _pose(t, frame, xy, yaw):
    """A PoseStamped at ``xy``, heading ``yaw`` (None: identity) as a yaw quaternion."""
    msg = PoseStamped()
    msg.header = convert.header(t, frame)
    msg.pose.position.x, msg.pose.position.y = float(xy[0]), float(xy[1])
    if yaw is None:
        msg.pose.orientation.w = 1.0
    else:
        msg.pose.orientation.z, msg.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return msg


def _odometry(t, o, i):
    """Sample ``i`` of :class:`~fgddf_ros.sim.odometry.RobotOdometry` ``o`` as a Jackal's
    nav_msgs/Odometry stamped ``t``: body velocities, their covariance, the dead-reckoned pose."""
    msg = Odometry()
    msg.header = convert.header(t, odom_frame(o.robot))
    msg.child_frame_id = base_frame(o.robot)
    x, y, yaw = (float(a) for a in o.pose[i + 1])
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    msg.twist.twist.linear.x = float(o.v[i])
    msg.twist.twist.angular.z = float(o.omega[i])
    msg.twist.covariance = o.covariance
    return msg


def _twist(t, frame, velocity):
    """A TwistStamped stamped ``t`` with the world-frame ``velocity`` [vx, vy]."""
    msg = TwistStamped()
    msg.header = convert.header(t, frame)
    msg.twist.linear.x, msg.twist.linear.y = float(velocity[0]), float(velocity[1])
    return msg
