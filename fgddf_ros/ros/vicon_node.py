"""Vicon-style measurement node: motion-capture poses in, a robot's measurements out.

Subscribes to ``<topic_prefix>/<body>/pose`` (geometry_msgs/PoseStamped, as published by
vrpn_client_ros; remap as needed) for the robot's targets and its own body, and
publishes on ``measurements`` (fgddf_ros/Measurement), stamped with the pose time:

* relative target measurements :math:`y = [x_t, y_t] + s + v` for each ``biased_position``
  sensor, on each pose of the target body;
* landmark measurements :math:`m = s + v` for each ``bias`` sensor, on each pose of the
  robot's own body (``robots.<robot>.vicon_body``), or every dt if it has none.

``s`` is the robot's true bias (``variables.<S>.truth`` in the scenario) and
:math:`v \\sim \\mathcal N(0, R)` with the sensor's R (seeded).

Private parameters: ``~scenario`` (required), ``~robot`` (required), ``~seed`` (int, 0),
``~topic_prefix`` (scenario's ``vicon.topic_prefix``), ``~min_period`` (float s, 0.5 dt:
per sensor, poses closer than this to the previous measurement are skipped).
"""
import numpy as np
import rospy
from geometry_msgs.msg import PoseStamped

from ..engine.errors import FgddfError
from ..msg import Measurement as MeasurementMsg
from . import convert, params

NODE = "fgddf_vicon"


class ViconNode:
    def __init__(self):
        sc, robot = params.common()
        self.sc, self.robot = sc, robot
        seed = int(params.number("seed", 0))
        prefix = params.get("topic_prefix", sc.vicon["topic_prefix"])
        self.min_period = params.number("min_period", 0.5 * sc.dt, 0.0)
        self.frame = sc.vicon["frame_id"]
        self.rng = np.random.default_rng([seed, list(sc.robots).index(robot), 7])
        self.pub = rospy.Publisher("measurements", MeasurementMsg, queue_size=100)
        self.seq = 0
        self.last = {}
        self.subs = []
        bias_sensors = []
        rb = sc.robots[robot]
        for sensor in rb.sensors:
            m = sensor.models[0]
            if sensor.kind == "biased_position":
                t, s = m.variables
                truth = self._truth(s)
                topic = "%s/%s/pose" % (prefix, sc.vicon["bodies"][t])
                self.subs.append(rospy.Subscriber(topic, PoseStamped, self._target_cb,
                                                  callback_args=(sensor, m, truth), queue_size=20))
                rospy.loginfo("%s: %s from %s" % (robot, m.name, topic))
            elif sensor.kind == "bias":
                bias_sensors.append((sensor, m, self._truth(m.variables[0])))
            else:
                rospy.logwarn("%s: sensor %s is not produced from motion capture" % (robot, sensor.kind))
        if bias_sensors:
            if rb.vicon_body:
                topic = "%s/%s/pose" % (prefix, rb.vicon_body)
                self.subs.append(rospy.Subscriber(topic, PoseStamped, self._own_cb, callback_args=bias_sensors,
                                                  queue_size=20))
            else:
                self.timer = rospy.Timer(rospy.Duration(sc.dt), lambda e: self._bias(bias_sensors,
                                                                                     rospy.Time.now().to_sec()))

    def _truth(self, s):
        v = self.sc.truth_values.get(s)
        if v is None:
            raise params.ParamError("parameter %s: variable %s has no `truth` (the true bias added to "
                                    "motion-capture data)" % (rospy.resolve_name("~scenario"), s.name))
        return v

    def _publish(self, sensor, model, stamp, z):
        self.seq += 1
        msg = MeasurementMsg()
        msg.header = convert.header(stamp, self.frame)
        msg.source = "%s/vicon" % self.robot
        msg.seq = self.seq
        msg.sensor = sensor.kind
        msg.variables = [v.name for v in model.variables]
        msg.landmark = -1
        msg.value = z.tolist()
        msg.covariance = model.R.ravel().tolist()
        self.pub.publish(msg)

    def _due(self, key, stamp):
        last = self.last.get(key)
        if last is not None and stamp - last < self.min_period - 1e-9:
            return False
        self.last[key] = stamp
        return True

    def _noise(self, model):
        return np.linalg.cholesky(model.R) @ self.rng.standard_normal(model.dim)

    def _target_cb(self, pose, args):
        sensor, model, bias = args
        stamp = pose.header.stamp.to_sec()
        if not self._due(model.name, stamp):
            return
        p = np.array([pose.pose.position.x, pose.pose.position.y])
        self._publish(sensor, model, stamp, p + bias + self._noise(model))

    def _own_cb(self, pose, sensors):
        self._bias(sensors, pose.header.stamp.to_sec())

    def _bias(self, sensors, stamp):
        for sensor, model, bias in sensors:
            if self._due(model.name, stamp):
                self._publish(sensor, model, stamp, bias + self._noise(model))


def main():
    rospy.init_node(NODE)
    try:
        ViconNode()
    except (params.ParamError, FgddfError) as e:
        params.fail(rospy.get_name(), e)
    rospy.spin()
