"""The message protocol of one robot: received fusion messages, their acks, and acks of its own.

Rule (every message is counted exactly once, under one reason; see
:mod:`fgddf_ros.runtime.counters`):

* a message whose sender could not be authenticated (team key HMAC or publisher check, done
  by the caller) is ``unauthenticated``: counted, never acked, nothing else looked at;
* its content is validated next (variables, sizes, finite and symmetric arrays, physical
  bounds; :meth:`fgddf_ros.engine.Agent.check_content`): a bad one is rejected with its
  reason and acked as not fused;
* the link's success probability is applied to every valid message (seeded per link): a
  dropped message changes nothing (``dropped``);
* a step further than ``future_steps`` ahead of the robot is ``step_window`` (never
  buffered: a forged step near 2^32 cannot pin the buffer);
* a message for a later step is buffered until the robot reaches it
  (``future_buffered``; at most ``max_buffer`` per link, else ``future_overflow``);
* a message for an earlier step (``stale``), or for the current step after the fusion
  deadline (``late``), is not fused;
* a second message for a step already fused is a ``duplicate``; invalid content is
  rejected by the engine with its reason (:data:`~fgddf_ros.engine.REJECT_REASONS`);
* every fusion message that is not a duplicate gets an ack saying whether it was
  fused. Acks feed the counters and the recorded delivery only: ``hs_cf`` reconciles its
  channel filters from the accounts the messages carry (:mod:`fgddf_ros.engine.channel`),
  so a lost or late ack (``late_ack``, ``late_ack_fused``) changes no estimate;
* a new incarnation of a sender (it restarted) is counted (``peer_restarts``) and its
  message numbering is tracked afresh; the engine treats the link as reset.
"""
import numpy as np

from ..engine import MessageError
from .records import Ack


class MessageProtocol:
    """Fusion messages and acks of robot ``agent.name`` on the team clock.

    Parameters
    ----------
    agent : Agent
    clock : StepClock
    counters : Counters
    success_prob : float
    drop_rngs : dict neighbour -> numpy Generator
    max_buffer : int
        Future messages kept per link.
    on_fused : callable(sender, seq, omega)
        Called for every message fused (the runtime adds it to the step's record).
    on_confirmed : callable(recipient, seq, delivered)
        Called for every own message whose ack was applied.
    """

    def __init__(self, agent, clock, counters, success_prob, drop_rngs, max_buffer, on_fused, future_steps=5,
                 on_confirmed=None):
        self.agent = agent
        self.robot = agent.name
        self.clock = clock
        self.counters = counters
        self.success_prob = success_prob
        self.drops = DropDraw(success_prob, drop_rngs)
        self.max_buffer = int(max_buffer)
        self.future_steps = int(future_steps)
        self.on_fused = on_fused
        self.on_confirmed = on_confirmed or (lambda recipient, seq, delivered: None)
        self.future = {nb: {} for nb in agent.links}
        self.last_seq = {}   # neighbour -> highest seq seen (for missing messages)
        self.incarnations = {}   # neighbour -> incarnation of its last valid message
        self.heard = {}   # neighbour -> latest step of a valid message of it (fused, dropped or buffered)

    def _ack(self, msg, fused, reason, now):
        return Ack(self.robot, msg.sender, msg.step, msg.seq, fused, reason, now)

    def _link(self, sender):
        """The counters of ``sender``'s link, or None (counted as unknown sender)."""
        c = self.counters.links.get(sender)
        if c is None:
            self.agent.reject(sender, "unknown_sender")   # counted there (Counters.snapshot reads it)
        return c

    def received(self, msg, now, authenticated=True):
        """Handle a decoded fusion message; returns its :class:`Ack`, or None (buffered,
        duplicate, unauthenticated, unknown sender, wrong recipient: never acked)."""
        if not authenticated:
            self.unauthenticated(msg.sender)
            return None
        c = self._link(msg.sender)
        if c is None:
            return None
        c["received"] += 1
        if msg.recipient != self.robot:
            self.agent.reject(msg.sender, "wrong_recipient")
            return None
        try:
            checked = self.agent.check_content(msg)   # counts its rejection in the engine's store
        except MessageError as e:
            return self._ack(msg, False, e.reason, now)
        c["last_age"] = now - msg.stamp
        inc = msg.incarnation
        known = self.incarnations.get(msg.sender)
        if known != inc:   # first message, or the sender restarted: its numbering starts again
            if known is not None:
                c["peer_restarts"] += 1
                self.last_seq.pop(msg.sender, None)
            self.incarnations[msg.sender] = inc
        step = self.agent.step
        if step - self.future_steps <= msg.step <= step + self.future_steps:
            self._track_seq(c, msg.sender, msg.seq)
            if msg.step > self.heard.get(msg.sender, msg.step - 1):
                self.heard[msg.sender] = msg.step   # its message of this step is in (see heard_all)
        if not self.drops.kept(msg.sender):
            c["dropped"] += 1
            return self._ack(msg, False, "dropped", now)
        if msg.step > step + self.future_steps:
            self.agent.reject(msg.sender, "step_window")
            return self._ack(msg, False, "step_window", now)
        if msg.step > step:
            buf = self.future[msg.sender]
            if msg.step in buf or len(buf) >= self.max_buffer:
                c["future_overflow"] += 1
                return self._ack(msg, False, "future_overflow", now)
            buf[msg.step] = (msg, checked)
            c["future_buffered"] += 1
            return None
        if msg.step < step:
            c["stale"] += 1
            return self._ack(msg, False, "stale", now)
        if now > self.clock.fusion_deadline(step):
            c["late"] += 1
            return self._ack(msg, False, "late", now)
        return self._fuse(msg, checked, now)

    def heard_all(self, step):
        """Whether a valid message of ``step`` (or later) came from every neighbour: fused,
        dropped by the link's draw or buffered. Then nothing more can change the robot's
        step-``step`` estimate, and the next step may be processed before its time."""
        return all(self.heard.get(nb, step - 1) >= step for nb in self.agent.links)

    def _track_seq(self, c, sender, seq):
        """Count the messages of a link that never arrived (``missing``): the sender numbers its
        messages 1, 2, 3, ... per link, so a gap is a message lost on the way or dropped by a full
        subscriber queue (rospy counts neither). A seq far below the last one is a restarted
        sender: tracking starts again."""
        last = self.last_seq.get(sender)
        if last is not None and seq > last + 1:
            c["missing"] += seq - last - 1
        if last is None or seq > last or seq < last - 1000:
            self.last_seq[sender] = seq

    def unauthenticated(self, sender):
        """Count a message or ack whose sender failed authentication (never acked)."""
        c = self._link(sender)
        if c is not None:
            c["received"] += 1
            self.agent.reject(sender, "unauthenticated")

    def undecodable(self, sender, recipient, step, seq, reason, now):
        """Count a fusion message that could not even be decoded; returns its negative Ack."""
        c = self._link(sender)
        if c is None:
            return None
        c["received"] += 1
        self.agent.reject(sender, reason)
        return Ack(self.robot, sender, step, seq, False, reason, now)

    def buffered_due(self, step, now):
        """Fuse the buffered messages of ``step`` (drop older ones as stale); returns their acks."""
        acks = []
        for nb, buf in self.future.items():
            for s in sorted(x for x in buf if x <= step):   # later steps stay buffered
                msg, checked = buf.pop(s)
                if s == step:
                    acks.append(self._fuse(msg, checked, now))
                else:
                    self.counters.link(nb, "stale")
                    acks.append(self._ack(msg, False, "stale", now))
        return acks

    def _fuse(self, msg, checked, now):
        c = self.counters.links[msg.sender]
        try:
            info = self.agent.receive(msg, checked)   # counts its own rejections in the engine's store
        except MessageError as e:
            if e.reason == "duplicate":
                c["duplicate"] += 1
                return None
            return self._ack(msg, False, e.reason, now)
        self.on_fused(msg.sender, msg.seq, info.get("omega", float("nan")))
        return self._ack(msg, True, "", now)

    def ack_received(self, ack, now, authenticated=True):
        """Handle an ack of one of this robot's messages; returns ``confirmed``, ``late``,
        ``unauthenticated`` or ``unknown``."""
        c = self.counters.links.get(ack.sender)
        if c is None or ack.recipient != self.robot:
            self.counters.unknown_ack += 1
            return "unknown"
        if not authenticated:
            c["ack_unauthenticated"] += 1
            return "unauthenticated"
        if self.agent.acknowledge(ack.sender, ack.step, ack.seq, ack.fused):
            c["acked_fused" if ack.fused else "acked_not_fused"] += 1
            self.on_confirmed(ack.sender, ack.seq, ack.fused)
            return "confirmed"
        c["late_ack"] += 1
        if ack.fused:
            c["late_ack_fused"] += 1
        return "late"


class DropDraw:
    """The seeded drop draw of one recipient's links: the one draw the fusion node, the replay and the
    offline team runner (:class:`~fgddf_ros.runtime.delivery.SeededDelivery`) apply.

    Parameters
    ----------
    success_prob : float
        Probability that a message is kept, in [0, 1]; at 1 nothing is drawn.
    rngs : dict sender -> numpy Generator
        One stream per link (:func:`drop_generators`); one number per message of the link.
    """

    __slots__ = ("success_prob", "rngs")

    def __init__(self, success_prob, rngs):
        self.success_prob = float(success_prob)
        self.rngs = rngs

    def kept(self, sender):
        """Whether the next message of ``sender``'s link is kept (draws one number when
        ``success_prob`` < 1). Raises KeyError for a sender without a stream."""
        return self.success_prob >= 1.0 or bool(self.rngs[sender].random() < self.success_prob)


def drop_generators(scenario, robot, neighbours, seed):
    """Seeded drop draws per link: generator ``[seed, index(neighbour), index(robot)]``."""
    order = list(scenario.robots)
    return {nb: np.random.default_rng([int(seed), order.index(nb), order.index(robot)]) for nb in neighbours}


#: stream tag of the offline ack-loss draws (distinct from any robot index)
ACK_STREAM = 1 << 20


def ack_drop_generators(scenario, robot, neighbours, seed):
    """Seeded ack-loss draws of ``robot``'s own messages per link (offline loss sweeps):
    generator ``[seed, ACK_STREAM, index(robot), index(neighbour)]``."""
    order = list(scenario.robots)
    return {nb: np.random.default_rng([int(seed), ACK_STREAM, order.index(robot), order.index(nb)])
            for nb in neighbours}
