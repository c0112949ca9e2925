"""A foreign node publishing bad odometry on a robot's odometry topic (run as a process by
tests/ros/test_ros_nonlinear.py): ``python garbage_odometry.py TOPIC START N_EACH``.

From START + 2 s, every 0.2 s, one sample of each kind in turn, N_EACH of each: a NaN speed, a
speed of 50 m/s, an asymmetric [v, omega] covariance, a negative variance, a stamp 100 s ahead.
Each is published on its own once a subscriber is connected; prints what it sent."""
import sys
import time

import rospy
from nav_msgs.msg import Odometry

KINDS = ("non_finite", "out_of_bounds", "not_symmetric", "not_positive_semidefinite", "future_stamp")


def sample(kind):
    m = Odometry()
    m.header.stamp = rospy.Time.now()
    m.twist.twist.linear.x, m.twist.twist.angular.z = 0.3, 0.1
    c = [0.0] * 36
    c[0], c[35] = 0.01, 0.01
    if kind == "non_finite":
        m.twist.twist.linear.x = float("nan")
    elif kind == "out_of_bounds":
        m.twist.twist.linear.x = 50.0
    elif kind == "not_symmetric":
        c[5] = 0.005
    elif kind == "not_positive_semidefinite":
        c[0] = -0.1
    elif kind == "future_stamp":
        m.header.stamp = rospy.Time.from_sec(rospy.Time.now().to_sec() + 100.0)
    m.twist.covariance = c
    return m


def main():
    topic, start, n_each = sys.argv[1], float(sys.argv[2]), int(sys.argv[3])
    rospy.init_node("garbage_odometry", anonymous=True)
    pub = rospy.Publisher(topic, Odometry, queue_size=100)
    t_end = time.time() + 30.0
    while pub.get_num_connections() < 1 and time.time() < t_end:
        time.sleep(0.05)
    while time.time() < start + 2.0:
        time.sleep(0.05)
    sent = dict.fromkeys(KINDS, 0)
    for i in range(n_each * len(KINDS)):
        kind = KINDS[i % len(KINDS)]
        pub.publish(sample(kind))
        sent[kind] += 1
        time.sleep(0.2)
    time.sleep(0.5)
    print("sent %s to %d subscribers" % (sent, pub.get_num_connections()), flush=True)


if __name__ == "__main__":
    main()
