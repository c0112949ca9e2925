"""The team's information ceiling of each variable, derived from the scenario (docs/theory.md §12.1).

For a variable :math:`x`, every measurement model of every robot that involves it adds at most

.. math:: I_s = r\\, H_{s,x}^T R_s^{-1} H_{s,x}

per step, with the other variables of the model known and ``r`` measurements of the sensor per
step at most (``integrity.ceiling_rate``). A range-bearing model's Jacobian depends on the
geometry; with :math:`q \\ge r_{\\min}^2` (``integrity.ceiling_min_range``) its rows satisfy
:math:`\\|H\\|_F^2 \\le 2 + 1/r_{\\min}^2`, so
:math:`I_s \\preceq r\\, \\lambda_{\\max}(R^{-1})(2 + 1/r_{\\min}^2) I`. The sum over the team's sensors
and the variable's own dynamics give :class:`~fgddf_ros.engine.trust.InformationCeiling`.
A variable with nonlinear dynamics (a robot pose) gets no ceiling.
"""
import numpy as np

from ..engine.trust import InformationCeiling, TrustSettings


def sensor_information(sc, v, rate, min_range):
    """:math:`S = \\sum_s I_s` of variable ``v`` over every robot's measurement models."""
    d = v.dim
    S = np.zeros((d, d))
    for robot in sc.robots.values():
        for model in robot.models:
            if v not in model.variables:
                continue
            if model.linear:
                H = model.H_blocks[model.variables.index(v)]
                S += rate * H.T.dot(model.R_inv).dot(H)
            else:
                bound = float(np.linalg.eigvalsh(model.R_inv).max()) * (2.0 + 1.0 / min_range ** 2)
                S += rate * bound * np.eye(d)
    return S


def information_ceilings(sc, variables, start_step=0):
    """``{Variable: InformationCeiling}`` for the ``variables`` with linear dynamics."""
    integ = sc.integrity
    out = {}
    for v in variables:
        spec = sc.specs[v]
        dyn = spec.dynamics
        if not dyn.linear:
            continue
        prior_info = np.linalg.inv(np.asarray(spec.prior_cov, float))
        S = sensor_information(sc, v, integ.ceiling_rate, integ.ceiling_min_range)
        out[v] = InformationCeiling(dyn.F, dyn.Q, prior_info, S, static=dyn.static, start_step=start_step)
    return out


def trust_settings(sc):
    """The engine's :class:`~fgddf_ros.engine.trust.TrustSettings` from ``integrity:`` (times in
    seconds become steps of ``scenario.dt``, rounded up)."""
    i, dt = sc.integrity, sc.dt

    def steps(seconds):
        return int(np.ceil(seconds / dt - 1e-9))

    return TrustSettings(ceiling_margin=i.ceiling_margin, consistency_window=i.consistency_window,
                         window_confidence=i.consistency or 0.999999, failures=i.trust_failures,
                         window=i.trust_window, quarantine_steps=steps(i.quarantine_time),
                         lockin_window=i.lockin_window, lockin_gated=i.lockin_gated,
                         recovery_steps=steps(i.recovery_time))
