"""Motion-capture simulator: vrpn_client_ros-shaped poses of simulated targets and robots.

Publishes ``<topic_prefix>/<body>/pose`` (geometry_msgs/PoseStamped, frame
``vicon.frame_id``) for every target body and every robot's ``vicon_body``, at
``t_k = start_time + k dt`` (stamped exactly so), from the scenario's truth simulation
(seeded; hardware targets drive straight, then turn right by a random angle). Robot
bodies stand still at ``(3 i, -3)``.

Private parameters: ``~scenario`` (required), ``~seed`` (int, 0), ``~start_time`` (float
s, 0 = the next multiple of dt), ``~duration`` (float s, steps x dt of the scenario),
``~topic_prefix`` (scenario's).
"""
import math

import rospy
from geometry_msgs.msg import PoseStamped

from ..engine import Kind
from ..engine.errors import FgddfError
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
    frame = sc.vicon.frame_id
    bodies = []
    for v in sc.global_variables:
        if v.kind is Kind.TARGET:
            pos = list(sc.specs[v].position)
            bodies.append((sc.vicon.bodies[v], v, pos))
    pubs = {b: rospy.Publisher("%s/%s/pose" % (prefix, b), PoseStamped, queue_size=10) for b, _, _ in bodies}
    robots = [(i, rb.vicon_body) for i, rb in enumerate(sc.robots.values()) if rb.vicon_body]
    for _, b in robots:
        pubs[b] = rospy.Publisher("%s/%s/pose" % (prefix, b), PoseStamped, queue_size=10)
    while rospy.get_rostime().to_sec() == 0 and not rospy.is_shutdown():
        rospy.sleep(0.01)
    if not start:
        start = math.ceil(rospy.get_rostime().to_sec() / sc.dt) * sc.dt
    rospy.loginfo("mocap simulator: %d target bodies, %d robot bodies, start %.3f, %d steps, seed %d"
                  % (len(bodies), len(robots), start, steps, seed))
    k = max(0, int(math.ceil((rospy.get_rostime().to_sec() - start) / sc.dt)))
    while not rospy.is_shutdown() and k < steps:
        t = start + k * sc.dt
        try:
            rospy.sleep(max(0.0, t - rospy.get_rostime().to_sec()))
        except (rospy.ROSInterruptException, rospy.ROSTimeMovedBackwardsException):
            break
        for b, v, pos in bodies:
            x = rec.truth[v][k]
            msg = PoseStamped()
            msg.header = convert.header(t, frame)
            msg.pose.position.x, msg.pose.position.y = float(x[pos[0]]), float(x[pos[1]])
            if v.dim == 4:   # heading from the velocity, as a yaw quaternion
                yaw = math.atan2(x[3], x[1])
                msg.pose.orientation.z, msg.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
            else:
                msg.pose.orientation.w = 1.0
            pubs[b].publish(msg)
        for i, b in robots:
            msg = PoseStamped()
            msg.header = convert.header(t, frame)
            msg.pose.position.x, msg.pose.position.y = 3.0 * i, -3.0
            msg.pose.orientation.w = 1.0
            pubs[b].publish(msg)
        k += 1
    rospy.loginfo("mocap simulator: done after %d steps" % k)
