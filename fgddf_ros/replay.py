"""Re-run the engine offline on what a bag recorded (no ROS needed).

:func:`reconstruct` feeds one robot's engine exactly the inputs its fusion node used
at each step - the measurements listed in each ``Estimate`` message, its own fusion
messages with the neighbours' acks, and the neighbours' messages it fused, in order -
and returns the estimates it then computes, to compare with the recorded ones (replay
equivalence). :func:`rerun` replays a whole team on the recorded measurements with
another rule or success probability (see :mod:`fgddf_ros.cli`).
"""
import numpy as np

from .bagio import BagError
from .engine import FusionMessage
from .protocol import RobotRuntime


def _settings(bag, robot):
    st = bag.settings.get(robot)
    if st is None:
        raise BagError("bag %s has no settings of %s (topic /%s/settings)" % (bag.path, robot, robot))
    return st


def _measurement_index(bag, rt, robot):
    idx = {}
    for m in bag.measurements.get(robot, []):
        idx[(m["source"], m["seq"])] = rt.measurement(m["sensor"], m["variables"], m["landmark"], m["value"],
                                                      m["cov"])
    return idx


def _fusion_index(bag, scope, sender, recipient):
    out = {}
    for m in bag.fusion.get((sender, recipient), []):
        variables = [scope.by_name(n) for n in m["variables"]] if scope is not None else m["variables"]
        out[m["seq"]] = FusionMessage(sender, recipient, m["step"], m["rule"], variables, m["zeta"], m["Lambda"],
                                      seq=m["seq"], stamp=m["stamp"])
    return out


def reconstruct(bag, sc, robot):
    """Offline estimates of ``robot`` from its recorded inputs.

    Returns a list of ``(recorded, offline_mean, offline_cov)`` in the scope order of the
    recorded estimate, one per recorded step; also checks that every outgoing message
    the engine builds equals the recorded one (raises ``AssertionError`` if not).
    """
    st = _settings(bag, robot)
    rt = RobotRuntime(sc, robot, rule=st["rule"], conservative=st["conservative"])
    agent = rt.agent
    meas = _measurement_index(bag, rt, robot)
    incoming = {nb: _fusion_index(bag, agent.scope, nb, robot) for nb in agent.links}
    mine = {nb: {m["step"]: m for m in bag.fusion.get((robot, nb), [])} for nb in agent.links}
    acks = {nb: {(a["step"], a["seq"]): a["fused"] for a in bag.acks.get((nb, robot), [])} for nb in agent.links}
    out = []
    for rec in bag.estimates[robot]:
        k = rec["step"]
        if k > agent.step:
            if k != agent.step + 1:
                raise BagError("%s: estimate for step %d follows step %d; the bag is missing steps"
                               % (robot, k, agent.step))
            agent.predict()
            ms = [meas[key] for key in rec["measurements"]]
            if ms:
                agent.update(ms)
            for nb in agent.links:
                sent = mine[nb].get(k)
                if sent is None:
                    continue
                m = agent.outgoing(nb, stamp=sent["stamp"])
                np.testing.assert_allclose(m.zeta, sent["zeta"], rtol=1e-9, atol=1e-9)
                np.testing.assert_allclose(m.Lambda, sent["Lambda"], rtol=1e-9, atol=1e-9)
                agent.confirm(m, acks[nb].get((k, m.seq), False))
            for sender, seq in rec["fused"]:
                agent.receive(incoming[sender][seq])
        order = [agent.scope.by_name(n) for n in rec["variables"]]
        idx = agent.scope.indices(order)
        mu, cov = agent.filter.moments()
        out.append((rec, mu[idx], cov[np.ix_(idx, idx)]))
    return out
