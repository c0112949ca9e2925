"""Bounded waits for the connections the master announces (shared by the fusion and Vicon nodes)."""
import time

import rospy

#: index of each side in ``rosgraph.Master.getSystemState()``'s ``(publishers, subscribers, services)``
SIDES = {"publishers": 0, "subscribers": 1}


def wait_for_connections(endpoints, side, timeout, poll=0.02):
    """Wait (at most ``timeout`` s of wall time) until every endpoint is connected to all its peers.

    Parameters
    ----------
    endpoints : sequence of (str, rospy.Publisher or rospy.Subscriber)
        Resolved topic names and this node's endpoint on each.
    side : {"publishers", "subscribers"}
        Which of the master's lists holds the peers: a subscriber waits for the topic's
        publishers, a publisher for its subscribers.
    timeout : float
        Wall seconds; the wait ends early when the master is unreachable (nothing to wait for)
        or ROS shuts down.

    Returns
    -------
    bool
        True if every endpoint had as many connections as the master lists peers.
    """
    import rosgraph   # a rospy dependency
    column = SIDES[side]
    master = rosgraph.Master(rospy.get_name())
    t_end = time.monotonic() + timeout
    while not rospy.is_shutdown():
        try:
            state = master.getSystemState()[column]
        except (OSError, rosgraph.MasterException):
            return False
        known = {t: len(nodes) for t, nodes in state}
        if all(ep.get_num_connections() >= known.get(t, 0) for t, ep in endpoints):
            return True
        if time.monotonic() >= t_end:
            return False
        time.sleep(poll)
    return False
