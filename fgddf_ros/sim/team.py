"""Run a team of agents (or the centralized estimator) over a recorded or simulated run.

This is the offline runner shared by the demo, the Monte Carlo study and the tests: the team
driver (:mod:`fgddf_ros.runtime.team`) over engine agents with the seeded drop draw of the ROS
nodes; it calls exactly the :class:`~fgddf_ros.engine.Agent` API the ROS node calls.
"""
import time

import numpy as np

from ..engine import MessageError
from ..runtime.delivery import SeededDelivery
from ..runtime.records import EstimateRecord
from ..runtime.team import AgentMember, TeamDriver, linearizes_at_truth, predict_step


class RunResult:
    """Estimates and diagnostics of one run of one rule.

    Attributes
    ----------
    rule : str
    scopes : dict robot -> Scope
    joint_mean, joint_cov : dict robot -> ndarray
        ``(steps, n)`` and ``(steps, n, n)``: the robot's whole joint after step k in row k-1.
    means, covs : dict robot -> dict Variable -> ndarray
        Per-variable views into the joint arrays: ``(steps, dim)`` and ``(steps, dim, dim)``.
    lam : dict robot -> ndarray (steps,)
    omega : dict robot -> dict neighbour -> ndarray (steps,), NaN where no fusion
    floats_sent : dict robot -> int
        Numbers sent over all links and steps (n(n+3)/2 per message).
    step_time : dict robot -> ndarray (steps,)
        Wall time of the robot's step (predict, update, messages, fusion) [s].
    diagnostics : dict robot -> dict
        The agents' final diagnostics.
    delivery : dict (sender, recipient) -> ndarray of bool (steps,)
        Whether the link's message of each step arrived (:func:`run_team`; the information
        sets of :mod:`~fgddf_ros.sim.bound`).
    """

    def __init__(self, rule):
        self.rule = rule
        self.scopes = {}
        self.joint_mean = {}
        self.joint_cov = {}
        self.means = {}
        self.covs = {}
        self.lam = {}
        self.omega = {}
        self.floats_sent = {}
        self.messages_sent = {}
        self.step_time = {}
        self.diagnostics = {}
        self.delivery = {}

    def allocate(self, name, scope, steps):
        """Arrays for ``steps`` steps of filter ``name`` over ``scope`` (filled by the runners)."""
        self.scopes[name] = scope
        M = self.joint_mean[name] = np.zeros((steps, scope.dim))
        C = self.joint_cov[name] = np.zeros((steps, scope.dim, scope.dim))
        self.means[name] = {v: M[:, scope.slice(v)] for v in scope}
        self.covs[name] = {v: C[:, scope.slice(v), scope.slice(v)] for v in scope}
        self.lam[name] = np.ones(steps)
        self.step_time[name] = np.zeros(steps)
        self.floats_sent[name] = 0
        self.messages_sent[name] = 0

    def records(self, name, dt=0.0):
        """Filter ``name``'s estimates as :class:`~fgddf_ros.runtime.records.EstimateRecord` objects,
        one per step (row ``k`` is step ``k + 1``, stamped ``(k + 1) dt``), whose ``mean`` and ``cov``
        are views of the rows (no copy; inputs not kept offline: ``sent``, ``confirmed`` None, and
        ``fused``, ``measurements`` empty whatever the step fused or measured).

        The arrays stay the store: every consumer of a run (the Monte Carlo metrics, the bound, the
        loss sweep, the bench) reads them vectorised over steps, which records would have to be
        stacked into (a copy per read); this gives the record view to code that reads estimates."""
        scope = self.scopes[name]
        names, dims = tuple(scope.names), tuple(v.dim for v in scope)
        M, C, lam = self.joint_mean[name], self.joint_cov[name], self.lam[name]
        return [EstimateRecord(robot=name, step=k + 1, stamp=(k + 1) * dt, rule=self.rule, variables=names,
                               dims=dims, mean=M[k], cov=C[k], deflation=float(lam[k]), confirmed=None, sent=None)
                for k in range(M.shape[0])]


def _store(res, name, agent, k):
    mu, cov = agent.moments(copy=False)   # copied into the result arrays below
    res.joint_mean[name][k] = mu
    res.joint_cov[name][k] = cov
    res.lam[name][k] = agent.lam


class _RunMember(AgentMember):
    """An :class:`~fgddf_ros.runtime.team.AgentMember` that writes its steps into a :class:`RunResult`:
    messages and numbers sent, the fusion weights (the member's ``omega`` store), the joint after
    each step (the step's pending replays are done in :meth:`finish`, part of the step's cost)."""

    def __init__(self, agent, rec, res, **kw):
        AgentMember.__init__(self, agent, rec, omega=res.omega[agent.name], **kw)
        self.res = res

    def step(self, k):
        msgs = AgentMember.step(self, k)
        if msgs:
            res, r = self.res, self.name
            for m in msgs:
                res.floats_sent[r] += m.floats
            res.messages_sent[r] += len(msgs)
        return msgs

    def finish(self, k):
        self.agent.settle()

    def record(self, k):
        _store(self.res, self.name, self.agent, k)


def run_team(sc, rec, rule=None, success_prob=None, seed=None, conservative=None, ci_criterion=None,
             robots=None, nis=None, consistency=None, ack_loss=0.0, linearize="mean", trust=None, forge=None,
             delivery=None, cf_resend=None):
    """Run every robot of ``sc`` with ``rule`` on recording ``rec``.

    The team is stepped by the one team driver (:class:`~fgddf_ros.runtime.team.TeamDriver`) over
    the engine agents. Message delivery is drawn by the recipient, per link, with probability
    ``success_prob`` (default: scenario's), from the same seeded generators the ROS node uses
    (:class:`~fgddf_ros.runtime.delivery.SeededDelivery` of ``seed``, default the recording's
    seed): one seed gives one drop pattern offline and over ROS. The sender is told whether
    its message was delivered (:meth:`Agent.confirm`) unless the ack is lost (probability
    ``ack_loss``, drawn per link from :func:`~fgddf_ros.runtime.protocol.ack_drop_generators`).
    ``nis``, ``consistency``: confidences of the measurement NIS gate and of the track-to-track
    message gate that the fusion nodes apply (default off here: the Monte Carlo study and
    ``make bench`` measure the filter itself; the gates' false-rejection rates are in docs/ros.md).
    ``linearize``: ``"mean"`` (the extended filter the robots run) or ``"truth"`` (nonlinear models
    linearized at the recorded truth before each prediction and update, :meth:`.Agent.linearize_at`).
    ``trust``: True for the fusion nodes' trust checks (:mod:`fgddf_ros.engine.trust`; default off,
    as the gates). ``forge``: optional ``callable(k, agents)`` returning messages delivered before
    the team's own in step ``k`` (an attacker holding the team key; the trust tests).
    ``delivery``: a delivery policy in place of the seeded draw (an object with ``arrives(msg, k)``
    and ``ack_arrives(msg, k)``, as :class:`~fgddf_ros.runtime.delivery.SeededDelivery`: a scripted
    drop pattern). ``cf_resend``: HS-CF's ``resend`` (default: the scenario's ``fusion.cf_resend``).
    """
    rule = rule or sc.rule
    p = sc.success_prob if success_prob is None else float(success_prob)
    seed = rec.seed if seed is None else seed
    names = list(robots or sc.robots)
    agents = {r: sc.make_agent(r, rule=rule, conservative=conservative, ci_criterion=ci_criterion,
                               consistency=consistency, trust=trust, cf_resend=cf_resend)
              for r in names}
    steps = rec.steps
    res = RunResult(rule)
    for r, a in agents.items():
        res.allocate(r, a.scope, steps)
        res.omega[r] = {nb: np.full(steps, np.nan) for nb in a.links}
    at_truth = linearizes_at_truth(linearize)
    guarded = bool(consistency or trust or forge is not None)
    members = [_RunMember(a, rec, res, at_truth=at_truth, nis=nis, guarded=guarded, dt=sc.dt)
               for a in agents.values()]

    def forged(k):
        for msg in forge(k, agents):
            try:
                agents[msg.recipient].receive(msg)
            except MessageError:
                pass   # counted by the recipient

    driver = TeamDriver(members, delivery or SeededDelivery(sc, names, p, seed, ack_loss), steps,
                        before_delivery=forged if forge is not None else None)
    driver.run()
    res.step_time, res.delivery = driver.step_time, driver.delivered
    for r, a in agents.items():
        res.diagnostics[r] = a.diagnostics()
    return res


def run_centralized(sc, rec, linearize="mean"):
    """The centralized estimator over the global state, fed every robot's measurements.

    ``linearize="truth"``: nonlinear models linearized at the recorded truth, so that it is the
    optimal filter of the linearized system the team's filters then share (an evaluation mode:
    their information matrices become comparable, docs/conservative.md)."""
    c = sc.make_centralized()
    steps = rec.steps
    res = RunResult("centralized")
    res.allocate("centralized", c.scope, steps)
    clock = time.perf_counter
    at_truth = linearizes_at_truth(linearize)
    for k in range(steps):
        t0 = clock()
        predict_step(c, rec, k, at_truth)
        c.update([m for r in sc.robots for m in rec.measurements[r][k]])
        res.step_time["centralized"][k] = clock() - t0
        _store(res, "centralized", c, k)
    return res


def run_rule(sc, rec, rule, **kw):
    """``run_centralized`` for ``rule == "centralized"``, else :func:`run_team`."""
    if rule == "centralized":
        return run_centralized(sc, rec, linearize=kw.get("linearize", "mean"))
    return run_team(sc, rec, rule=rule, **kw)
