"""The team driver: one loop that steps a team of robots and delivers their fusion messages.

Every step ``k`` of :meth:`TeamDriver.step` is

1. each member, in team order: predict, measure, send (:meth:`TeamMember.step` returns its
   fusion messages of the step);
2. an optional hook (``before_delivery(k)``: e.g. forged messages an attacker delivers first);
3. each message, in send order: the delivery policy says whether it arrives (:mod:`.delivery`);
   the recipient receives it (:meth:`TeamMember.receive`) and, if the policy lets the answer
   through, the sender is told (:meth:`TeamMember.acknowledge`);
4. each member finishes the step (:meth:`TeamMember.finish`) and records it
   (:meth:`TeamMember.record`).

The driver keeps the delivery pattern (:attr:`TeamDriver.delivered`) and each member's wall
time per step (:attr:`TeamDriver.step_time`: steps 1, 3 and the ``finish`` of 4, not the
hook nor ``record``).

Why the per-robot stepping sits behind :class:`TeamMember`: the same loop drives engine
:class:`~fgddf_ros.engine.Agent` objects directly (:class:`AgentMember`: the offline team runner,
:func:`fgddf_ros.sim.team.run_team`, the Monte Carlo study, hand-driven tests) and the fusion
node's :class:`~.robot.RobotRuntime` (the replay of a bag, :func:`fgddf_ros.analysis.replay.rerun`).
Driving the team through ``RobotRuntime`` measured 2.0-2.4x the CPU of driving the agents
(hardware_4r7t, 2 runs of 200 steps, HS-CF and HS-CI, p = 0.5; the same estimates bit for bit,
tests/runtime/test_team.py). Not profiled further; per step the runtime adds two copies of the
joint (the fused and the local record), its intake queue, counters and protocol checks. And the
runtime predicts without control inputs, which the simulated scenarios' controlled robots need.
The Monte Carlo must not get slower, so the loop and the delivery policies exist once, and
each layer steps its robots its own way.
"""
import time

import numpy as np

from ..engine import MessageError


class TeamMember:
    """What the driver needs of one robot (the interface; see :class:`AgentMember`).

    Attributes
    ----------
    name : str
        The robot.
    """

    name = None

    def step(self, k):
        """Process step ``k``: predict, the step's measurements, the fusion messages.

        Returns
        -------
        list of FusionMessage
            The messages to deliver (empty when the robot does not run at ``k``).
        """
        raise NotImplementedError

    def receive(self, msg, k):
        """Receive ``msg`` (the policy let it through); returns the answer for the sender
        (passed to its :meth:`acknowledge`), or None if there is none."""
        raise NotImplementedError

    def acknowledge(self, msg, arrived, reply, k):
        """Learn the fate of the own ``msg``: ``arrived`` (the policy's verdict) and the recipient's
        ``reply`` (None when it did not arrive or the recipient gave none)."""
        raise NotImplementedError

    def finish(self, k):
        """End of step ``k`` (timed as part of the robot's step)."""

    def record(self, k):
        """Keep the result of step ``k`` (not timed)."""


def linearizes_at_truth(linearize):
    """True for ``"truth"``, False for ``"mean"``; raises naming the value otherwise."""
    if linearize not in ("mean", "truth"):
        raise ValueError("linearize: %r is neither 'mean' nor 'truth'" % (linearize,))
    return linearize == "truth"


def predict_step(agent, rec, k, at_truth):
    """Predict ``agent`` over step ``k`` of ``rec`` (its controls); with ``at_truth``, its nonlinear
    models linearized at the recorded truth: the transition at step k, then the measurements (the
    update that follows) at step k + 1."""
    if at_truth:
        agent.linearize_at(rec.truth_at(k))
    agent.predict(controls=rec.controls[k])
    if at_truth:
        agent.linearize_at(rec.truth_at(k + 1))


class AgentMember(TeamMember):
    """An engine :class:`~fgddf_ros.engine.Agent` fed a recording's controls and measurements.

    Parameters
    ----------
    agent : Agent
    recording : object
        ``controls[k]``, ``measurements[robot][k]`` and, with ``at_truth``, ``truth_at(k)``
        (:class:`~fgddf_ros.sim.recording.Recording`).
    at_truth : bool
        Linearize nonlinear models at the recorded truth (:func:`predict_step`).
    nis : float, optional
        Confidence of the measurement NIS gate (None: off).
    guarded : bool
        A rejected message (:class:`~fgddf_ros.engine.MessageError`) is counted by the agent and
        the step goes on; False (default) lets the error through (no message may fail).
    dt : float
        The stamp of a step-``k`` message is ``(k + 1) dt``.
    omega : dict neighbour -> ndarray, optional
        Where to write the fusion weight of each message fused (``omega[sender][k]``; CI-type rules).

    Nothing is done at :meth:`finish`: the pending replays of the step are done when the joint
    is next read, or at the next prediction.
    """

    def __init__(self, agent, recording, at_truth=False, nis=None, guarded=False, dt=0.0, omega=None):
        self.agent = agent
        self.name = agent.name
        self.rec = recording
        self.at_truth = bool(at_truth)
        self.nis = nis
        self.guarded = bool(guarded)
        self.dt = float(dt)
        self.omega = omega
        self.measurements = recording.measurements[agent.name]

    def step(self, k):
        a = self.agent
        predict_step(a, self.rec, k, self.at_truth)
        ms = self.measurements[k]
        a.update(a.gate_measurements(ms, self.nis) if self.nis else ms)
        if not a.rule.communicates:
            return []
        return a.outgoing_all(stamp=(k + 1) * self.dt)

    def receive(self, msg, k):
        """The agent's fusion info (``omega`` etc.; ``{}`` for a rejected message when guarded)."""
        try:
            info = self.agent.receive(msg)
        except MessageError:
            if not self.guarded:
                raise
            return {}   # rejected: counted by the agent, as in the fusion node
        if self.omega is not None and "omega" in info:
            self.omega[msg.sender][k] = info["omega"]
        return info

    def acknowledge(self, msg, arrived, reply, k):
        self.agent.confirm(msg, arrived)


class TeamDriver:
    """Steps a team of :class:`TeamMember` objects and delivers their messages by a policy.

    Parameters
    ----------
    members : iterable of TeamMember
        In team order (the order robots step and messages are delivered in).
    delivery : policy
        ``arrives(msg, k)`` and ``ack_arrives(msg, k)`` (:mod:`.delivery`).
    steps : int
        Steps the team is driven through: ``first .. first + steps - 1``.
    first : int
        The first step (a bag's steps count on the team's time grid, far from 0).
    before_delivery : callable(k), optional
        Called after every member stepped, before the first message is delivered.
    clock : callable
        Wall clock of :attr:`step_time` (default ``time.perf_counter``).

    The loop keeps its figures in Python lists (cheaper per entry than numpy element access) and
    hands out arrays when read (:attr:`delivered`, :attr:`step_time`).
    """

    def __init__(self, members, delivery, steps, first=0, before_delivery=None, clock=time.perf_counter):
        self.members = {m.name: m for m in members}
        self.delivery = delivery
        self.steps = int(steps)
        self.first = int(first)
        self.before_delivery = before_delivery
        self.clock = clock
        self._delivered = {}
        self._times = {name: [0.0] * self.steps for name in self.members}

    @property
    def delivered(self):
        """dict (sender, recipient) -> ndarray of bool (steps,): whether the link's message of step
        ``first + i`` arrived, in entry ``i`` (the policy's verdict; links in the order their first
        message was sent). A new array per read."""
        return {link: np.array(p, dtype=bool) for link, p in self._delivered.items()}

    @property
    def step_time(self):
        """dict robot -> ndarray (steps,): wall time of each member's step ``first + i`` [s]. A new
        array per read."""
        return {name: np.array(t) for name, t in self._times.items()}

    def run(self):
        """Every step, ``first .. first + steps - 1``."""
        for k in range(self.first, self.first + self.steps):
            self.step(k)

    def step(self, k):
        """Step ``k`` of the whole team (see the module docstring)."""
        clock, members, times, delivery = self.clock, self.members, self._times, self.delivery
        i = k - self.first
        if not 0 <= i < self.steps:
            raise IndexError("step %d is outside the driver's steps %d .. %d"
                             % (k, self.first, self.first + self.steps - 1))
        outbox = []
        for name, m in members.items():
            t0 = clock()
            outbox += m.step(k)
            times[name][i] += clock() - t0
        if self.before_delivery is not None:
            self.before_delivery(k)
        for msg in outbox:
            arrived = delivery.arrives(msg, k)
            link = (msg.sender, msg.recipient)
            pattern = self._delivered.get(link)
            if pattern is None:
                pattern = self._delivered[link] = [False] * self.steps
            pattern[i] = arrived
            reply = None
            rcv = members.get(msg.recipient) if arrived else None
            if rcv is not None:
                t0 = clock()
                reply = rcv.receive(msg, k)
                times[msg.recipient][i] += clock() - t0
            if delivery.ack_arrives(msg, k):
                t0 = clock()
                members[msg.sender].acknowledge(msg, arrived, reply, k)
                times[msg.sender][i] += clock() - t0
        for name, m in members.items():
            t0 = clock()
            m.finish(k)
            times[name][i] += clock() - t0
            m.record(k)
