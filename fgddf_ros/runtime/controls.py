"""Control intake: a robot's odometry in, the control input of each prediction out.

A robot whose pose moves by a nonlinear model with a control input predicts step
:math:`k-1 \\to k` with that control over :math:`(t_{k-1}, t_k]`: for the unicycle of
docs/theory.md §11.3 its body velocities :math:`[v, \\omega]` (for the bicycle the second entry
is the steering angle, and :attr:`ControlLimits.rate_max` bounds it). Over ROS these come
from its own odometry (``nav_msgs/Odometry``:
``twist.twist.linear.x``, ``twist.twist.angular.z`` and the matching entries of
``twist.covariance``). Each sample arrives as a :class:`ControlRecord` and is checked like a
measurement, content first, then timing (each counted once, under one reason):

* ``unknown_variable``: the variable is not one of the robot's controlled variables;
* ``wrong_dims``, ``non_finite`` (also a value, covariance or stamp that is not a number);
* ``out_of_bounds``: a speed above :attr:`ControlLimits.speed_max` or a yaw rate above
  :attr:`ControlLimits.rate_max` (a driver's garbage, not a Jackal), or a variance above
  :attr:`ControlLimits.variance_max`;
* ``not_symmetric``, ``not_positive_semidefinite``: the covariance (all zeros, as many
  drivers publish, is accepted: an exact control);
* ``stale``: stamped in a step already predicted; ``future_stamp``: more than the scenario's
  ``integrity.stamp_future`` ahead of the clock; ``queue_full``.

:meth:`ControlIntake.take` gives the control of step :math:`k`: the mean of the samples
stamped in :math:`(t_{k-1}, t_k]` (the Euler step's velocity over the interval) with the mean
of their covariances (odometry errors of one interval are correlated, wheel slip above all, so
averaging does not shrink them). With no sample in the interval (a gap: the driver stalled,
messages lost), the fallback is zero velocity with the noise :attr:`ControlLimits.gap_std`,
counted ``gap``: the prediction then only grows the pose's covariance, and the robot's
range-and-bearing measurements pull it back.
"""
from collections import defaultdict
from dataclasses import dataclass
from typing import Tuple

import numpy as np

from ..engine import Control
from ..engine.errors import InputError
from ..engine.linalg import is_psd_spectrum
from .clock import TIME_EPS


class ControlRejected(InputError):
    """A control sample was rejected; :attr:`reason` is its counter key."""

    def __init__(self, reason, detail):
        self.reason = reason
        super().__init__("%s: %s" % (reason, detail))


@dataclass(frozen=True)
class ControlLimits:
    """Bounds of an accepted control sample and the gap fallback.

    Attributes
    ----------
    speed_max : float
        Largest :math:`|v|` [m/s] (a Jackal's top speed is 2 m/s).
    rate_max : float
        Largest :math:`|\\omega|` [rad/s].
    variance_max : float
        Largest variance of a sample's covariance.
    gap_std : tuple of float
        Standard deviations of the zero-velocity fallback, :math:`(\\sigma_v, \\sigma_\\omega)`.
    max_pending : int
        Samples queued at most (a flood must not grow memory).
    """

    speed_max: float = 5.0
    rate_max: float = 6.0
    variance_max: float = 100.0
    gap_std: Tuple[float, float] = (1.0, 1.0)
    max_pending: int = 10000


@dataclass
class ControlRecord:
    """One control sample as received: the robot's body velocities ``value`` = :math:`[v, \\omega]`
    for ``variable`` (its pose) at ``stamp``, with covariance ``cov`` (flat, row-major)."""

    robot: str
    stamp: float
    source: str
    seq: int
    variable: str
    value: np.ndarray
    cov: np.ndarray


class ControlIntake:
    """The control queue of one robot.

    Parameters
    ----------
    scope : Scope
        The robot's variables; those whose dynamics take a control input are controlled.
    dynamics : mapping Variable -> Dynamics
    clock : StepClock
    stamp_future : float
        Seconds a stamp may be ahead of the clock (the scenario's ``integrity.stamp_future``).
    limits : ControlLimits
    """

    def __init__(self, scope, dynamics, clock, stamp_future, limits=ControlLimits()):
        self.clock = clock
        self.stamp_future = float(stamp_future)
        self.limits = limits
        # the robot's variables with a nonlinear model that takes a control (its pose)
        self.controlled = {v.name: (v, dynamics[v].control_dim) for v in scope
                           if getattr(dynamics[v], "control_dim", 0) and not dynamics[v].linear}
        self.pending = []              # (stamp, variable name, value, cov)
        self.counts = defaultdict(int)  # accepted, gap, stale, rejected:<reason>

    def sample(self, rec):
        """``(variable, value, cov)`` of a record, checked for content (raises :class:`ControlRejected`)."""
        entry = self.controlled.get(rec.variable)
        if entry is None:
            raise ControlRejected("unknown_variable", "%r is not a controlled variable of this robot (%s)"
                                  % (rec.variable, ", ".join(sorted(self.controlled)) or "none"))
        v, d = entry
        try:
            u, M = np.asarray(rec.value, dtype=float), np.asarray(rec.cov, dtype=float)
        except (TypeError, ValueError):
            raise ControlRejected("non_finite", "control of %s is not numeric" % v.name)
        if u.shape != (d,) or M.size != d * d:
            raise ControlRejected("wrong_dims", "%d values and %d covariance entries for a %d-D control of %s"
                                  % (u.size, M.size, d, v.name))
        M = M.reshape(d, d)
        if not (np.isfinite(u).all() and np.isfinite(M).all()):
            raise ControlRejected("non_finite", "control of %s: %s" % (v.name, u.tolist()))
        g = self.limits
        if abs(u[0]) > g.speed_max or abs(u[1]) > g.rate_max or np.abs(np.diag(M)).max() > g.variance_max:
            raise ControlRejected("out_of_bounds", "control of %s %s (bounds |v| <= %g m/s, |w| <= %g rad/s, "
                                  "variances <= %g)" % (v.name, u.tolist(), g.speed_max, g.rate_max, g.variance_max))
        if not np.array_equal(M, M.T):
            raise ControlRejected("not_symmetric", "control covariance of %s" % v.name)
        if not is_psd_spectrum(np.linalg.eigvalsh(M)):   # the engine's round-off rule (engine.Control)
            raise ControlRejected("not_positive_semidefinite", "control covariance of %s" % v.name)
        return v, u, M

    def offer(self, rec, processed_step, now=None):
        """Validate and queue one sample; returns ``"queued"``, ``"stale"`` or ``"rejected: ..."``.

        ``processed_step``: the robot's last predicted step (a sample in it is stale); ``now``:
        the clock (None: future stamps are not checked)."""
        try:
            v, u, M = self.sample(rec)
            try:
                stamp = float(rec.stamp)
            except (TypeError, ValueError):
                stamp = float("nan")
            if not np.isfinite(stamp):
                raise ControlRejected("non_finite", "stamp %r" % (stamp,))
        except ControlRejected as e:
            self.counts["rejected:" + e.reason] += 1
            return "rejected: %s" % e
        if self.clock.in_step(stamp, processed_step):
            self.counts["stale"] += 1
            return "stale"
        if now is not None and stamp > now + self.stamp_future:
            self.counts["rejected:future_stamp"] += 1
            return "rejected: future_stamp: stamp %.3f is %.3g s ahead of the clock" % (stamp, stamp - now)
        if len(self.pending) >= self.limits.max_pending:
            self.counts["rejected:queue_full"] += 1
            return "rejected: queue_full: %d control samples queued" % len(self.pending)
        self.pending.append((stamp, v, u, M))
        self.counts["accepted"] += 1
        return "queued"

    def take(self, k):
        """The controls of the prediction to step ``k``: ``{Variable: Control}``, one per controlled
        variable (see the module docstring: the mean of the samples in :math:`(t_{k-1}, t_k]`, or the
        counted zero-velocity fallback). Samples of step ``k`` and earlier leave the queue."""
        lo = self.clock.step_time(k - 1) + TIME_EPS
        window = defaultdict(list)
        keep = []
        for p in self.pending:
            if not self.clock.in_step(p[0], k):
                keep.append(p)
            elif p[0] > lo:
                window[p[1]].append(p)
            else:   # of a step predicted without it (catching up after a stall): too late
                self.counts["stale"] += 1
        self.pending = keep
        out = {}
        g = self.limits
        for name, (v, d) in self.controlled.items():
            got = window.get(v)
            if got:
                out[v] = Control(np.mean([p[2] for p in got], axis=0), np.mean([p[3] for p in got], axis=0))
            else:
                self.counts["gap"] += 1
                out[v] = Control(np.zeros(d), np.diag(np.square(np.asarray(g.gap_std, dtype=float)[:d])))
        return out
