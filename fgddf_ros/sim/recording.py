"""Truth and measurement simulation for a scenario (seeded, reproducible).

One run draws the truth and every robot's measurements from independent random
streams spawned from the run's seed, so every fusion rule compared in a run sees
the same truth and the same measurements; message drops use a third stream.
"""
import math

import numpy as np

from ..engine import Kind, Measurement, wrap_angle
from ..engine.errors import NotPositiveDefiniteError
from ..engine.linalg import is_psd_spectrum
from .relative import within_range

#: stream indices spawned from a run's seed
TRUTH_STREAM, MEASUREMENT_STREAM, DROP_STREAM, OUTLIER_STREAM, MISSING_STREAM, MOCAP_OUTLIER_STREAM, ODOMETRY_STREAM = \
    range(7)


def streams(seed):
    """``numpy`` generators (truth, measurements, drops) of run ``seed``.

    Seeded from the entropy list ``[seed, stream]``, which gives the same numbers on numpy
    1.17 (ROS Noetic) and later; ``SeedSequence.spawn`` children do not (numpy 1.17 draws
    from them as from the parent).
    """
    return [np.random.default_rng([int(seed), s]) for s in (TRUTH_STREAM, MEASUREMENT_STREAM, DROP_STREAM)]


class Recording:
    """Truth, controls and measurements of one simulated run.

    Attributes
    ----------
    truth : dict Variable -> ndarray (steps + 1, dim)
        Row 0 is the initial state, row k the state at step k.
    controls : list of dict Variable -> ndarray
        ``controls[k]`` moves the state from step k to k + 1 (known to the filters).
    measurements : dict robot -> list of list of Measurement
        ``measurements[robot][k - 1]`` are the robot's measurements at step k (one per model, except
        range-bearing ones out of their sensor's ``max_range``).
    """

    def __init__(self, scenario, seed, truth, controls, measurements, outliers=0):
        self.scenario = scenario
        self.outliers = outliers     # measurements given a gross error (truth.outliers)
        self.seed = seed
        self.truth = truth
        self.controls = controls
        self.measurements = measurements

    @property
    def steps(self):
        return len(self.controls)

    def truth_at(self, k):
        """The true state at step ``k``: dict Variable -> ndarray (a view of :attr:`truth`)."""
        return {v: x[k] for v, x in self.truth.items()}

    def with_missing(self, q):
        """The same run with each measurement missing with probability ``q`` (a new recording).

        Irregular measurement sets, as a lossy network makes a robot's measurements late over ROS
        (docs/conservative.md, "What is left"). Seeded from ``[seed, MISSING_STREAM]``: the same
        run and ``q`` always miss the same measurements; ``q = 0`` returns this recording.
        """
        if not 0.0 <= q < 1.0:
            raise ValueError("missing-measurement probability must be in [0, 1), got %r" % (q,))
        if q == 0.0:
            return self
        rng = np.random.default_rng([int(self.seed), MISSING_STREAM])
        kept = {}
        for r in sorted(self.measurements):
            kept[r] = [[m for m, u in zip(ms, rng.random(len(ms))) if u >= q] for ms in self.measurements[r]]
        return Recording(self.scenario, self.seed, self.truth, self.controls, kept, self.outliers)


def _straight_then_turn(sc, variables, rng, steps):
    """Hardware-experiment targets: straight for ``straight_time``, then a right turn of a
    random angle over ``turn_time``; state ``[x, xdot, y, ydot]``."""
    cfg = sc.truth.targets
    dt = sc.dt
    out = {}
    period = cfg.straight_time + cfg.turn_time
    for v in variables:
        X = np.zeros((steps + 1, v.dim))
        half = cfg.area / 2.0
        p = rng.uniform(-half, half, 2)
        h = rng.uniform(-math.pi, math.pi)
        s = cfg.speed
        rate = 0.0
        X[0] = [p[0], s * math.cos(h), p[1], s * math.sin(h)]
        for k in range(1, steps + 1):
            t = (k * dt) % period
            in_turn = t > cfg.straight_time + 1e-9 or t < 1e-9
            if in_turn:
                if rate == 0.0:
                    ang = math.radians(rng.normal(cfg.turn_angle_mean_deg, cfg.turn_angle_std_deg))
                    rate = -ang / cfg.turn_time  # right turn: clockwise
                h += rate * dt
            else:
                rate = 0.0
            p = p + s * dt * np.array([math.cos(h), math.sin(h)])
            X[k] = [p[0], s * math.cos(h), p[1], s * math.sin(h)]
        out[v] = X
    return out


def _chol_psd(Q, what="process noise"):
    """The symmetric square root :math:`Q^{1/2}` (:math:`L L^T = Q`) of a PSD matrix, None if Q = 0.

    Unlike ``V sqrt(w)`` from ``eigh`` (eigenvector signs depend on the LAPACK build) or
    ``Generator.multivariate_normal`` (an SVD), the symmetric root is unique, so a seed
    draws the same sample on every machine.
    """
    if not np.any(Q):
        return None
    w, V = np.linalg.eigh(Q)
    if not is_psd_spectrum(w):
        raise NotPositiveDefiniteError("%s (not positive semi-definite)" % what)
    w[w < 0.0] = 0.0   # round-off only: the check above rejected real negative eigenvalues
    return (V * np.sqrt(w)) @ V.T


def _sensed(sc, model, truth, k, max_range, min_range=0.0):
    """True if the point a range-bearing ``model`` observes is within ``[min_range, max_range]`` of
    its pose at step ``k`` of ``truth`` (:func:`~fgddf_ros.sim.relative.within_range`)."""
    pose = truth[model.pose][k]
    target_xy = None if model.target is None else truth[model.target][k][list(model.target_xy)]
    return within_range(model, pose, max_range, target_xy, min_range)


def simulate(sc, seed, steps=None):
    """Simulate truth, controls and measurements of one run of scenario ``sc``.

    Parameters
    ----------
    sc : Scenario
    seed : int
        Run seed; the same seed gives the same recording.
    steps : int, optional
        Run length (default: the scenario's ``steps``).

    Notes
    -----
    A range-bearing measurement whose true range exceeds its sensor's ``max_range`` is not in the
    recording; its noise is drawn all the same, so the other measurements of a seed do not depend
    on the sensing range (and with the default, unlimited, nothing is dropped). A step's list
    then holds fewer measurements than the robot has models.
    """
    steps = sc.steps if steps is None else int(steps)
    rng_t, rng_m, _ = streams(seed)
    gv = sc.global_variables
    tcfg = sc.truth.targets
    rcfg = sc.truth.robots
    truth = {}
    generated = []
    if tcfg.motion == "straight_then_turn":
        generated = [v for v in gv if v.kind is Kind.TARGET and sc.specs[v].truth is None]
        truth.update(_straight_then_turn(sc, generated, rng_t, steps))
    state = {}
    for v in gv:
        if v in truth:
            continue
        sp = sc.specs[v]
        tv = sp.truth
        if tv is None:
            mean, cov = sp.prior_mean, sp.prior_cov
            L0 = _chol_psd(np.asarray(cov, dtype=float), "prior covariance of %s" % v.name)
            tv = np.array(mean, dtype=float) + (L0.dot(rng_t.standard_normal(v.dim)) if L0 is not None else 0.0)
            if sp.dynamics.angle_indices:
                idx = list(sp.dynamics.angle_indices)
                tv[idx] = wrap_angle(tv[idx])
        state[v] = np.array(tv, dtype=float)
    X = {v: np.zeros((steps + 1, v.dim)) for v in state}
    for v in state:
        X[v][0] = state[v]
    heading = {v: rng_t.uniform(-math.pi, math.pi) for v in state
               if sc.specs[v].dynamics_type == "controlled_position"}
    phase = {v: rng_t.uniform(0, 2 * math.pi) for v in state if not sc.specs[v].dynamics.linear}
    noise_chol = {v: _chol_psd(sc.specs[v].dynamics.Q) for v in state}
    controls = []
    for k in range(steps):
        u_k = {}
        for v in state:
            m = sc.specs[v].dynamics
            if m.static:
                X[v][k + 1] = X[v][k]
                continue
            u = None
            if not m.linear:  # robot pose: [speed, steering angle] (bicycle) or [speed, yaw rate] (unicycle)
                amp = rcfg.turn_rate_amplitude if sc.specs[v].dynamics_type == "unicycle" else rcfg.steer_amplitude
                u = np.array([rcfg.speed, amp * math.sin(2 * math.pi * k * sc.dt / rcfg.steer_period + phase[v])])
            elif v in heading:  # known target control: displacement per step
                heading[v] += rng_t.normal(0.0, tcfg.turn_rate_std)
                u = tcfg.speed * sc.dt * np.array([math.cos(heading[v]), math.sin(heading[v])])
            fx, _ = m.propagate(X[v][k], u)
            Lq = noise_chol[v]
            nxt = fx + Lq.dot(rng_t.standard_normal(m.dim)) if Lq is not None else fx.copy()
            if m.angle_indices:
                idx = list(m.angle_indices)
                nxt[idx] = wrap_angle(nxt[idx])
            X[v][k + 1] = nxt
            if u is not None:
                u_k[v] = u
        controls.append(u_k)
    truth.update(X)
    meas = {}
    out = sc.truth.outliers
    rng_o = np.random.default_rng([int(seed), OUTLIER_STREAM]) if out.prob > 0 else None
    n_outliers = 0
    for rname, robot in sc.robots.items():
        per_step = []
        models = robot.models
        chol = [np.linalg.cholesky(m.R) for m in models]
        # a range-bearing sensor's sensing range (max_range, default unlimited)
        reach = [(s.max_range, s.min_range) for s in robot.sensors for _ in s.models]
        for k in range(1, steps + 1):
            zs = []
            for m, L, (max_range, min_range) in zip(models, chol, reach):
                z = m.h([truth[v][k] for v in m.variables]) + L.dot(rng_m.standard_normal(m.dim))
                if (not math.isinf(max_range) or min_range > 0.0) and not _sensed(sc, m, truth, k, max_range,
                                                                                  min_range):
                    continue   # out of range: the noise is drawn anyway, so every other draw is unchanged
                for i in m.angle_indices:
                    z[i] = wrap_angle(z[i])
                if rng_o is not None and m.linear and m.dim == 2 and rng_o.random() < out.prob:
                    a, r = rng_o.uniform(0, 2 * math.pi), rng_o.uniform(out.jump_min, out.jump_max)
                    z = z + r * np.array([math.cos(a), math.sin(a)])   # a motion-capture glitch
                    n_outliers += 1
                zs.append(Measurement.trusted(m, z))
            per_step.append(zs)
        meas[rname] = per_step
    return Recording(sc, seed, truth, controls, meas, n_outliers)
