"""The settings a robot publishes (its latched ``settings`` topic) and what a team must share.

A neighbour whose message definitions, step grid or signing differ cannot fuse with this
robot, and nothing else would say why: rospy drops a connection whose md5 differs with a log
line in the subscriber only; a different grid makes every message ``stale`` or ``future``; a
key on one end makes every message ``unauthenticated``. The fusion node compares each
neighbour's settings with its own (:func:`settings_mismatch`) and names the difference.
"""

import hashlib
import json

import numpy as np

#: settings every robot of a team must share (the ``settings`` topic): the message definitions
#: (rospy refuses a connection whose md5 differs, with a log line in the subscriber only), the
#: step grid and whether messages are signed
TEAM_SETTINGS = ("fusion_message_md5", "fusion_ack_md5", "dt", "start_time", "team_key")

#: the digest of the scenario's content that affects fusion (:func:`fusion_digest`), with its
#: entries under ``fusion_digest_entries``
DIGEST = "fusion_digest"


def _hash(obj):
    """A short, platform-independent hash of plain data (floats by their shortest repr)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()[:16]


def _array(x):
    return None if x is None else np.asarray(x, dtype=float).tolist()


def fusion_digest(sc, rule, conservative):
    """``(digest, entries)``: what a team must agree on to fuse, beyond the step grid.

    ``entries`` maps ``variables.<V>`` (each variable two or more robots estimate: its dynamics
    model and prior), ``robots.<R>.sensors`` (every robot's measurement models: variables and R)
    and ``fusion`` (the rule, the conservative scheme, HS-CF's fallback and the CI criterion) to a
    hash of their values; ``digest`` hashes the entries. A neighbour whose digest differs is named
    with the entries that differ (:func:`settings_mismatch`): its config is not the team's (a
    sensor's R, a target's process noise), which no single message shows.
    """
    entries = {}
    holders = sc.holders
    for v, spec in sc.specs.items():
        if len(holders.get(v, ())) < 2:
            continue
        dyn = spec.dynamics
        entries["variables.%s" % v.name] = _hash({
            "dim": v.dim, "kind": v.kind.value, "dynamics": spec.dynamics_type,
            "F": _array(getattr(dyn, "F", None)), "Q": _array(getattr(dyn, "Q", None)),
            "prior_mean": _array(spec.prior_mean), "prior_cov": _array(spec.prior_cov)})
    for name, robot in sc.robots.items():
        entries["robots.%s.sensors" % name] = _hash([
            {"model": type(m).__name__, "variables": [x.name for x in m.variables], "R": _array(m.R),
             "landmark": _array(getattr(m, "landmark", None))} for m in robot.models])
    entries["fusion"] = _hash({"rule": rule, "conservative": conservative, "cf_fallback": sc.fusion.cf_fallback,
                               "cf_resend": sc.fusion.cf_resend, "ci_criterion": sc.ci_criterion})
    return _hash(entries), entries


def settings_mismatch(ours, theirs, peer):
    """What in a neighbour's settings (``theirs``, the YAML of its ``settings`` topic) keeps it
    from fusing with this robot (``ours``): ``["key: <theirs>, here <ours>", ...]``. Also that it
    names itself ``peer`` and lists this robot as a neighbour (the same scenario's links), and that
    its :func:`fusion_digest` is this robot's (naming the entries that differ, where it publishes
    them)."""
    out = []
    if ours.get(DIGEST) is not None and theirs.get(DIGEST) != ours.get(DIGEST):
        mine, other = ours.get(DIGEST + "_entries") or {}, theirs.get(DIGEST + "_entries")
        if theirs.get(DIGEST) is None:
            what = "missing (an older fgddf_ros?)"
        elif isinstance(other, dict):
            keys = sorted(k for k in set(mine) | set(other) if mine.get(k) != other.get(k))
            what = "differs in %s" % (", ".join(keys) or "nothing it lists")
        else:
            what = "%s, here %s" % (theirs.get(DIGEST), ours.get(DIGEST))
        out.append("%s: %s" % (DIGEST, what))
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
