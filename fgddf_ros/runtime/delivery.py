"""Delivery policies of the team driver (:mod:`.team`): which fusion messages, and which of
their acks, reach the other end.

A policy answers two questions per message of step ``k``, in the team's send order:

* :meth:`arrives` ``(msg, k)``: does ``msg`` reach its recipient?
* :meth:`ack_arrives` ``(msg, k)``: does the recipient's answer reach the sender?

Both are asked exactly once for every message (a seeded policy draws one number per question
and link, so the same seed gives the same pattern whatever the members do with the messages).

Three policies:

* :class:`SeededDelivery`: the per-link drop draw of the fusion nodes
  (:class:`~.protocol.DropDraw` over :func:`~.protocol.drop_generators`) and the offline ack-loss
  draw (:func:`~.protocol.ack_drop_generators`): one seed, one drop pattern offline and over ROS;
* :class:`RecordedDelivery`: a bag's record of which robot was up at which step (a message to
  a robot with no run is lost); the members, :class:`~.robot.RobotRuntime` objects, apply the
  recorded success probability themselves, with the node's own draw;
* :class:`LostMessages`: an explicit set of ``(link, step)`` lost (tests, oracles).
"""
from .protocol import DropDraw, ack_drop_generators, drop_generators


class SeededDelivery:
    """The seeded drop draw of the fusion nodes, per recipient and link, and a seeded ack loss.

    Parameters
    ----------
    scenario : Scenario
    robots : iterable of str
        The robots of the team; a message to another robot is delivered only at
        ``success_prob`` 1 (there is no stream to draw from).
    success_prob : float
        Probability that a message is kept.
    seed : int
        Seeds every stream (:func:`~.protocol.drop_generators`).
    ack_loss : float
        Probability that an ack is lost, drawn per link from
        :func:`~.protocol.ack_drop_generators` (0: never, nothing drawn).
    """

    def __init__(self, scenario, robots, success_prob, seed, ack_loss=0.0):
        robots = list(robots)
        self.success_prob = float(success_prob)
        self.ack_loss = float(ack_loss)
        self.drops = {r: DropDraw(self.success_prob, drop_generators(scenario, r, scenario.neighbours(r), seed))
                      for r in robots}
        self.ack_drops = {r: ack_drop_generators(scenario, r, scenario.neighbours(r), seed) for r in robots}

    def arrives(self, msg, k):
        if self.success_prob >= 1.0:   # nothing to draw (the common case of a study: no lookups)
            return True
        d = self.drops.get(msg.recipient)
        return d is not None and d.kept(msg.sender)

    def ack_arrives(self, msg, k):
        return not (self.ack_loss > 0.0 and self.ack_drops[msg.sender][msg.recipient].random() < self.ack_loss)


class RecordedDelivery:
    """A bag's record of when each robot was up: a message (or an ack) reaches a robot only at a
    step one of its recorded runs covers.

    Parameters
    ----------
    runs : dict robot -> list of (start, end)
        The steps ``start < k <= end`` each run of the robot's node processed (a restart is a
        new run; :meth:`~fgddf_ros.analysis.bagio.BagData.runs`).
    """

    def __init__(self, runs):
        self.runs = {r: [(int(a), int(b)) for a, b in spans] for r, spans in runs.items()}

    def up(self, robot, k):
        """Whether a run of ``robot`` covers step ``k``."""
        return any(a < k <= b for a, b in self.runs.get(robot, ()))

    def arrives(self, msg, k):
        return self.up(msg.recipient, k)

    def ack_arrives(self, msg, k):
        return self.up(msg.sender, k)


class LostMessages:
    """Every message and ack arrives but those listed.

    Parameters
    ----------
    lost : iterable of ((sender, recipient), step)
        The messages lost.
    lost_acks : iterable of ((sender, recipient), step), optional
        The acks lost (of the message ``sender -> recipient`` of that step).
    """

    def __init__(self, lost=(), lost_acks=()):
        self.lost = frozenset((tuple(link), int(k)) for link, k in lost)
        self.lost_acks = frozenset((tuple(link), int(k)) for link, k in lost_acks)

    def arrives(self, msg, k):
        return ((msg.sender, msg.recipient), k) not in self.lost

    def ack_arrives(self, msg, k):
        return ((msg.sender, msg.recipient), k) not in self.lost_acks
