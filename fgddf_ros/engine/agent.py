"""The one robot-side API that simulation, replay and the ROS nodes all drive.

A step of robot :math:`i` (paper, Section II):

1. :meth:`Agent.predict` - prediction, marginalization of the past state and
   conservative filtering (:mod:`.conservative`); channel filters are predicted too.
2. :meth:`Agent.update` - local measurement factors.
3. Fusion phase - :meth:`Agent.outgoing` gives the message for a neighbour, computed
   from the state *before* any fusion of this step; :meth:`Agent.confirm` tells the
   agent whether that message was delivered; :meth:`Agent.receive` fuses a
   neighbour's message of the same step.
4. :meth:`Agent.estimate` / :meth:`Agent.diagnostics` read the result.

Message-handling rule (documented for the ROS layer): a message is fused only if it
comes from a known neighbour, is addressed to this robot, was produced by the same
rule, is for the agent's current step, was not already received this step, carries
exactly the link's common variables with finite symmetric arrays of the right size,
and leaves the joint information positive definite. Anything else raises
:class:`~.errors.MessageError` with a reason (``stale``, ``future``, ``duplicate``,
...), is counted per link, and changes nothing.
"""
import math

import numpy as np
from scipy.stats import chi2

from .conservative import ConservativeLayout, make_scheme
from .errors import InputError, MessageError, PhaseError, UnknownVariableError
from .channel import FALLBACK_REASONS, FUSED_CF, FUSED_CI, NOT_FUSED, PRIOR, Header, LinkStep
from .fusion import FusionMessage, make_rule
from .gaussian import schur_marginal, trailing_marginal
from .information_filter import InformationFilter
from .errors import NotPositiveDefiniteError
from .linalg import SYMMETRY_RTOL, asymmetry, chol_solve, cholesky, eye
from .trust import TRUST_FAILURES, LinkTrust, OwnDataMonitor
from .variables import Scope, Variable

#: reasons a message can be rejected, content first, then timing (``stale``, ``future``,
#: ``duplicate``), then the result of fusing it; ``unauthenticated`` and ``step_window``
#: are decided by the runtime before any of these; the last three are the trust checks
#: (:mod:`.trust`): a neighbour in quarantine, a claim above the information ceiling, a window
#: of messages that together are not consistent
REJECT_REASONS = ("unauthenticated", "unknown_sender", "wrong_recipient", "wrong_rule", "unknown_variable",
                  "wrong_dims", "non_finite", "not_symmetric", "out_of_bounds", "step_window", "stale",
                  "future", "duplicate", "not_positive_definite", "inconsistent", "quarantined", "over_ceiling",
                  "inconsistent_window")


class MessageGates:
    """Physical plausibility bounds of received information (validated before any state change).

    Parameters
    ----------
    information_max : float
        Largest allowed :math:`|\\zeta_i|` and :math:`|\\Lambda_{ij}|` of a message (an information of
        1e12 is a standard deviation of 1 um).
    mean_max : float
        Largest allowed :math:`|\\mu_i|` of the joint after fusing a message (metres, radians).
    consistency : float or None
        Confidence of the track-to-track test of every message against the robot's own
        common estimate (:meth:`Agent._check_consistency`); None: no test.
    """

    __slots__ = ("information_max", "mean_max", "consistency", "_thresholds")

    def __init__(self, information_max=1e12, mean_max=1e5, consistency=None):
        self.information_max, self.mean_max = float(information_max), float(mean_max)
        self.consistency = None if consistency is None else float(consistency)
        self._thresholds = {}

    def nis_threshold(self, n, confidence):
        """:math:`\\chi^2_n(` ``confidence`` :math:`)` (cached; also the trust checks' window tests)."""
        key = ("nis", n, confidence)
        t = self._thresholds.get(key)
        if t is None:
            t = self._thresholds[key] = float(chi2.ppf(confidence, n))
        return t

    def consistency_threshold(self, n):
        """:math:`\\chi^2_n` quantile of the consistency test (cached), None if it is off."""
        if self.consistency is None:
            return None
        t = self._thresholds.get(n)
        if t is None:
            t = self._thresholds[n] = float(chi2.ppf(self.consistency, n))
        return t

_MEASURE, _FUSION = "measure", "fusion"


def _add_block(z, L, b, dz, dL):
    """``z[b] += dz``, ``L[b, b] += dL`` in place (``b`` a slice or an index array)."""
    if b.__class__ is slice:   # on views: the same sums, without writing the views back onto themselves
        v = L[b, b]
        v += dL
        v = z[b]
        v += dz
        return
    L[np.ix_(b, b)] += dL
    z[b] += dz


class StepRecord:
    """What the agent did in the current step, so that it can do it again from a different
    previous state (:meth:`Agent.receive`, docs/conservative.md, "Replaying the prediction").

    Attributes
    ----------
    base : tuple (zeta, Lambda)
        The joint after the previous step's fusions, before this step's prediction.
    step, point, controls
        The filter's step counter then, its linearization point and the controls predicted with.
    predicted, measured : tuple (zeta, Lambda) or None
        The joint after this step's prediction and at the start of its fusion phase: their
        difference is what the step's measurement updates added.
    factors : list of (block, dzeta, dLambda)
        This step's fusion factors, in order.
    pads : list of (block, zeta, Lambda)
        Common information added to :attr:`base` by replays so far.
    pending : list of (link, (zeta, Lambda), (dzeta, dLambda), factor)
        Pads of fusions whose replay is still to be done (:meth:`Agent.settle`), each with its
        link, the difference between the union rule's factor and the replayed one (used only if
        the replay cannot be done: the fusion then stays the union rule's) and its entry of
        :attr:`factors` (taken out if the union rule's joint is not valid either).
    """

    __slots__ = ("base", "step", "point", "controls", "predicted", "measured", "factors", "pads", "pending")

    def __init__(self, base, step, point, controls):
        self.base = base
        self.step = step
        self.point = point
        self.controls = controls
        self.predicted = self.measured = None
        self.factors = []
        self.pads = []
        self.pending = []


class Link:
    """State of one link: common scope, the account of the last step, outbox and counters."""

    def __init__(self, owner, neighbour, common, scope):
        self.owner = owner
        self.neighbour = neighbour
        self.common = common
        self.block = scope.block(common)
        rest = scope.difference(common)
        self.rest = scope.block(rest) if len(rest) else scope.indices(())
        b = self.block
        #: start of the common block when it is the last block of the scope (marginal by Cholesky)
        self.trailing = b.start if (b.__class__ is slice and b.stop == scope.dim) else None
        self.label_rest = "%s: information of the variables not common with %s" % (owner, neighbour)
        self.incarnation = 0
        self.static = False       # every common variable is static (no process noise, identity model)
        self.can_replay = False   # the agent can replay its prediction with the peer's extra common information
        self.prior = None         # (zeta, Lambda) of the common prior
        self.predictor = None     # filter over the common variables that predicts a common part
        self.controls = None      # controls of the agent's last prediction
        self.deflation = 1.0      # the agent's last deflation if its scheme deflates channel filters
        self.previous = None      # LinkStep: this end's account of the last closed step
        self.seq = 0
        self.outbox = None
        self.marginal = (-1, None, None)
        self.pristine = False     # nothing fused into the agent yet in this step
        self.outbox_counted = False
        self.confirmed = False
        self.delivered_now = False   # the outgoing message of the step was confirmed delivered
        self.received_step = None
        self._open_step()
        self.sent = 0
        self.delivered = 0
        self.fused = 0            # messages fused into the estimate (less those undone); the runtime reads it
        self.fused_cf = 0
        self.fused_ci = 0
        self.fallback = dict.fromkeys(FALLBACK_REASONS, 0)
        self.rejected = dict.fromkeys(REJECT_REASONS, 0)
        self.omega = None
        self.last_stamp = None
        self.peer_after = None    # the checked prev_after of the message being fused
        self.trust = None         # LinkTrust (failures, window, quarantine), None: no trust checks

    def prior_account(self, step):
        """The account of a static link at the start: its common prior, held by both ends alike,
        is the first common part (docs/conservative.md)."""
        return LinkStep(step, PRIOR, own=self.prior, clean=True)

    def _open_step(self):
        self.mode = NOT_FUSED
        self.peer = None
        self.peer_incarnation = 0
        self.channel_used = None

    def undo_fusion(self):
        """Forget this step's fusion of the peer's message (:meth:`Agent.settle` took its factor
        out): the account says not fused, and the counts no longer hold it."""
        if self.mode == FUSED_CF:
            self.fused_cf -= 1
        elif self.mode == FUSED_CI:
            self.fused_ci -= 1
        self.fused -= 1
        self._open_step()

    def close_step(self, step, clean, after=None):
        """Record this end's account of ``step`` (:class:`.channel.LinkStep`) and start the next."""
        own = self.marginal[1:] if self.outbox is not None and self.outbox.step == step else None
        self.previous = LinkStep(step, self.mode, own, self.peer, self.peer_incarnation, self.channel_used, clean,
                                 after)
        self._open_step()

    def predict_common(self, common):
        """A common part ``(zeta, Lambda)`` of the last step predicted to this one.

        Same models and controls as the agent's own prediction (the common variables' dynamics do
        not depend on local variables; ``conditional`` leaves the common marginal unchanged). The
        arrays are new (:meth:`.InformationFilter.predicted`): the caller may keep them.
        """
        z, L = self.predictor.predicted(common[0], common[1], self.controls)   # new arrays, owned by the caller
        if self.deflation != 1.0:
            return self.deflation * z, self.deflation * L
        return z, L

    def intersect(self, marg_z, marg_L, z_in, L_in, method):
        """Factor ``(dz, dL, omega)`` of a received marginal by an :class:`.fusion.Intersection`.

        Before anything else was fused in the step (:attr:`pristine`) both ends combine the two
        sent marginals in the same order (``method.combine``), so both hold the same result;
        later in the step the robot's current marginal is intersected with the message.
        """
        if self.pristine:
            own, other = (marg_z, marg_L), (z_in, L_in)
            combine = method.combine
            z, L, w = combine(own, other) if self.owner < self.neighbour else combine(other, own)
            if self.owner > self.neighbour:
                w = 1.0 - w
            return z - marg_z, L - marg_L, w
        return method.factor(marg_z, marg_L, z_in, L_in)

    def snapshot(self):
        """Counters as a plain dict."""
        return {"neighbour": self.neighbour, "common": list(self.common.names),
                "sent": self.sent, "delivered": self.delivered, "fused": self.fused,
                "fused_cf": self.fused_cf, "fused_ci": self.fused_ci, "fallback": dict(self.fallback),
                "rejected": dict(self.rejected), "omega": self.omega,
                "last_stamp": self.last_stamp}

    def restart(self):
        """Forget this end's account (after a re-initialisation of common variables): the next
        exchange is fused by intersection at both ends, as after a restart (:mod:`.channel`)."""
        self.previous = None


class Agent:
    """One robot's filter and fusion state.

    Parameters
    ----------
    name : str
        Robot name (``"robot1"``).
    prior : InfoGaussian
        Prior over the robot's own variables :math:`\\chi^i`; its scope fixes the order.
    dynamics : mapping Variable -> Dynamics
        A model for every variable of the scope.
    neighbours : mapping str -> iterable of Variable
        For each neighbour, the common variables :math:`\\chi_C^{ij}` (a subset of the scope).
    rule : str or FusionRule
        ``hs_cf`` (default), ``hs_ci``, ``hs_ici``, ``naive`` or ``isolated``.
    conservative : str or ConservativeScheme
        ``conditional`` (default), ``uniform`` (the paper's deflation) or ``none``.
    holders : mapping Variable -> collection of str, optional
        For each variable, the names of all robots that estimate it (from the
        scenario). Default: this robot and the neighbours sharing it.
    rule_options : dict, optional
        Keyword options of the rule (``{"criterion": "trace"}`` for ``hs_ci`` and ``hs_ici``).
    filter_options : dict, optional
        Options of the :class:`~.graph.InformationFilter` (``max_iterations``, ``tolerance``).
    gates : MessageGates, optional
    incarnation : int
        Id of this run of the robot, carried by its messages (a restarted robot picks a new one;
        0 offline).
    start_step : int
        Step of the prior (the team's step grid; later robots start later).
    trust : TrustSettings, optional
        Bounded trust in neighbours and lock-in recovery (:mod:`.trust`); None: neither.
    ceilings : mapping Variable -> InformationCeiling, optional
        The team's information ceiling per variable (checked with ``trust.ceiling_margin``).
    """

    def __init__(self, name, prior, dynamics, neighbours=None, rule="hs_cf",
                 conservative="conditional", holders=None, rule_options=None, filter_options=None, gates=None,
                 incarnation=0, start_step=0, trust=None, ceilings=None):
        self.name = str(name)
        self.incarnation = int(incarnation)
        self.gates = gates or MessageGates()
        self.rule = make_rule(rule, **(rule_options or {}))
        self.scheme = make_scheme(conservative)
        neighbours = dict(neighbours or {})
        if not self.rule.communicates:
            neighbours = {}
        for nb, common in neighbours.items():
            missing = [v for v in common if v not in prior.scope]
            if missing:
                raise UnknownVariableError(missing[0], "%s scope (common with %s)" % (self.name, nb))
        # Internal order: variables shared with nobody first, then each link's common
        # variables, so that common and non-common blocks are contiguous slices when the
        # topology allows it (it always does for one neighbour). Callers address
        # variables, never positions; :attr:`scope` gives the order of joint arrays.
        shared = []
        for nb in sorted(neighbours):
            shared += [v for v in sorted(neighbours[nb], key=lambda v: v.name) if v not in shared]
        order = Scope([v for v in prior.scope if v not in set(shared)] + shared)
        self.prior = prior.reordered(order)   # what a re-initialisation falls back on (reinitialize)
        self.filter = InformationFilter(self.prior, dynamics, label=self.name,
                                        **(filter_options or {}))
        self.filter.step = int(start_step)
        self.scope = self.filter.scope
        self.links = {}
        for nb, common in neighbours.items():
            if nb == self.name:
                raise InputError("%s: a robot cannot be its own neighbour" % self.name)
            # wire order of a link: its common variables sorted by name, at both ends
            common = Scope(sorted(set(common), key=lambda v: v.name))
            if not len(common):
                raise InputError("%s: link to %s has no common variables" % (self.name, nb))
            link = Link(self.name, nb, common, self.scope)
            link.incarnation = self.incarnation
            link.static = all(dynamics[v].static for v in common)
            if self.rule.uses_channel_filter:
                cp = prior.marginal(common)
                link.prior = (cp.zeta.copy(), cp.Lambda.copy())
                link.predictor = InformationFilter(cp, {v: dynamics[v] for v in common},
                                                   label="%s: channel filter to %s" % (self.name, nb))
                if link.static:   # (dynamic links: the first exchange is by CI, docs/conservative.md)
                    link.previous = link.prior_account(self.step)
            self.links[nb] = link
        if holders is None:
            holders = {v: {self.name} | {nb for nb, l in self.links.items() if v in l.common}
                       for v in self.scope}
        self.holders = {v: frozenset(holders.get(v, ())) | {self.name} for v in self.scope}
        shared_dyn = [v for v in self.scope
                      if not self.filter.dynamics[v].static and len(self.holders[v]) > 1
                      and self.links]
        multiplicity = len(frozenset().union(*[self.holders[v] for v in shared_dyn])) if shared_dyn else 1
        link_mult = [len(frozenset().union(*[self.holders[v] for v in l.common if v in shared_dyn]))
                     for l in self.links.values()]
        self.layout = ConservativeLayout(self.scope, [l.common for l in self.links.values()],
                                         shared_dyn, multiplicity, link_mult)
        self._lam = 1.0
        # hs_cf on a dynamic link: keep the step's record for replays (a scheme that deflates the
        # channel filters would change their deflation with the replay: no replay then)
        self._records = (self.rule.uses_channel_filter and not self.scheme.deflates_channel_filters
                         and any(not l.static for l in self.links.values()))
        for link in self.links.values():
            link.can_replay = self._records and not link.static
        self._record = None
        self.replays_failed = 0   # replays not positive definite: the union rule's fusion kept (or undone)
        self.undone = []          # (neighbour, step) of fusions undone by settle (take_undone)
        self.phase = _MEASURE
        self.rejected_unknown = dict.fromkeys(REJECT_REASONS, 0)
        self.gated = {}    # measurement model name -> measurements left out by gate_measurements
        self._fused_now = set()   # neighbours fused in the current step
        self._last_nis = []       # NIS of the measurements _nis_pass looked at last (None: nonlinear)
        self.trust = trust
        self.ceilings = {v: c for v, c in (ceilings or {}).items() if v in self.scope} \
            if trust is not None and trust.ceiling_margin else {}
        self.monitor = OwnDataMonitor(trust) if trust is not None else None
        self.reinitializations = 0   # lock-ins recovered from (reinitialize)
        self.reinitialized = []      # (step, variable names) of each re-initialisation
        for link in self.links.values():
            link.trust = LinkTrust(trust) if trust is not None else None

    # ------------------------------------------------------------------ helpers
    @property
    def lam(self):
        """Deflation constant of the last prediction (1 = nothing deflated)."""
        self.settle()
        lam = self._lam
        if lam.__class__ is not float:
            lam = self._lam = float(lam)
        return lam

    @property
    def step(self):
        """Current filter step (0 = prior)."""
        return self.filter.step

    def variable(self, name):
        """The variable of this robot called exactly ``name``."""
        return self.scope.by_name(name)

    def _link(self, neighbour):
        try:
            return self.links[neighbour]
        except KeyError:
            raise InputError("%s has no link to %r (neighbours: %s)"
                             % (self.name, neighbour, ", ".join(sorted(self.links)) or "none"))

    # ------------------------------------------------------------------ filtering
    def start_at(self, step):
        """Move the prior to grid step ``step`` (a later one), before anything else happened.

        For a robot that joins a running team: the prior is the same at any step, only its step
        number changes. Raises :class:`PhaseError` once the agent has predicted, fused or built
        a message.
        """
        step = int(step)
        if (self.filter.version or any(lk.outbox is not None for lk in self.links.values())
                or step < self.filter.step):
            raise PhaseError("%s: cannot move the start from step %d to %d once the filter has run"
                             % (self.name, self.filter.step, step))
        self.filter.step = step
        for link in self.links.values():
            if link.previous is not None:   # static links: the prior is the first common part
                link.previous = link.prior_account(step)

    def predict(self, to_step=None, controls=None):
        """Predict to ``to_step`` (default: the next step), one step of the models at a time.

        Each step marginalizes the past state, applies conservative filtering and
        predicts the channel filters. Unconfirmed outgoing messages of the step
        being left count as not delivered.

        Parameters
        ----------
        to_step : int, optional
            Step to predict to; must be later than :attr:`step`.
        controls : mapping Variable -> array_like, optional
            Control inputs, applied at every step predicted; entries of variables this
            robot does not hold are ignored (a team-wide broadcast is fine).
        """
        target = self.step + 1 if to_step is None else int(to_step)
        if target <= self.step:
            raise PhaseError("%s: cannot predict from step %d to step %d" % (self.name, self.step, target))
        while self.step < target:
            self._predict_once(controls)

    def _predict_once(self, controls):
        self.settle()
        fused = self._fused_now
        for nb, link in self.links.items():   # close the step being left: each end's account
            prev = link.previous
            if prev is not None and prev.mode == PRIOR and prev.step == self.step and link.outbox is None:
                continue   # static common variables: still the common prior (measurements only add to it)
            clean = not (fused - {nb})
            # the common marginal after the step's fusions, for the next exchange's union rule: needed
            # only when this end fused the peer and another link too (channel.union_parts)
            after = None
            if self.rule.uses_channel_filter and not link.static and self._needs_after(link, clean):
                after = schur_marginal(self.filter.zeta, self.filter.Lambda, link.block, link.rest, link.label_rest)
            link.close_step(self.step, clean=clean, after=after)
        self._fused_now = set()
        f = self.filter
        self._record = (StepRecord((f.zeta, f.Lambda), f.step, f.linearization_point, controls)
                        if self._records else None)   # (the filter replaces its arrays, never edits them)
        lam = self._commit_prediction(controls)
        if self._record is not None:
            self._record.predicted = (f.zeta, f.Lambda)
        for link in self.links.values():
            link.controls = controls
            link.deflation = float(lam) if self.scheme.deflates_channel_filters else 1.0
            link.outbox = None
            link.outbox_counted = False
            link.confirmed = link.delivered_now = False
        self._lam = lam
        self.phase = _MEASURE

    def _needs_after(self, link, clean):
        """Whether the peer may need this end's common marginal after the step being closed
        (``Header.prev_after``): for the union rule when this end fused the peer and another link
        (:func:`.channel.union_parts`); with ``resend`` (:class:`.fusion.HsCf`), also when this end
        fused another link but not the peer's message, and (``both_ends``) when it fused the peer's
        message by the channel filter (the peer may have missed this end's message, and cannot tell
        what this end holds) (:func:`.channel.resent_union_parts`), unless the step's ack said the
        peer needs none."""
        mode = link.mode
        if mode in (FUSED_CF, FUSED_CI) and not clean:
            return True
        resend = self.rule.resend
        if resend == "none":
            return False
        # an ack tells what the peer holds: a marginal it cannot use is not sent (the estimates do
        # not depend on it: the union rule reads it only where the peer missed or the ack is lost)
        if mode == NOT_FUSED:   # needed if the peer fused this end's message
            return not clean and link.outbox is not None and not (link.confirmed and not link.delivered_now)
        # (both_ends) needed if the peer missed it
        return resend == "both_ends" and mode == FUSED_CF and not link.delivered_now

    def _commit_prediction(self, controls):
        """Predict one step with the conservative scheme and commit it; returns lambda."""
        p = self.filter.propagate(controls)
        res = self.scheme.apply(p, self.layout)
        if res is None:
            self.filter.commit(p)
            return 1.0
        z, L, lam = res
        self.filter.commit_information(z, L)
        return lam

    def _replayed(self, pads):
        """The joint of the current step had the previous step ended with ``pads`` (a list of
        ``(block, zeta, Lambda)``) more information: the previous prediction, the step's
        measurements and its fusion factors done again (docs/conservative.md, "Replaying the
        prediction"). Returns ``(zeta, Lambda, lambda)``; the filter is left as it was."""
        f, rec = self.filter, self._record
        saved = (f.zeta, f.Lambda, f.step, f.linearization_point)
        z, L = rec.base[0].copy(), rec.base[1].copy()
        for b, pz, pL in pads:
            _add_block(z, L, b, pz, pL)
        try:
            f.rewind(z, L, rec.step)
            f.linearization_point = rec.point
            lam = self._commit_prediction(rec.controls)
            # zeta is a new array of this prediction, no longer the filter's after the rewind; Lambda is
            # copied: the scheme's lazy lambda (ConditionalInflation) still reads the committed one
            z, L = f.zeta, f.Lambda.copy()
        finally:
            f.rewind(saved[0], saved[1], saved[2])
            f.linearization_point = saved[3]
        if rec.measured is not None:   # what the step's measurement updates added
            z += rec.measured[0] - rec.predicted[0]
            L += rec.measured[1] - rec.predicted[1]
        for b, dz, dL in rec.factors:
            _add_block(z, L, b, dz, dL)
        return z, L, lam

    def settle(self):
        """Do the replays that fusions of this step left pending, in one prediction: the state
        is then as if each replay had been done at its fusion (the same pads, measurements and
        factors; docs/conservative.md, "Replaying the prediction"). Called before anything reads
        the joint. If the replayed joint is not positive definite, the fusions keep the union
        rule's factors instead (counted in :attr:`replays_failed`); if that joint is not
        positive definite either, or its mean is out of bounds, the pending fusions are undone
        (:meth:`_undo`)."""
        rec = self._record
        if rec is None or not rec.pending:
            return
        f = self.filter
        pending, rec.pending = rec.pending, []
        pads = rec.pads + [(fac[0], pad[0], pad[1]) for _, pad, _, fac in pending]
        try:
            z, L, lam = self._replayed(pads)
            c = cholesky(L, "joint information after the replay", clean=1)
        except NotPositiveDefiniteError:
            self.replays_failed += 1
            z, L = f.zeta.copy(), f.Lambda.copy()
            for _, _, alt, fac in pending:
                _add_block(z, L, fac[0], alt[0], alt[1])
            c, reason = self._checked(z, L, "joint information with the union rule's fusion")
            if c is None:
                return self._undo(pending, reason)
            for _, _, alt, fac in pending:   # the step's record holds the union rule's factors now
                k = next(i for i, x in enumerate(rec.factors) if x is fac)
                rec.factors[k] = (fac[0], fac[1] + alt[0], fac[2] + alt[1])
            f.set_information(z, L, chol=c)
            return
        rec.pads = pads
        f.set_information(z, L, chol=c)
        self._lam = lam

    def _checked(self, z, L, what):
        """``(cholesky factor, None)`` of a joint that is positive definite with its mean in
        bounds, or ``(None, reason)`` (a rejection reason)."""
        try:
            c = cholesky(L, what, clean=1)
        except NotPositiveDefiniteError:
            return None, "not_positive_definite"
        if not (np.abs(chol_solve(c, z)).max() <= self.gates.mean_max):
            return None, "out_of_bounds"
        return c, None

    def _undo(self, pending, reason):
        """Take the pending fusions out of the joint, as if their messages had been rejected:
        counted under ``reason`` per sender (and in :attr:`undone`), and each link's account of
        the step says not fused, so the next exchange reconciles as after a lost message
        (:func:`.channel.reconcile`). If the joint without them is not valid either (a later
        fusion of the step needed them), every fusion of the step is taken out: the joint is
        then the one after the step's measurements, which was valid."""
        f, rec = self.filter, self._record
        z, L = f.zeta.copy(), f.Lambda.copy()
        for _, _, _, fac in pending:
            _add_block(z, L, fac[0], -fac[1], -fac[2])
        c, _ = self._checked(z, L, "joint information with the pending fusions undone")
        if c is None:
            links = [link for link in self.links.values() if link.neighbour in self._fused_now]
            z, L = rec.measured[0].copy(), rec.measured[1].copy()
            c = cholesky(L, "joint information after the step's measurements", clean=1)
            rec.factors, rec.pads = [], []
        else:
            links = [p[0] for p in pending]
            gone = [p[3] for p in pending]
            rec.factors = [x for x in rec.factors if not any(x is g for g in gone)]
        for link in links:
            link.undo_fusion()
            self._fused_now.discard(link.neighbour)
            self.reject(link.neighbour, reason)
            self.undone.append((link.neighbour, self.step))
        f.set_information(z, L, chol=c)

    def take_undone(self):
        """The fusions undone since the last call, as ``(neighbour, step)``; clears the list."""
        out, self.undone = self.undone, []
        return out

    def linearize_at(self, values):
        """Linearize this robot's nonlinear models at ``values`` (mapping Variable -> value, extra
        entries ignored) instead of its mean; ``None`` returns to the mean. An evaluation mode:
        see :meth:`.InformationFilter.linearize_at`."""
        self.filter.linearize_at(values)

    def gate_measurements(self, measurements, confidence):
        """The measurements whose NIS against the predicted estimate is below the
        :math:`\\chi^2_{\\dim z}(` ``confidence`` :math:`)` quantile (linear models; others pass).

        Counts those left out per model (:attr:`gated`: a motion-capture glitch, a swapped body).
        With trust checks on, it also watches for lock-in (:class:`.trust.OwnDataMonitor`): a
        variable of which more than half of the step's own measurements were gated is noted, and
        one noted in ``lockin_gated`` of the last ``lockin_window`` steps that measured it is
        re-initialised (:meth:`reinitialize`); the step's measurements are then gated again against
        the new estimate. Call before :meth:`update`, on the predicted estimate.
        """
        passed = self._nis_pass(measurements, confidence)
        if self.monitor is not None:
            locked = self.monitor.record(*self._gated_variables(measurements, passed))
            if locked:
                self.reinitialize(locked)
                passed = self._nis_pass(measurements, confidence)
            self.monitor.record_nis(sum(e for e, ok in zip(self._last_nis, passed) if ok and e is not None),
                                    sum(m.model.dim for m, e, ok in zip(measurements, self._last_nis, passed)
                                        if ok and e is not None))
        kept = []
        for m, ok in zip(measurements, passed):
            if not ok:
                self.gated[m.model.name] = self.gated.get(m.model.name, 0) + 1
                continue
            kept.append(m)
        return kept

    def _nis_pass(self, measurements, confidence):
        """Per measurement, whether it passes the NIS gate (nonlinear models always pass)."""
        out, self._last_nis = [], []
        for m in measurements:
            e = self.filter.nis(m)
            self._last_nis.append(e)
            out.append(e is None or e <= self.gates.nis_threshold(m.model.dim, confidence))
        return out

    @staticmethod
    def _gated_variables(measurements, passed):
        """``(measured, gated)``: the variables of the step's linear measurements, and those of
        which more than half of these measurements were gated."""
        seen, bad = {}, {}
        for m, ok in zip(measurements, passed):
            if not m.model.linear:
                continue
            for v in m.model.variables:
                seen[v] = seen.get(v, 0) + 1
                if not ok:
                    bad[v] = bad.get(v, 0) + 1
        return list(seen), {v for v, n in bad.items() if 2 * n > seen[v]}

    def reinitialize(self, variables, weight=0.9):
        """Start the estimate of ``variables`` again from their prior (lock-in recovery).

        The joint becomes the covariance intersection of the current marginal of the other
        variables and the prior of ``variables``,

        .. math:: \\Lambda' = \\operatorname{diag}(w \\bar\\Lambda_R,\\ (1 - w) \\Lambda^0_V),\\qquad
                  \\zeta' = (w \\bar\\zeta_R,\\ (1 - w) \\zeta^0_V)

        consistent whatever the unknown correlation of the two (Julier & Uhlmann 1997;
        docs/theory.md §12.3), with :math:`w` = ``weight``. Every link sharing one of them forgets
        its account (:meth:`Link.restart`: the next exchange is an intersection at both ends) and,
        with trust checks on, refuses the neighbour's messages for ``recovery_steps``, so that the
        variables are re-acquired from the robot's own measurements first. No replay is done in
        this step. Only in the measurement phase (before the step's messages are built).
        """
        if self.phase == _FUSION:
            raise PhaseError("%s: reinitialize() after the fusion phase of step %d began" % (self.name, self.step))
        vs = Scope([self.variable(v) if not isinstance(v, Variable) else v for v in variables])
        f = self.filter
        vi = self.scope.indices(vs)
        rest = self.scope.difference(vs)
        ri = self.scope.indices(rest)
        z, L = np.zeros(self.scope.dim), np.zeros((self.scope.dim, self.scope.dim))
        pz, pL = schur_marginal(self.prior.zeta, self.prior.Lambda, vi, ri, "%s: prior" % self.name) \
            if len(rest) else (self.prior.zeta, self.prior.Lambda)
        z[vi] = (1.0 - weight) * pz
        L[np.ix_(vi, vi)] = (1.0 - weight) * pL
        if len(rest):
            rz, rL = schur_marginal(f.zeta, f.Lambda, ri, vi, "%s: variables kept" % self.name)
            z[ri] = weight * rz
            L[np.ix_(ri, ri)] = weight * rL
        c = cholesky(L, "%s: joint information after re-initialising %s" % (self.name, ", ".join(vs.names)),
                     clean=1)
        f.set_information(z, L, chol=c)
        self._record = None
        vset = set(vs)
        for link in self.links.values():
            if vset & set(link.common):
                link.restart()
                if link.trust is not None:
                    link.trust.recover(self.step)
        self.reinitializations += 1
        self.reinitialized.append((self.step, tuple(vs.names)))
        if self.monitor is not None:
            for v in vs:
                self.monitor.history.pop(v, None)

    def update(self, measurements):
        """Add this step's measurement factors (before the fusion phase of the step)."""
        if self.phase == _FUSION:
            raise PhaseError("%s: measurements for step %d arrived after its fusion phase began"
                             % (self.name, self.step))
        self.filter.update(measurements)

    # ------------------------------------------------------------------ fusion
    def _open_fusion(self, stamp=0.0):
        if self.phase == _FUSION:
            return
        f = self.filter
        z, L = f.zeta, f.Lambda
        if self._record is not None:
            self._record.measured = (z, L)
        for link in self.links.values():
            if link.trailing is not None:   # common block last: read the marginal off the Cholesky factor
                mz, mL = trailing_marginal(z, f.cholesky(), link.trailing)
            else:
                mz, mL = schur_marginal(z, L, link.block, link.rest, link.label_rest)
            link.marginal = (self.filter.version, mz, mL)
            pz, pL = self.rule.outgoing(link, mz, mL)
            link.seq += 1
            link.outbox = FusionMessage(self.name, link.neighbour, self.step, self.rule.name,
                                        link.common.variables, pz, pL, seq=link.seq, stamp=stamp,
                                        header=Header.of(link.previous, self.step, self.incarnation))
        self.phase = _FUSION

    def outgoing(self, neighbour, stamp=0.0):
        """The message for ``neighbour`` at the current step (from the pre-fusion state).

        Calling it again in the same step returns the same message.
        """
        link = self._link(neighbour)
        self._open_fusion(stamp)
        if not link.outbox_counted:
            link.sent += 1
            link.outbox_counted = True
        out = link.outbox
        # the cached outbox is never changed: another stamp gets a new object (arrays shared)
        return out if out.stamp == stamp else out.with_stamp(stamp)

    def outgoing_all(self, stamp=0.0):
        """Messages for every neighbour, in neighbour order."""
        return [self.outgoing(nb, stamp) for nb in self.links]

    def confirm(self, message, delivered):
        """Tell the agent whether its outgoing ``message`` was delivered.

        Must be called in the step the message was produced in. It feeds the link's counters
        only: no rule's estimate depends on it (``hs_cf`` reconciles from the messages' accounts,
        :mod:`.channel`).
        """
        link = self._link(message.recipient)
        out = link.outbox
        if out is None or (message is not out and (message.step != out.step or message.seq != out.seq)):
            raise PhaseError("%s: confirm() of a message that is not the current outgoing "
                             "message to %s (step %d)" % (self.name, message.recipient, message.step))
        if link.confirmed:
            raise PhaseError("%s: message to %s at step %d confirmed twice"
                             % (self.name, message.recipient, message.step))
        link.confirmed = True
        if delivered:
            link.delivered += 1
            link.delivered_now = True

    def acknowledge(self, neighbour, step, seq, delivered):
        """Confirm the outgoing message to ``neighbour`` identified by ``(step, seq)`` (an ack).

        Returns True if it is the current, not yet confirmed message and was confirmed;
        False (and nothing changes) for an ack of an older step or a second ack.
        """
        link = self._link(neighbour)
        out = link.outbox
        if out is None or link.confirmed or (step, seq) != (out.step, out.seq) or out.step != self.step:
            return False
        self.confirm(out, delivered)
        return True

    def reject(self, sender, reason):
        """Count a rejection decided outside the engine (e.g. by a ROS decoder)."""
        if reason not in REJECT_REASONS:
            raise InputError("unknown rejection reason %r" % (reason,))
        bucket = self.links[sender].rejected if sender in self.links else self.rejected_unknown
        bucket[reason] += 1

    def _reject(self, sender, reason, detail):
        self.reject(sender, reason)
        raise MessageError(reason, "%s <- %s: %s" % (self.name, sender, detail))

    def check_message(self, msg):
        """Validate a received message, content first, then its step; raises :class:`MessageError`
        (counted under one reason) or returns ``(link, zeta, Lambda, after)`` in the link's order."""
        checked = self.check_content(msg)
        self.check_timing(checked[0], msg)
        return checked

    def check_timing(self, link, msg):
        """The message is for the current step and the first one fused from its sender in it."""
        step = self.filter.step
        if msg.step != step:
            self._reject(msg.sender, "stale" if msg.step < step else "future",
                         "message for step %d, robot at step %d" % (msg.step, step))
        if link.received_step == step:
            self._reject(msg.sender, "duplicate", "a message for step %d was already fused" % msg.step)

    def check_content(self, msg):
        """Validate what a message says (not when): sender, recipient, rule, variables, array
        shapes, finiteness, symmetry and the :class:`MessageGates`. Raises :class:`MessageError`
        (counted) or returns ``(link, zeta, Lambda, after)`` in the link's order; ``after`` is the
        sender's common marginal after its previous step (``Header.prev_after``) or None."""
        s = msg.sender
        link = self.links.get(s)
        if link is None:
            self._reject(s, "unknown_sender", "%r is not a neighbour" % (s,))
        if msg.recipient != self.name:
            self._reject(s, "wrong_recipient", "addressed to %r" % (msg.recipient,))
        if msg.rule != self.rule.name:
            self._reject(s, "wrong_rule", "rule %r, this robot runs %r" % (msg.rule, self.rule.name))
        perm = None
        if msg.variables is not link.common.variables and tuple(msg.variables) != link.common.variables:
            perm = self._permutation(link, tuple(msg.variables))
            if perm is None:
                self._reject(s, "unknown_variable", "variables (%s), link has (%s)"
                             % (", ".join(getattr(v, "name", str(v)) for v in msg.variables),
                                ", ".join(link.common.names)))
        n = link.common.dim
        z, L = self._checked_arrays(s, msg.zeta, msg.Lambda, n, "")
        pa = getattr(getattr(msg, "header", None), "prev_after", None)
        after = None
        if pa is not None:
            try:
                pz, pL = pa
            except (TypeError, ValueError):
                self._reject(s, "wrong_dims", "the marginal after the previous step is not a (zeta, Lambda) pair")
            after = self._checked_arrays(s, pz, pL, n, "the marginal after the previous step: ")
        if perm is not None:
            z = z[perm]
            L = L[np.ix_(perm, perm)]
            if after is not None:
                after = (after[0][perm], after[1][np.ix_(perm, perm)])
        return link, z, L, after

    def _checked_arrays(self, s, zeta, Lambda, n, what):
        """``(zeta, Lambda)`` of a message from ``s`` as float arrays, checked for shapes, finiteness,
        symmetry and :attr:`MessageGates.information_max`; ``what`` prefixes the rejection's detail
        (the message's own arrays: empty; ``Header.prev_after``: its name)."""
        try:
            z = np.asarray(zeta, dtype=float)
            L = np.asarray(Lambda, dtype=float)
        except (TypeError, ValueError):
            self._reject(s, "wrong_dims", what + "arrays are not numeric")
        if z.shape != (n,) or L.shape != (n, n):
            self._reject(s, "wrong_dims", what + "shapes %s and %s, expected (%d,) and (%d, %d)"
                         % (z.shape, L.shape, n, n, n))
        if n:
            mz, mL = np.abs(z).max(), np.abs(L).max()   # NaN and inf propagate into these maxima
            if not math.isfinite(mz + mL):
                self._reject(s, "non_finite", what + "NaN or infinite values")
            # linalg.is_symmetric(L), with its max |L| already at hand: max |L - L^T| <= rtol max(1, max |L|)
            if not np.abs(L - L.T).max() <= SYMMETRY_RTOL * max(1.0, mL):
                self._reject(s, "not_symmetric", what + "max |L - L^T| = %.3g" % asymmetry(L))
            g = self.gates.information_max
            if mz > g or mL > g:
                self._reject(s, "out_of_bounds", what + "information entries up to %.3g, bound %.3g"
                             % (max(mz, mL), g))
        return z, L

    def _check_consistency(self, sender, link, mz, mL, z_in, L_in, threshold):
        """Track-to-track consistency of a message with the robot's own common marginal.

        .. math:: d = \\mu_j - \\mu_i,\\qquad \\chi^2 = d^T (P_i + P_j)^{-1} d
                  \\le \\chi^2_n(1 - \\alpha)

        (Bar-Shalom, Li & Kirubarajan 2001, 11.2.2; docs/theory.md §10): :math:`P_i + P_j` bounds
        the covariance of the difference when the two estimates are positively correlated
        (they share the common information), so the test is conservative. The sender's
        marginal is the message itself (every rule sends its marginal). Rejects ``inconsistent``
        (a trust failure of the link, :mod:`.trust`). With trust checks on, the values of the
        link's last ``consistency_window`` messages are also judged together,
        :math:`\\sum_m \\chi^2_m \\le \\chi^2_{\\sum n_m}(1 - \\alpha)` (each term is at most
        :math:`\\chi^2_n`-distributed; docs/theory.md §12.2): a teammate whose messages are each
        plausible but together too confident is rejected ``inconsistent_window``.
        """
        try:
            c_i = cholesky(mL, "own common marginal")
            c_j = cholesky(L_in, "sender's common marginal")
        except NotPositiveDefiniteError:
            self._reject(sender, "not_positive_definite", "sender's common marginal not positive definite")
        n = len(mz)
        I = eye(n)
        P_i, P_j = chol_solve(c_i, I), chol_solve(c_j, I)
        d = P_j.dot(z_in) - P_i.dot(mz)
        chi = float(d.dot(np.linalg.solve(P_i + P_j, d)))
        if not chi <= threshold:
            self._distrust(sender, link, "inconsistent", "chi2 = %.3g of the common estimates, gate %.3g"
                           % (chi, threshold))
        trust = link.trust
        if trust is not None:
            conf = self.trust.window_confidence
            if not trust.window_ok(chi, n, lambda m: self.gates.nis_threshold(m, conf)):
                self._distrust(sender, link, "inconsistent_window",
                               "the last %d messages together exceed the chi2 quantile (this one %.3g)"
                               % (self.trust.consistency_window, chi))
        return chi

    def _distrust(self, sender, link, reason, detail):
        """Reject a message for a reason that counts against its sender (:data:`.trust.TRUST_FAILURES`):
        enough of them within the window quarantine the neighbour (:class:`.trust.LinkTrust`)."""
        if link.trust is not None and reason in TRUST_FAILURES:
            if link.trust.fail(self.step, reason):
                detail += "; %s quarantined for %d steps" % (sender, self.trust.quarantine_steps)
        self._reject(sender, reason, detail)

    def _check_ceiling(self, sender, link, L_in, step, what=""):
        """Each common variable's marginal information in a message against the team's information
        ceiling at ``step`` (:class:`.trust.InformationCeiling`): above ``ceiling_margin`` times it in
        any direction is rejected ``over_ceiling`` (a trust failure). ``what`` names the array."""
        margin = self.trust.ceiling_margin
        names = link.common.names
        if len(names) == 1:
            blocks = [(link.common.variables[0], L_in)]
        else:
            try:
                P = np.linalg.inv(L_in)
            except np.linalg.LinAlgError:
                self._reject(sender, "not_positive_definite", what + "information is singular")
            blocks = []
            for v in link.common:
                sl = link.common.slice(v)
                try:
                    blocks.append((v, np.linalg.inv(P[sl, sl])))
                except np.linalg.LinAlgError:
                    self._reject(sender, "not_positive_definite", what + "marginal of %s is singular" % v.name)
        for v, M in blocks:
            ceiling = self.ceilings.get(v)
            if ceiling is None:
                continue
            if ceiling.within(M, step, margin):
                continue
            x = ceiling.excess(M, step)
            if not x <= margin:
                self._distrust(sender, link, "over_ceiling", "%sinformation on %s is %.3g times the team's "
                               "ceiling at step %d (margin %g)" % (what, v.name, x, step, margin))

    @staticmethod
    def _permutation(link, variables):
        """Index array mapping a message's variable order to the link's, or None if they differ."""
        try:
            msg_scope = Scope(variables)
        except Exception:
            return None
        if set(msg_scope) != set(link.common):
            return None
        return msg_scope.indices(link.common)

    def receive(self, msg, checked=None):
        """Fuse a neighbour's message of the current step; returns the rule's info (e.g. omega).

        Raises :class:`MessageError` (and counts it) if the message is rejected; the
        state is then unchanged. ``checked``: the result of :meth:`check_content` for this
        message, when the caller validated it already (only its timing is checked then).
        """
        if checked is None:
            link, z_in, L_in, after = self.check_message(msg)
        else:
            link, z_in, L_in, after = checked
            self.check_timing(link, msg)
        if link.trust is not None:
            self._check_trust(msg.sender, link, L_in, after)
        link.peer_after = after   # the sender's marginal after its previous step (hs_cf's union rule)
        self._open_fusion()
        f = self.filter
        Z, Lam = f.zeta, f.Lambda
        b = link.block
        info = {}
        gate = self.gates.consistency_threshold(link.common.dim)
        link.pristine = link.marginal[0] == f.version   # state unchanged since the outbox
        if self.rule.needs_own_marginal or gate is not None:
            if link.pristine:
                _, mz, mL = link.marginal
            elif gate is None and self.rule.own_marginal_on_demand:
                mz = mL = None   # a Schur complement saved unless the rule asks for it (below)
            else:
                mz, mL = schur_marginal(Z, Lam, b, link.rest, link.label_rest)
        else:
            mz = mL = None
        chi = None
        if gate is not None:   # (before pending replays are done: a gross-error gate)
            chi = self._check_consistency(msg.sender, link, mz, mL, z_in, L_in, gate)
        try:
            out = self.rule.fuse(link, mz, mL, z_in, L_in, msg)
            if out is None:   # the rule needs the own marginal after all: the same Schur complement
                mz, mL = schur_marginal(Z, Lam, b, link.rest, link.label_rest)
                out = self.rule.fuse(link, mz, mL, z_in, L_in, msg)
            dz, dL, info = out
            if info.get("mode") == "ci" and self._record is not None and self._record.pending:
                # an intersection with the own marginal: do the pending replays first
                self.settle()
                Z, Lam = f.zeta, f.Lambda
                mz, mL = schur_marginal(Z, Lam, b, link.rest, link.label_rest)
                dz, dL, info = self.rule.fuse(link, mz, mL, z_in, L_in, msg)
        except InputError as e:
            self._reject(msg.sender, "not_positive_definite", str(e))
        pad = info.pop("replay", None)        # hs_cf: replay the previous step with the peer's extra
        alt = info.pop("union_factor", None)  # common information (pending until read), or keep this
        newL = Lam.copy()
        newz = Z.copy()
        _add_block(newz, newL, b, dz, dL)
        try:   # clean: cached as the filter's factor
            c = cholesky(newL, "joint information after fusion", clean=1)
        except NotPositiveDefiniteError:
            self._reject(msg.sender, "not_positive_definite",
                         "joint information not positive definite after fusion")
        mu = chol_solve(c, newz)   # the fused mean must stay physical (and finite: R^-1 overflow)
        if not (np.abs(mu).max() <= self.gates.mean_max):
            self._reject(msg.sender, "out_of_bounds", "fused mean up to %.3g, bound %.3g"
                         % (np.abs(mu).max(), self.gates.mean_max))
        f.set_information(newz, newL, chol=c)
        if chi is not None and link.trust is not None:
            link.trust.accept(chi, link.common.dim)
        rec = self._record
        if rec is not None:
            fac = (b, dz, dL)
            if pad is not None:
                rec.pending.append((link, pad, (alt[0] - dz, alt[1] - dL), fac))
            rec.factors.append(fac)
        mode = info.pop("mode", None)
        if mode is not None:   # hs_cf: this end's account of the step (channel.LinkStep)
            link.peer, link.peer_incarnation = (z_in, L_in), msg.incarnation
            if mode == "cf":
                link.mode, link.channel_used = FUSED_CF, info.pop("channel")
                link.fused_cf += 1
            else:
                link.mode = FUSED_CI
                link.fused_ci += 1
                link.fallback[info.pop("reason")] += 1
        self._fused_now.add(link.neighbour)
        link.received_step = self.step
        link.fused += 1
        link.last_stamp = msg.stamp
        if "omega" in info:
            link.omega = info["omega"]
        return info

    def _check_trust(self, sender, link, L_in, after):
        """The trust checks before fusion: the neighbour is not in quarantine (``quarantined``,
        not a failure of its own) and neither the message nor the marginal after its previous step
        that it carries claims more than the information ceiling (``over_ceiling``)."""
        step = self.step
        if link.trust.quarantined(step):
            self._reject(sender, "quarantined", "%s for %d more steps (%s)" % (
                "recovering: no fusion on re-initialised variables" if link.trust.recovering
                else "quarantined after repeated %s" % link.trust.reason, link.trust.remaining(step),
                "since a re-initialisation" if link.trust.recovering else "trust failures"))
        if self.ceilings:
            self._check_ceiling(sender, link, L_in, step)
            if after is not None:
                self._check_ceiling(sender, link, after[1], step - 1, "the marginal after the previous step: ")

    # ------------------------------------------------------------------ reading
    def estimate(self, v):
        """``(mean, cov)`` of one variable (a :class:`Variable` or its exact name)."""
        if not isinstance(v, Variable):
            v = self.variable(v)
        self.settle()
        return self.filter.estimate(v)

    def estimates(self):
        """``{name: (mean, cov)}`` for every variable of the robot."""
        self.settle()
        return {v.name: self.filter.estimate(v) for v in self.scope}

    def moments(self, copy=True):
        """``(mean, cov)`` of the robot's whole joint (scope order).

        ``copy=False`` returns the filter's cached arrays, valid until the next change of
        the estimate; the caller must not modify them (for callers that copy anyway)."""
        self.settle()
        mu, cov = self.filter.moments()
        return (mu.copy(), cov.copy()) if copy else (mu, cov)

    def information(self):
        """The robot's joint in information form (a copy)."""
        self.settle()
        return self.filter.information()

    def diagnostics(self):
        """Lambda, omega and counters as a plain dict."""
        return {"robot": self.name, "step": self.step, "rule": self.rule.name,
                "conservative": self.scheme.name, "lambda": self.lam,
                "links": {nb: l.snapshot() for nb, l in self.links.items()},
                "rejected_unknown_sender": dict(self.rejected_unknown), "gated": dict(self.gated),
                "replays_failed": self.replays_failed, "trust": self.trust_state()}

    def trust_state(self):
        """The trust mechanisms' state as a plain dict (None without trust checks): per link its
        quarantine, failures and reason; the re-initialisations; per variable the share of recent
        steps that gated an own measurement of it (the lock-in signal, where above 0)."""
        if self.trust is None:
            return None
        step = self.step
        return {"links": {nb: l.trust.snapshot(step) for nb, l in self.links.items()},
                "reinitializations": self.reinitializations,
                "reinitialized": [(k, list(names)) for k, names in self.reinitialized[-5:]],
                "gated_share": {v.name: x for v, x in ((v, self.monitor.share(v)) for v in self.scope) if x > 0},
                "own_nis": self.monitor.nis_excess(lambda n: self.gates.nis_threshold(n, self.trust.window_confidence))}


def centralized(prior, dynamics, name="centralized", filter_options=None):
    """The centralized reference: one agent over the global state, fed every measurement."""
    return Agent(name, prior, dynamics, neighbours={}, rule="isolated", conservative="none",
                 filter_options=filter_options)
