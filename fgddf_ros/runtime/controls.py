"""Control intake: a robot's odometry in, the control input of each prediction out.

A variable whose dynamics take a control input is predicted from step :math:`k-1` to :math:`k`
with that control over :math:`(t_{k-1}, t_k]`. Two kinds of variable take one:

* a robot's pose (the unicycle of docs/theory.md §11.3, the bicycle of §11.2): its body
  velocities :math:`[v, \\omega]`, over ROS from its own odometry (``nav_msgs/Odometry``:
  ``twist.twist.linear.x``, ``twist.twist.angular.z`` and the matching entries of
  ``twist.covariance``), or from velocity commands (``geometry_msgs/Twist``). The dynamics turn
  them into their own control (``from_twist``: the unicycle takes them as they are, the bicycle
  the steering angle that turns at :math:`\\omega`);
* a target with a known motion (``controlled_position``, :math:`x^+ = x + u + w`): its world
  velocity :math:`[\\dot x, \\dot y]` over the interval (the motion capture's ``twist`` of its
  body), so :math:`u = \\dot{x}\\,dt` and :math:`M_u = dt^2 M`.

Each sample arrives as a :class:`ControlRecord` and is checked like a measurement, content
first, then timing (each counted once, under one reason):

* ``unknown_variable``: the variable is not one of the robot's controlled variables;
* ``wrong_dims``, ``non_finite`` (also a value, covariance or stamp that is not a number);
* ``out_of_bounds``: a speed above :attr:`ControlLimits.speed_max` or a yaw rate above
  :attr:`ControlLimits.rate_max` (a driver's garbage, not a Jackal), a variance above
  :attr:`ControlLimits.variance_max`, or a rate the dynamics cannot follow (a bicycle
  turning at zero speed);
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
from ..engine.errors import InputError, ModelError
from ..engine.linalg import is_psd_spectrum
from .clock import TIME_EPS
from .intake import SILENT_STEPS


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
    """One control sample as received, at ``stamp``, with covariance ``cov`` (flat, row-major): for a
    pose ``variable``, the robot's body velocities ``value`` = :math:`[v, \\omega]`; for a
    known-motion target, its world velocity :math:`[\\dot x, \\dot y]`."""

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
    velocity : iterable of Variable
        The linear variables whose control is a known velocity (``controlled_position``; a linear
        model's optional input, such as the constant-velocity model's acceleration, is not a
        control the robot is given, and stays zero).

    Attributes
    ----------
    controlled : dict name -> (Variable, control dimension, form)
        ``form`` is ``"twist"`` (a pose: body velocities, converted by the dynamics' ``from_twist``)
        or ``"velocity"`` (a linear controlled variable: world velocity, times dt).
    counts : dict
        ``accepted``, ``stale`` and ``rejected:<reason>`` (each sample once, under one reason),
        ``gap`` (controls on the fallback: one per variable and step) and ``gap_steps`` (steps with
        at least one).
    gaps : list of str
        The variables that fell back to the gap control in the last :meth:`take`.
    """

    def __init__(self, scope, dynamics, clock, stamp_future, limits=ControlLimits(), velocity=()):
        self.clock = clock
        self.stamp_future = float(stamp_future)
        self.limits = limits
        self.dynamics = {v: dynamics[v] for v in scope}
        self.controlled = {}
        velocity = set(velocity)
        for v in scope:
            m = dynamics[v]
            d = getattr(m, "control_dim", 0)
            if d and (not m.linear or v in velocity):
                self.controlled[v.name] = (v, d, "velocity" if m.linear else "twist")
        self.pending = []              # (stamp, Variable, value, cov)
        self.counts = defaultdict(int)  # accepted, gap, stale, rejected:<reason>
        self.gaps = []
        self.presets = {}              # step -> {Variable: Control} given as they are (replay)
        self.last_step = {}            # variable name -> last step whose control came from samples
        self.newest = {}               # variable name -> newest stamp queued
        self.start_step = 0

    @classmethod
    def for_scenario(cls, scenario, scope, clock):
        """The intake of the variables ``scope`` of ``scenario``: their dynamics, the scenario's
        ``integrity.stamp_future``, its ``controlled_position`` targets in the velocity form."""
        return cls(scope, {v: scenario.specs[v].dynamics for v in scope}, clock, scenario.integrity.stamp_future,
                   velocity=[v for v in scope if scenario.specs[v].dynamics_type == "controlled_position"])

    def sample(self, rec):
        """``(variable, value, cov)`` of a record, checked for content and converted to the
        dynamics' control (raises :class:`ControlRejected`)."""
        entry = self.controlled.get(rec.variable)
        if entry is None:
            raise ControlRejected("unknown_variable", "%r is not a controlled variable of this robot (%s)"
                                  % (rec.variable, ", ".join(sorted(self.controlled)) or "none"))
        v, d, form = entry
        try:   # copies: the queued sample must not change with the caller's arrays
            u, M = np.array(rec.value, dtype=float), np.array(rec.cov, dtype=float)
        except (TypeError, ValueError):
            raise ControlRejected("non_finite", "control of %s is not numeric" % v.name)
        if u.shape != (d,) or M.size != d * d:
            raise ControlRejected("wrong_dims", "%d values and %d covariance entries for a %d-D control of %s"
                                  % (u.size, M.size, d, v.name))
        M = M.reshape(d, d)
        if not (np.isfinite(u).all() and np.isfinite(M).all()):
            raise ControlRejected("non_finite", "control of %s: %s" % (v.name, u.tolist()))
        g = self.limits
        if form == "twist":
            bad = abs(u[0]) > g.speed_max or abs(u[1]) > g.rate_max
            what = "|v| <= %g m/s, |w| <= %g rad/s" % (g.speed_max, g.rate_max)
        else:
            bad = float(np.linalg.norm(u)) > g.speed_max
            what = "speed <= %g m/s" % g.speed_max
        if bad or np.abs(np.diag(M)).max() > g.variance_max:
            raise ControlRejected("out_of_bounds", "control of %s %s (bounds %s, variances <= %g)"
                                  % (v.name, u.tolist(), what, g.variance_max))
        if not np.array_equal(M, M.T):
            raise ControlRejected("not_symmetric", "control covariance of %s" % v.name)
        if not is_psd_spectrum(np.linalg.eigvalsh(M)):   # the engine's round-off rule (engine.Control)
            raise ControlRejected("not_positive_semidefinite", "control covariance of %s" % v.name)
        if form == "twist":   # a rate the dynamics cannot follow (a bicycle turning in place) is refused here
            try:
                self.dynamics[v].from_twist(u[0], u[1], M)
            except ModelError as e:
                raise ControlRejected("out_of_bounds", "control of %s: %s" % (v.name, e))
        return v, u, M

    def _control(self, v, u, M):
        """The dynamics' control from the mean sample of a step (twist or velocity, see
        :meth:`sample`): the conversion is nonlinear for the bicycle, so it is applied once, to the
        mean, and never averaged."""
        _, _, form = self.controlled[v.name]
        if form == "velocity":   # x+ = x + u + w: the displacement over the interval
            dt = self.clock.dt
            return Control(u * dt, M * (dt * dt))
        u2, M2 = self.dynamics[v].from_twist(u[0], u[1], M)
        return Control(np.array(u2, dtype=float), np.array(M2, dtype=float))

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
        if stamp > self.newest.get(v.name, -np.inf):
            self.newest[v.name] = stamp
        return "queued"

    def preset(self, k, controls, gaps=()):
        """Give step ``k`` its controls as they are, ``{Variable: Control}`` (replay of a record:
        :meth:`take` returns them instead of the queue's; a missing variable falls back as a gap);
        ``gaps``: the names of those that were the gap fallback when recorded (counted ``gap`` again).
        ``controls`` None: the step is predicted without any control (a record from before the
        nodes took controls: they predicted so)."""
        self.presets[int(k)] = (None if controls is None else dict(controls), set(gaps))

    def complete(self, k):
        """Whether every controlled variable that is not silent (a control from samples in the
        last :data:`~.intake.SILENT_STEPS` steps, counted from the start step) has queued a sample
        stamped at :math:`t_k` or later: a producer delivers its samples in stamp order, so all of
        its samples of :math:`(t_{k-1}, t_k]` are in (:meth:`RobotRuntime.ready`). Odometry stamped
        on the step grid (the simulator's) completes with the sample stamped :math:`t_k`; a Jackal's
        50 Hz odometry with the first sample after :math:`t_k`, at most 20 ms later."""
        t = self.clock.step_time(k) - TIME_EPS
        return all(self.newest.get(name, -np.inf) >= t for name in self.controlled
                   if self.last_step.get(name, self.start_step) >= k - SILENT_STEPS)

    def drop_through(self, k):
        """Drop the samples stamped in step ``k`` or earlier (the robot moved its start step there:
        :meth:`RobotRuntime.start_at`), counted ``stale`` instead of ``accepted``; returns how many."""
        old = [p for p in self.pending if self.clock.in_step(p[0], k)]
        if old:
            self.pending = [p for p in self.pending if not self.clock.in_step(p[0], k)]
            self.counts["stale"] += len(old)
            self.counts["accepted"] -= len(old)
        return len(old)

    def take(self, k):
        """The controls of the prediction to step ``k``: ``{Variable: Control}``, one per controlled
        variable (see the module docstring: the mean of the samples in :math:`(t_{k-1}, t_k]`, or the
        counted zero-velocity fallback; :attr:`gaps` names those). Samples of step ``k`` and earlier
        leave the queue."""
        self.gaps = []
        if not self.controlled:
            return {}
        lo = self.clock.step_time(k - 1) + TIME_EPS
        window = defaultdict(list)
        keep = []
        for p in self.pending:
            if not self.clock.in_step(p[0], k):
                keep.append(p)
            elif p[0] > lo:
                window[p[1]].append(p)
            else:   # of a step predicted without it (catching up after a stall): too late, counted once
                self.counts["stale"] += 1
                self.counts["accepted"] -= 1
        self.pending = keep
        if k in self.presets and self.presets[k][0] is None:   # recorded without controls: none
            del self.presets[k]
            return {}
        given, given_gaps = self.presets.pop(k, (None, ()))
        out = {}
        g = self.limits
        for name, (v, d, _) in self.controlled.items():
            got = window.get(v)
            if given is not None and v in given:
                out[v] = given[v]
                if name in given_gaps:
                    self.counts["gap"] += 1
                    self.gaps.append(name)
                else:
                    self.last_step[name] = k
            elif given is None and got:
                out[v] = self._control(v, np.mean([p[2] for p in got], axis=0), np.mean([p[3] for p in got], axis=0))
                self.last_step[name] = k
            else:
                self.counts["gap"] += 1
                self.gaps.append(name)
                out[v] = self.gap_control(v)
        if self.gaps:
            self.counts["gap_steps"] += 1   # steps with at least one control on the fallback
        return out

    def gap_control(self, v):
        """The fallback control of ``v`` (a step without a sample): zero with the noise
        :attr:`ControlLimits.gap_std` (standard deviations in the units of the samples). For the
        bicycle only :math:`\\sigma_v` acts: at zero speed its steering turns nothing (docs/ros.md)."""
        _, d, form = self.controlled[v.name]
        std = np.asarray(self.limits.gap_std, dtype=float)[:d]
        M = np.diag(np.square(std))
        if form == "velocity":
            M = M * self.clock.dt ** 2
        else:
            M = self.dynamics[v].from_twist(0.0, 0.0, M)[1]
        return Control(np.zeros(d), M)


def recorded_controls(rec, scope):
    """The controls an :class:`~.records.EstimateRecord` lists (:attr:`~.records.EstimateRecord.controls`)
    as ``({Variable: Control}, gap names)``, variables resolved in ``scope`` by exact name; ``({}, ())``
    for a record of a robot without controlled variables, ``(None, ())`` for one recorded before
    the field existed (the node then predicted without controls)."""
    if rec.controls is None:
        return None, ()
    if not rec.controls:
        return {}, ()
    out = {scope.by_name(name): Control(np.asarray(u, dtype=float), np.asarray(M, dtype=float))
           for name, u, M, _ in rec.controls}
    return out, tuple(name for name, _, _, gap in rec.controls if gap)


def forget_gapped_links(agent, names):
    """Links whose common variables include one predicted on the gap fallback (``names``) forget
    their account (:meth:`~fgddf_ros.engine.agent.Link.restart`): this end predicted it with another
    control than the neighbour did (a known-motion target's twist lost here only), so their common
    parts differ, and the step's exchange is an intersection at both ends instead of a channel
    filter. Returns the neighbours concerned."""
    gone = set(names)
    out = []
    for nb, link in agent.links.items():
        if gone & {v.name for v in link.common}:
            link.restart()
            out.append(nb)
    return out
