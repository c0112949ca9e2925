"""The settings a robot publishes (its latched ``settings`` topic) and what a team must share.

A neighbour whose message definitions, step grid or signing differ cannot fuse with this
robot, and nothing else would say why: rospy drops a connection whose md5 differs with a log
line in the subscriber only; a different grid makes every message ``stale`` or ``future``; a
key on one end makes every message ``unauthenticated``. The fusion node compares each
neighbour's settings with its own (:func:`settings_mismatch`) and names the difference.
"""

#: settings every robot of a team must share (the ``settings`` topic): the message definitions
#: (rospy refuses a connection whose md5 differs, with a log line in the subscriber only), the
#: step grid and whether messages are signed
TEAM_SETTINGS = ("fusion_message_md5", "fusion_ack_md5", "dt", "start_time", "team_key")


def settings_mismatch(ours, theirs, peer):
    """What in a neighbour's settings (``theirs``, the YAML of its ``settings`` topic) keeps it
    from fusing with this robot (``ours``): ``["key: <theirs>, here <ours>", ...]``. Also that it
    names itself ``peer`` and lists this robot as a neighbour (the same scenario's links)."""
    out = []
    for key in TEAM_SETTINGS:
        a, b = theirs.get(key), ours.get(key)
        if isinstance(a, (int, float)) and not isinstance(a, bool) and isinstance(b, (int, float)) \
                and not isinstance(b, bool):
            same = abs(float(a) - float(b)) <= 1e-6
        else:
            same = a == b
        if not same:
            out.append("%s: %s, here %s" % (key, "missing (an older fgddf_ros?)" if a is None else a, b))
    if theirs.get("robot") != peer:
        out.append("robot: %s, expected %s" % (theirs.get("robot"), peer))
    nbs = theirs.get("neighbours")
    if not isinstance(nbs, list) or ours.get("robot") not in nbs:
        out.append("neighbours: %s, without %s (scenario %s, here %s)" % (
            nbs, ours.get("robot"), theirs.get("scenario_name"), ours.get("scenario_name")))
    return out
