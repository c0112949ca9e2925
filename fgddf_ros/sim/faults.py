"""Faults and attacks of one teammate, injected into an offline run (the trust study and tests).

Each returns what :func:`~fgddf_ros.sim.team.run_team` takes: a changed :class:`Recording`, or a
``forge(k, agents)`` callable of messages delivered before the team's own. The reference of a
faulty run is always the same recording without the fault (docs/theory.md §12).
"""
import numpy as np

from ..engine import FusionMessage, LinearMeasurement, Measurement
from .recording import Recording


def _with_measurements(rec, measurements):
    return Recording(rec.scenario, rec.seed, rec.truth, rec.controls, measurements, rec.outliers)


def biased_sensor(rec, robot, variable, offset, steps):
    """``robot``'s relative measurements of ``variable`` (the models with another variable too, e.g.
    :math:`y = t + s + v`) offset by ``offset`` in the steps ``steps`` (a range of row indices)."""
    ms = {r: [list(x) for x in rec.measurements[r]] for r in rec.measurements}
    offset = np.asarray(offset, dtype=float)
    for k in steps:
        ms[robot][k] = [Measurement(m.model, m.value + offset)
                        if variable in m.model.variables and len(m.model.variables) > 1 else m for m in ms[robot][k]]
    return _with_measurements(rec, ms)


def believing_r_over(factor):
    """A measurement -> the same value under a linear model whose R is ``factor`` times too small (a
    robot's belief; its data keep the scenario's noise)."""
    cache = {}

    def convert(m):
        mm = cache.get(m.model)
        if mm is None:
            mm = cache[m.model] = LinearMeasurement(list(zip(m.model.variables, m.model.H_blocks)), m.model.R / factor,
                                                    name=m.model.name)
        return Measurement(mm, m.value)
    return convert


def misconfigured(rec, robot, factor):
    """``rec`` with every measurement of ``robot`` under an R ``factor`` times too small."""
    convert = believing_r_over(factor)
    return _with_measurements(rec, dict(rec.measurements,
                                        **{robot: [[convert(m) for m in x] for x in rec.measurements[robot]]}))


def forger(sc, sender, recipient, variable, steps, offset=3.0, sigma=None):
    """A key-holding forger: in each step of ``steps`` (row indices) one message as ``sender`` to
    ``recipient`` on ``variable``, ``offset`` m off the recipient's latest estimate in the first
    position component, with information ``I / sigma**2`` (None: exactly the team's information
    ceiling), and the genuine sender's account and incarnation copied (the strongest forgery)."""
    v = sc.variable(variable)
    first = sc.specs[v].position[0] if sc.specs[v].position else 0
    steps = set(steps)

    def forge(k, agents):
        if k not in steps:
            return []
        b, a = agents[recipient], agents[sender]
        mu, _ = b.estimate(v)
        mu = mu.copy()
        mu[first] += offset
        L = sc.ceilings([v])[v].at(b.step) if sigma is None else np.eye(v.dim) / sigma ** 2
        out = a.links[recipient].outbox
        return [FusionMessage(sender, recipient, b.step, b.rule.name, (v,), L.dot(mu), L, seq=10 ** 6 + k,
                              header=out.header if out is not None else None)]
    return forge


def position_errors(sc, res, rec, robot, variable):
    """``(steps,)`` position error of ``robot``'s estimate of ``variable`` against the truth."""
    v = sc.variable(variable)
    pos = list(sc.specs[v].position)
    return np.linalg.norm(res.means[robot][v][:, pos] - rec.truth[v][1:, pos], axis=1)
