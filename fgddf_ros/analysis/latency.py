"""Fusion latency of a recorded run: from a sender's send to the recipient's fusion.

A robot sends its step-``k`` fusion messages when it processes step ``k``, at :math:`p_k` on
its own clock: recorded in its estimates (``processed``), else (older bags) the latest
processing time :math:`t_k + L_s` (``latency`` of its settings). The recipient stamps its ack
with its own clock when it fuses (or rejects) the message. With the clock offsets :math:`o`
of the settings (``clock_offset``: a node reads true time + o), both are brought to true time:

.. math:: \\ell = (a - o_r) - (p_k - o_s)

with :math:`a` the ack's stamp. :math:`\\ell` is the delay from the send to the fusion:
transport, queueing and the recipient's scheduling; a message that arrives before the
recipient reached step k waits (buffered), so :math:`\\ell` also holds the clock offsets
between robots that the settings do not know of.
"""
import numpy as np


def fusion_latencies(bag, dt):
    """``{"sender->recipient": array of seconds}`` of every fused message (see the module docstring).

    Uses the last recorded settings of each robot (``start_time``, ``latency``, ``clock_offset``)
    and the processing times its estimates carry; acks of robots without settings are skipped.
    """
    out = {}
    for (acker, sender), acks in bag.acks.items():
        rs, ss = bag.settings.get(acker), bag.settings.get(sender)
        if rs is None or ss is None:
            continue
        o_r, o_s = rs.clock_offset, ss.clock_offset
        t0, lat = ss.start_time, ss.latency
        sent = {e.step: e.processed for recs in (bag.estimates, bag.local_estimates)
                for e in recs.get(sender, []) if e.processed}

        def send_time(k):
            return sent.get(k, t0 + k * dt + lat)
        ell = [(a.stamp - o_r) - (send_time(a.step) - o_s) for a in acks if a.fused]
        out["%s->%s" % (sender, acker)] = np.asarray(ell, dtype=float)
    return out


def latency_summary(lat):
    """p50, p99 and max [s] per link and over all links: ``{link: {"p50", "p99", "max", "n"}}``."""
    def stats(x):
        if not len(x):
            return {"n": 0, "p50": None, "p99": None, "max": None}
        return {"n": int(len(x)), "p50": float(np.percentile(x, 50)), "p99": float(np.percentile(x, 99)),
                "max": float(np.max(x))}
    out = {k: stats(v) for k, v in lat.items()}
    out["all"] = stats(np.concatenate(list(lat.values())) if lat else np.zeros(0))
    return out
