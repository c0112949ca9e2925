"""Bounded trust in neighbours and in the robot's own estimate (docs/theory.md §12).

A teammate that goes wrong while holding the team key (a stolen key, a bug, a config whose
noise models differ from the team's) sends messages that pass every authentication and
per-message check. Three mechanisms bound what it can do:

* :class:`InformationCeiling`: no robot can know a variable better than the whole team's
  sensors allow; a message whose marginal on a variable claims more than ``margin`` times the
  ceiling is rejected ``over_ceiling``;
* :class:`LinkTrust`: the normalized differences of a link's messages are judged over a window
  too (``inconsistent_window``), and a neighbour whose messages fail the ceiling or a
  consistency test ``failures`` times within ``window`` steps is quarantined for
  ``quarantine_steps`` (its messages are rejected ``quarantined``); afterwards it rejoins by
  intersection, as after a lost message;
* :class:`OwnDataMonitor`: when the robot's own measurements of a variable are gated in
  ``lockin_gated`` of the last ``lockin_window`` steps in which it measured it, its estimate of
  that variable is corrupted (lock-in: a wrong and confident estimate rejects the data that
  would correct it). The agent then re-initialises the variable (:meth:`.Agent.reinitialize`)
  and takes no neighbour's information on it for ``recovery_steps``.

Nothing here imports anything but numpy and scipy.
"""
from collections import deque

import numpy as np

from .errors import InputError
from .linalg import potrf

#: the rejection reasons a :class:`LinkTrust` counts as failures of the neighbour
TRUST_FAILURES = ("over_ceiling", "inconsistent", "inconsistent_window")


class TrustSettings:
    """Thresholds of the trust mechanisms, in steps (built from the scenario's ``integrity:``).

    Parameters
    ----------
    ceiling_margin : float or None
        A message is rejected when its marginal information on a variable exceeds the ceiling
        by more than this factor in some direction (None: no ceiling check).
    consistency_window : int
        Messages of a link judged together (0: no window test).
    window_confidence : float
        Confidence of the window test.
    failures, window : int
        ``failures`` trust failures within ``window`` steps quarantine the neighbour.
    quarantine_steps : int
    lockin_window, lockin_gated : int
        Lock-in: own measurements of a variable gated in ``lockin_gated`` of the last
        ``lockin_window`` steps that measured it (0: no lock-in detection).
    recovery_steps : int
        Steps after a re-initialisation in which no neighbour's message on the variable is fused.
    """

    __slots__ = ("ceiling_margin", "consistency_window", "window_confidence", "failures", "window",
                 "quarantine_steps", "lockin_window", "lockin_gated", "recovery_steps")

    def __init__(self, ceiling_margin=1.5, consistency_window=10, window_confidence=0.999999, failures=3,
                 window=10, quarantine_steps=50, lockin_window=10, lockin_gated=5, recovery_steps=20):
        self.ceiling_margin = None if not ceiling_margin else float(ceiling_margin)
        self.consistency_window = int(consistency_window)
        self.window_confidence = float(window_confidence)
        self.failures, self.window = int(failures), int(window)
        self.quarantine_steps = int(quarantine_steps)
        self.lockin_window, self.lockin_gated = int(lockin_window), int(lockin_gated)
        self.recovery_steps = int(recovery_steps)
        if self.failures < 1 or self.window < 1:
            raise InputError("trust: failures (%d) and window (%d) must be at least 1" % (self.failures, self.window))
        if self.lockin_gated > self.lockin_window:
            raise InputError("trust: lockin_gated (%d) cannot exceed lockin_window (%d)"
                             % (self.lockin_gated, self.lockin_window))


class InformationCeiling:
    """The most information about one variable that the whole team's sensors can give by step k.

    With every other variable known exactly (a nuisance parameter known can only add
    information), the information of variable :math:`x` with model :math:`x_{k+1} = F x_k + w`,
    :math:`w \\sim \\mathcal N(0, Q)`, prior information :math:`Y_0` and the team's sensor
    information per step :math:`S = \\sum_s r\\, H_s^T R_s^{-1} H_s` (``r`` measurements per sensor
    and step at most) follows the Riccati recursion

    .. math:: Y_k = (F Y_{k-1}^{-1} F^T + Q)^{-1} + S

    (Anderson & Moore 1979, 3.3; docs/theory.md §12.1). A centralized filter of the team holds at
    most :math:`Y_k` about :math:`x` at step :math:`k`, so no honest message can claim more.
    Static variables: :math:`Y_k = Y_0 + k S`. The recursion is evaluated lazily and kept until it
    has converged.

    Parameters
    ----------
    F, Q : ndarray (d, d)
    prior_information : ndarray (d, d)
    sensor_information : ndarray (d, d)
        :math:`S`.
    static : bool
    start_step : int
        The step of the prior.
    """

    def __init__(self, F, Q, prior_information, sensor_information, static=False, start_step=0):
        self.F, self.Q = np.asarray(F, float), np.asarray(Q, float)
        self.S = np.asarray(sensor_information, float)
        self.static = bool(static)
        self.start = int(start_step)
        self._Y = [np.asarray(prior_information, float)]
        self._converged = False
        self._chol = {}

    def at(self, step):
        """:math:`Y_k` at ``step`` (the prior's information before ``start_step``)."""
        k = max(0, int(step) - self.start)
        if self.static:
            return self._Y[0] + k * self.S
        while len(self._Y) <= k and not self._converged:
            Y = self._Y[-1]
            P = self.F.dot(np.linalg.inv(Y)).dot(self.F.T) + self.Q
            Yn = np.linalg.inv(P) + self.S
            Yn = 0.5 * (Yn + Yn.T)
            if np.abs(Yn - Y).max() <= 1e-12 * np.abs(Yn).max():
                self._converged = True
            self._Y.append(Yn)
        return self._Y[min(k, len(self._Y) - 1)]

    def within(self, M, step, margin):
        """Whether ``M`` claims at most ``margin`` times the ceiling in every direction:
        :math:`\\text{margin}\\,Y_k - M \\succ 0`, by one Cholesky factorisation (the cheap test
        of every message; :meth:`excess` says by how much when it fails)."""
        _, info = potrf(margin * self.at(step) - M, lower=1, clean=0)
        return info == 0

    def excess(self, M, step):
        """The largest generalized eigenvalue :math:`\\max_u u^T M u / u^T Y_k u` of a claimed
        information ``M`` against the ceiling (above 1: more than the team can know)."""
        Y = self.at(step)
        key = min(max(0, int(step) - self.start), len(self._Y) - 1) if not self.static else int(step)
        c = self._chol.get(key)
        if c is None:
            if len(self._chol) > 64:
                self._chol.clear()
            c = self._chol[key] = np.linalg.cholesky(Y)
        Ci = np.linalg.inv(c)
        return float(np.linalg.eigvalsh(Ci.dot(M).dot(Ci.T)).max())


class LinkTrust:
    """What a robot holds against one neighbour: recent failures, the window of normalized
    differences of its messages and its quarantine.

    Parameters
    ----------
    settings : TrustSettings
    """

    def __init__(self, settings):
        self.settings = settings
        self.failed = deque()         # steps of recent trust failures
        self.chis = deque(maxlen=max(1, settings.consistency_window))   # (chi2, dof) of accepted messages
        self.until = None             # first step after the quarantine, None: not quarantined
        self.reason = None            # why the last quarantine began
        self.quarantines = 0          # quarantines begun (a recovery's is not one)
        self.recovering = False       # the current quarantine is the robot's own recovery
        self.counts = dict.fromkeys(TRUST_FAILURES, 0)

    def quarantined(self, step):
        """Whether messages of ``step`` are refused."""
        if self.until is None:
            return False
        if step >= self.until:   # over: the link rejoins by intersection (its accounts say not fused)
            self.until, self.recovering = None, False
            return False
        return True

    def remaining(self, step):
        """Steps of quarantine left at ``step`` (0: none)."""
        return 0 if not self.quarantined(step) else self.until - step

    def fail(self, step, reason):
        """Count a trust failure; returns True if it began a quarantine."""
        s = self.settings
        self.counts[reason] += 1
        self.failed.append(step)
        while self.failed and self.failed[0] <= step - s.window:
            self.failed.popleft()
        if len(self.failed) >= s.failures and not self.quarantined(step):
            self.until, self.reason, self.recovering = step + s.quarantine_steps, reason, False
            self.quarantines += 1
            self.failed.clear()
            self.chis.clear()
            return True
        return False

    def recover(self, step):
        """Refuse the neighbour's messages for the recovery after a re-initialisation."""
        end = step + self.settings.recovery_steps
        if self.until is None or self.until < end:
            self.until, self.recovering = end, True
        self.chis.clear()

    def window_ok(self, chi, dof, threshold_of):
        """The window test with a new message's ``chi`` (``dof`` degrees of freedom): the sum of
        the last ``consistency_window`` accepted messages' values and this one against
        :math:`\\chi^2_{\\sum n}` (over the messages there are, before the window is full).
        ``threshold_of(n)``: the quantile."""
        w = self.settings.consistency_window
        if w <= 1:
            return True
        items = list(self.chis)[-(w - 1):] if w > 1 else []
        total = chi + sum(c for c, _ in items)
        n = dof + sum(d for _, d in items)
        return total <= threshold_of(n)

    def accept(self, chi, dof):
        """Keep an accepted message's normalized difference in the window."""
        if self.settings.consistency_window > 0:
            self.chis.append((chi, dof))

    def snapshot(self, step):
        return {"quarantined": self.quarantined(step), "remaining": self.remaining(step),
                "recovering": self.recovering and self.until is not None, "quarantines": self.quarantines,
                "reason": self.reason, "failures": dict(self.counts)}


class OwnDataMonitor:
    """Per variable, which of the recent steps gated an own measurement of it.

    Parameters
    ----------
    settings : TrustSettings
    """

    def __init__(self, settings):
        self.settings = settings
        self.history = {}   # Variable -> deque of bool (a measurement of it gated in that step)
        self.nis = deque(maxlen=max(1, settings.consistency_window))   # (sum of NIS, sum of dims) per step

    def record_nis(self, total, dims):
        """Keep one step's sum of own normalized innovations (of the measurements the gate passed)."""
        if dims and self.settings.consistency_window > 0:
            self.nis.append((total, dims))

    def nis_excess(self, threshold_of):
        """``(sum, dof)`` of the own normalized innovations of the last ``consistency_window`` steps
        when they exceed :math:`\\chi^2_{\\text{dof}}` (``threshold_of(dof)``), else None: the robot's own
        R or Q is too small for its data (the window test of §12.2 on its own measurements)."""
        if len(self.nis) < self.nis.maxlen:
            return None
        total = sum(t for t, _ in self.nis)
        dof = sum(d for _, d in self.nis)
        return (total, dof) if total > threshold_of(dof) else None

    def record(self, measured, gated):
        """Note one step: ``measured`` the variables of the step's measurements, ``gated`` those of
        the gated ones. Returns the variables locked in (gated in ``lockin_gated`` of the last
        ``lockin_window`` steps that measured them), whose history is then cleared."""
        s = self.settings
        if s.lockin_window <= 0:
            return []
        out = []
        for v in measured:
            h = self.history.get(v)
            if h is None:
                h = self.history[v] = deque(maxlen=s.lockin_window)
            h.append(v in gated)
            if sum(h) >= s.lockin_gated:
                out.append(v)
                h.clear()
        return out

    def share(self, v):
        """Fraction of the recent steps that gated an own measurement of ``v`` (0 when none)."""
        h = self.history.get(v)
        return float(sum(h)) / len(h) if h else 0.0


__all__ = ["TRUST_FAILURES", "TrustSettings", "InformationCeiling", "LinkTrust", "OwnDataMonitor"]
