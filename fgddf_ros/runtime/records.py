"""The records the runtime produces and the wire carries: one class per concept.

:class:`EstimateRecord` is *the* estimate of a robot at one step, wherever it comes from:
the runtime fills it (and the ROS node publishes it as ``fgddf_ros/Estimate``), a bag
decodes into it (:mod:`fgddf_ros.runtime.wire`), replay produces it. :class:`Ack` is the
answer to one fusion message (``fgddf_ros/FusionAck``); :class:`MeasurementRecord` one
measurement as it was sent (``fgddf_ros/Measurement``).
"""
from dataclasses import dataclass, field
from typing import List, Optional, Tuple

import numpy as np


@dataclass
class EstimateRecord:
    """What a robot estimated at one step, and from which inputs.

    Attributes
    ----------
    robot, rule : str
    step : int
    stamp : float
        ROS time the estimate is valid at (the step's time).
    variables : tuple of str
        Variable names in array order; ``dims`` their dimensions.
    mean : ndarray (n,)
    cov : ndarray (n, n)
    deflation : float
        Conservative-filtering constant :math:`\\lambda` of the step (1 = none).
    fused : list of (sender, seq)
        Fusion messages fused in this step, in order; ``fused_omegas`` the CI-type rules' weight of
        each (NaN for other rules).
    measurements : list of (source, seq)
        Measurements used in this step, in update order.
    sent : list of (recipient, seq) or None
        The robot's own fusion messages of this step (empty for a step caught up without a
        fusion phase); None when unknown (older bags).
    phase : str
        ``"fused"`` (after the step's fusion window; ``/<robot>/estimate``) or ``"local"``
        (prediction and the step's measurements, published as soon as they are in, before any
        fusion; ``/<robot>/estimate_local``); ``"replayed"``: a recorded record with the offline
        recomputation's mean and covariance (:func:`fgddf_ros.analysis.replay.reconstruct`).
    received : float or None
        When a recorder received it (bag time), if known.
    processed : float or None
        ROS time on the robot's clock at which the step was processed (its fusion messages were
        sent then: at :math:`t_k` + latency at the latest, earlier when its inputs were in); None
        when unknown (older bags, offline runs).
    confirmed : list of (recipient, seq, delivered) or None
        The robot's own messages of this step whose ack it applied (in time), and what the
        ack said; None when unknown (bags recorded before this field existed).
    controls : list of (variable, value, cov, gap) or None
        The control inputs the step was predicted with (:mod:`~fgddf_ros.runtime.controls`), in the
        dynamics' units: variable name, :math:`u` (d,), its covariance (d, d) and whether it was the
        gap fallback (no sample in the step); empty for a robot without controlled variables; None
        when unknown (bags recorded before this field existed).
    """

    robot: str
    step: int
    stamp: float
    rule: str
    variables: Tuple[str, ...]
    dims: Tuple[int, ...]
    mean: Optional[np.ndarray] = None
    cov: Optional[np.ndarray] = None
    deflation: float = 1.0
    fused: List[Tuple[str, int]] = field(default_factory=list)
    fused_omegas: List[float] = field(default_factory=list)
    measurements: List[Tuple[str, int]] = field(default_factory=list)
    confirmed: Optional[List[Tuple[str, int, bool]]] = field(default_factory=list)
    sent: Optional[List[Tuple[str, int]]] = field(default_factory=list)
    phase: str = "fused"
    received: Optional[float] = None
    processed: Optional[float] = None
    controls: Optional[List[Tuple[str, np.ndarray, np.ndarray, bool]]] = field(default_factory=list)

    def block(self, name):
        """The slice of variable ``name`` in :attr:`mean` (exact name)."""
        i = self.variables.index(name)
        o = int(sum(self.dims[:i]))
        return slice(o, o + self.dims[i])


class Ack:
    """The answer to one fusion message (mirrors ``fgddf_ros/FusionAck``)."""

    __slots__ = ("sender", "recipient", "step", "seq", "fused", "reason", "stamp")

    def __init__(self, sender, recipient, step, seq, fused, reason="", stamp=0.0):
        self.sender, self.recipient, self.step, self.seq = sender, recipient, int(step), int(seq)
        self.fused, self.reason, self.stamp = bool(fused), reason, float(stamp)

    def __repr__(self):
        return "Ack(%s->%s step %d seq %d fused=%s %s)" % (self.sender, self.recipient, self.step,
                                                           self.seq, self.fused, self.reason)


@dataclass
class MeasurementRecord:
    """One measurement as sent on ``/<robot>/measurements``."""

    robot: str
    stamp: float
    source: str
    seq: int
    sensor: str
    variables: Tuple[str, ...]
    landmark: int
    value: np.ndarray
    cov: np.ndarray

    @property
    def key(self):
        """``(source, seq)``: how an :class:`EstimateRecord` refers to it."""
        return (self.source, self.seq)
