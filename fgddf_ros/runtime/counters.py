"""The runtime's counters: timing outcomes per link and measurement outcomes.

Each count is kept once. What the engine counts is read from it by :meth:`Counters.snapshot`,
so the two can never disagree:

* content rejections of fusion messages (bad arrays, wrong variables, ...): the engine's
  per-link store (:meth:`fgddf_ros.engine.Agent.reject`, keys = the errors' ``reason``);
* messages sent and fused per link: the engine's :class:`~fgddf_ros.engine.agent.Link`
  (``sent``, ``fused``: a fusion the engine undid when it settled a step is taken out there);
* fusion messages from robots that are not neighbours: the engine's store of unknown senders
  (acks of unknown senders, which never reach the engine, are counted here);
* measurements left out by the NIS gate: the engine's per-model ``gated``.
"""
from collections import defaultdict

#: per-link counters of the message protocol (timing and delivery; see runtime.protocol)
LINK_COUNTERS = ("acked_fused", "acked_not_fused", "received", "dropped", "stale",
                 "late", "future_buffered", "future_overflow", "duplicate", "late_ack", "late_ack_fused",
                 "ack_unauthenticated", "missing", "peer_restarts", "undone")

#: engine rejection reasons that are timing outcomes, counted above under their own key
TIMING_REASONS = ("duplicate", "stale", "future")


class Counters:
    """Counters of one robot's runtime.

    Attributes
    ----------
    links : dict neighbour -> dict counter -> int
        :data:`LINK_COUNTERS`, plus ``last_age`` (now - stamp of the last received message).
        ``received`` counts every message that arrived on the link (authenticated or not).
    measurements : dict str -> int
        ``accepted``, ``stale`` and ``rejected:<reason>`` of measurement messages.
    unknown_ack : int
        Acks from robots that are not neighbours, or addressed to another robot.
    steps_without_fusion : int
        Steps caught up after a stall, processed without a fusion phase.
    """

    def __init__(self, neighbours):
        self.links = {nb: dict.fromkeys(LINK_COUNTERS, 0) for nb in neighbours}
        for c in self.links.values():
            c["last_age"] = None
        self.measurements = defaultdict(int)
        self.unknown_ack = 0
        self.steps_without_fusion = 0

    def link(self, nb, key, n=1):
        self.links[nb][key] += n

    def measurement(self, key, n=1):
        self.measurements[key] += n

    def snapshot(self, agent):
        """Plain dict for diagnostics: per link ``sent`` and ``fused`` (the engine's link), the
        counters above, ``rejected`` (total) and ``rejected_reasons`` (the engine's store); the
        measurements' counts with ``gated`` (the engine's); ``unknown_sender``: fusion messages
        (the engine's store) and acks from robots that are not neighbours."""
        links = {}
        for nb, c in self.links.items():
            link = agent.links[nb]
            reasons = {r: n for r, n in link.rejected.items() if n and r not in TIMING_REASONS}
            links[nb] = dict(sent=link.sent, fused=link.fused, **c)
            links[nb].update(rejected=sum(reasons.values()), rejected_reasons=reasons)
        meas = dict(self.measurements)
        gated = sum(agent.gated.values())
        if gated:
            meas["gated"] = gated
        return {"links_runtime": links, "measurements": meas,
                "unknown_sender": agent.rejected_unknown["unknown_sender"] + self.unknown_ack,
                "steps_without_fusion": self.steps_without_fusion}
