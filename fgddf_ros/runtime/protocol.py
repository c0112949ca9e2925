"""The message protocol of one robot: received fusion messages, their acks, and acks of its own.

Rule (every case is counted per link, see :mod:`fgddf_ros.runtime.counters`):

* the link's success probability is applied first to every received fusion message
  (seeded per link): a dropped message changes nothing (``dropped``);
* a message for a later step is buffered until the robot reaches it
  (``future_buffered``; at most ``max_buffer`` per link, else ``future_overflow``);
* a message for an earlier step (``stale``), or for the current step after the fusion
  deadline (``late``), is not fused;
* a second message for a step already fused is a ``duplicate``; invalid content is
  rejected by the engine with its reason (:data:`~fgddf_ros.engine.REJECT_REASONS`);
* every fusion message that is not a duplicate gets an ack saying whether it was
  fused. The sender adds its own message to the channel filter only on a positive ack
  received while it is still in that step; a positive ack that arrives later is
  counted as ``late_ack_fused`` (the two channel filters then differ).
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
    """

    def __init__(self, agent, clock, counters, success_prob, drop_rngs, max_buffer, on_fused):
        self.agent = agent
        self.robot = agent.name
        self.clock = clock
        self.counters = counters
        self.success_prob = success_prob
        self.drop_rngs = drop_rngs
        self.max_buffer = int(max_buffer)
        self.on_fused = on_fused
        self.future = {nb: {} for nb in agent.links}

    def _ack(self, msg, fused, reason, now):
        return Ack(self.robot, msg.sender, msg.step, msg.seq, fused, reason, now)

    def _link(self, sender):
        """The counters of ``sender``'s link, or None (counted as unknown sender)."""
        c = self.counters.links.get(sender)
        if c is None:
            self.counters.unknown_sender += 1
            self.agent.reject(sender, "unknown_sender")
        return c

    def received(self, msg, now):
        """Handle a decoded fusion message; returns its :class:`Ack`, or None (buffered,
        duplicate, unknown sender, wrong recipient)."""
        c = self._link(msg.sender)
        if c is None:
            return None
        c["received"] += 1
        c["last_age"] = now - msg.stamp
        if msg.recipient != self.robot:
            self.agent.reject(msg.sender, "wrong_recipient")
            return None
        if self.success_prob < 1.0 and not self.drop_rngs[msg.sender].random() < self.success_prob:
            c["dropped"] += 1
            return self._ack(msg, False, "dropped", now)
        step = self.agent.step
        if msg.step > step:
            buf = self.future[msg.sender]
            if msg.step in buf or len(buf) >= self.max_buffer:
                c["future_overflow"] += 1
                return self._ack(msg, False, "future_overflow", now)
            buf[msg.step] = msg
            c["future_buffered"] += 1
            return None
        if msg.step < step:
            c["stale"] += 1
            return self._ack(msg, False, "stale", now)
        if now > self.clock.fusion_deadline(step):
            c["late"] += 1
            return self._ack(msg, False, "late", now)
        return self._fuse(msg, now)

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
                msg = buf.pop(s)
                if s == step:
                    acks.append(self._fuse(msg, now))
                else:
                    self.counters.link(nb, "stale")
                    acks.append(self._ack(msg, False, "stale", now))
        return acks

    def _fuse(self, msg, now):
        c = self.counters.links[msg.sender]
        try:
            info = self.agent.receive(msg)   # counts its own rejections in the engine's store
        except MessageError as e:
            if e.reason == "duplicate":
                c["duplicate"] += 1
                return None
            return self._ack(msg, False, e.reason, now)
        c["fused"] += 1
        self.on_fused(msg.sender, msg.seq, info.get("omega", float("nan")))
        return self._ack(msg, True, "", now)

    def ack_received(self, ack, now):
        """Handle an ack of one of this robot's messages; returns ``confirmed``, ``late`` or ``unknown``."""
        c = self.counters.links.get(ack.sender)
        if c is None or ack.recipient != self.robot:
            self.counters.unknown_sender += 1
            return "unknown"
        if self.agent.acknowledge(ack.sender, ack.step, ack.seq, ack.fused):
            c["acked_fused" if ack.fused else "acked_not_fused"] += 1
            return "confirmed"
        c["late_ack"] += 1
        if ack.fused:
            c["late_ack_fused"] += 1
        return "late"


def drop_generators(scenario, robot, neighbours, seed):
    """Seeded drop draws per link: generator ``[seed, index(neighbour), index(robot)]``."""
    order = list(scenario.robots)
    return {nb: np.random.default_rng([int(seed), order.index(nb), order.index(robot)]) for nb in neighbours}
