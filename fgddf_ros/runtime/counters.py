"""The runtime's counters: timing outcomes per link and measurement outcomes.

Content rejections of fusion messages (bad arrays, wrong variables, ...) are counted in
one place only, the engine's per-link store (:meth:`fgddf_ros.engine.Agent.reject`, keys =
the errors' ``reason``); :meth:`Counters.snapshot` reads them from there, so the two can
never disagree.
"""
from collections import defaultdict

#: per-link counters of the message protocol (timing and delivery; see runtime.protocol)
LINK_COUNTERS = ("sent", "acked_fused", "acked_not_fused", "received", "fused", "dropped", "stale",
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
    measurements : dict str -> int
        ``accepted``, ``stale`` and ``rejected:<reason>`` of measurement messages.
    unknown_sender : int
        Fusion messages and acks from robots that are not neighbours.
    steps_without_fusion : int
        Steps caught up after a stall, processed without a fusion phase.
    """

    def __init__(self, neighbours):
        self.links = {nb: dict.fromkeys(LINK_COUNTERS, 0) for nb in neighbours}
        for c in self.links.values():
            c["last_age"] = None
        self.measurements = defaultdict(int)
        self.unknown_sender = 0
        self.steps_without_fusion = 0

    def link(self, nb, key, n=1):
        self.links[nb][key] += n

    def measurement(self, key, n=1):
        self.measurements[key] += n

    def snapshot(self, agent):
        """Plain dict for diagnostics: per link the counters above plus ``rejected`` (total) and
        ``rejected_reasons`` read from the engine's store."""
        links = {}
        for nb, c in self.links.items():
            reasons = {r: n for r, n in agent.links[nb].rejected.items() if n and r not in TIMING_REASONS}
            links[nb] = dict(c, rejected=sum(reasons.values()), rejected_reasons=reasons)
        return {"links_runtime": links, "measurements": dict(self.measurements),
                "unknown_sender": self.unknown_sender, "steps_without_fusion": self.steps_without_fusion}
