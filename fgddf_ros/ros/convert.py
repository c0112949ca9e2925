"""Conversions between fgddf_ros ROS messages and engine objects (row-major matrices).

Matrices travel row-major in ``float64[]`` fields; variable order is explicit in
``variables`` and ``dims``. Decoding is :mod:`fgddf_ros.runtime.wire` (shared with bag
reading): a message whose names are unknown or whose sizes disagree raises
:class:`~fgddf_ros.engine.MessageError` with a reason.
"""
import numpy as np
import rospy
from geometry_msgs.msg import PoseWithCovarianceStamped
from std_msgs.msg import Header

from ..msg import Estimate as EstimateMsg
from ..msg import FusionAck as AckMsg
from ..msg import FusionMessage as FusionMsg
from ..runtime import auth, wire


def header(stamp, frame_id):
    h = Header()
    h.stamp = rospy.Time.from_sec(stamp)
    h.frame_id = frame_id
    return h


def stamp_ns(h):
    """Integer nanoseconds of a rospy header stamp (what the HMAC covers)."""
    return h.stamp.secs * 1000000000 + h.stamp.nsecs


def fusion_fields(m):
    """The canonical bytes (runtime.auth) of a ``fgddf_ros/FusionMessage``."""
    return auth.fusion_bytes(m.sender, m.recipient, m.seq, m.step, m.rule, list(m.variables), list(m.dims),
                             stamp_ns(m.header), np.asarray(m.information_vector, dtype=float),
                             np.asarray(m.information_matrix, dtype=float),
                             (m.incarnation, m.prev_mode, m.prev_clean, m.peer_incarnation),
                             np.asarray(m.prev_after_information_vector, dtype=float),
                             np.asarray(m.prev_after_information_matrix, dtype=float))


def ack_fields(m):
    """The canonical bytes (runtime.auth) of a ``fgddf_ros/FusionAck``."""
    return auth.ack_bytes(m.sender, m.recipient, m.step, m.seq, m.fused, m.reason, stamp_ns(m.header))


def fusion_to_msg(m, frame_id="world"):
    """An engine :class:`FusionMessage` as ``fgddf_ros/FusionMessage``, ``auth`` empty (the node
    signs it: :meth:`fgddf_ros.runtime.auth.Authenticator.sign` of :func:`fusion_fields`)."""
    out = FusionMsg()
    out.header = header(m.stamp, frame_id)
    out.sender, out.recipient = m.sender, m.recipient
    out.seq, out.step, out.rule = m.seq, m.step, m.rule
    out.variables = [v.name for v in m.variables]
    out.dims = [v.dim for v in m.variables]
    out.information_vector = np.asarray(m.zeta, dtype=float).tolist()
    out.information_matrix = np.asarray(m.Lambda, dtype=float).ravel().tolist()
    h = m.header
    if h is not None:
        out.incarnation, out.prev_mode, out.prev_clean = h.incarnation, h.prev_mode, h.prev_clean
        out.peer_incarnation = h.peer_incarnation
        if h.prev_after is not None:
            out.prev_after_information_vector = np.asarray(h.prev_after[0], dtype=float).tolist()
            out.prev_after_information_matrix = np.asarray(h.prev_after[1], dtype=float).ravel().tolist()
    out.auth = b""
    return out


def fusion_from_msg(msg, scope):
    """Decode a ``fgddf_ros/FusionMessage`` against the receiver's scope (exact names)."""
    return wire.decode_fusion(msg, scope)


def ack_to_msg(a, frame_id="world"):
    """An :class:`~fgddf_ros.runtime.records.Ack` as ``fgddf_ros/FusionAck``, ``auth`` empty (signed by
    the node: :func:`ack_fields`)."""
    out = AckMsg()
    out.header = header(a.stamp, frame_id)
    out.sender, out.recipient, out.step, out.seq = a.sender, a.recipient, a.step, a.seq
    out.fused, out.reason = a.fused, a.reason
    out.auth = b""
    return out


def ack_from_msg(m):
    return wire.decode_ack(m)


def measurement_from_msg(m, robot):
    """A ``fgddf_ros/Measurement`` as a :class:`~fgddf_ros.runtime.records.MeasurementRecord`
    (the intake validates it)."""
    return wire.decode_measurement(m, robot)


def caller_id(m):
    """The caller id of the node that published a received rospy message (None: unknown)."""
    return getattr(m, "_connection_header", {}).get("callerid")


def estimate_to_msg(rec, frame_id="world"):
    """An :class:`~fgddf_ros.runtime.records.EstimateRecord` as ``fgddf_ros/Estimate``."""
    out = EstimateMsg()
    out.header = header(rec.stamp, frame_id)
    out.robot, out.step, out.rule = rec.robot, rec.step, rec.rule
    out.variables = list(rec.variables)
    out.dims = list(rec.dims)
    out.mean = rec.mean.tolist()
    out.covariance = rec.cov.ravel().tolist()
    out.deflation = float(rec.deflation)
    out.fused_senders = [s for s, _ in rec.fused]
    out.fused_seqs = [q for _, q in rec.fused]
    out.fused_omegas = [float(w) for w in rec.fused_omegas]
    out.measurement_sources = [s for s, _ in rec.measurements]
    out.measurement_seqs = [q for _, q in rec.measurements]
    conf = rec.confirmed or []
    out.confirmed_recipients = [r for r, _, _ in conf]
    out.confirmed_seqs = [q for _, q, _ in conf]
    out.confirmed_delivered = [bool(d) for _, _, d in conf]
    out.sent_recipients = [r for r, _ in rec.sent or []]
    out.sent_seqs = [q for _, q in rec.sent or []]
    out.phase = rec.phase
    out.processed = float(rec.processed or 0.0)
    ctl = rec.controls or []
    out.control_variables = [c[0] for c in ctl]
    out.control_dims = [int(np.size(c[1])) for c in ctl]
    out.control_values = [float(x) for c in ctl for x in np.ravel(c[1])]
    out.control_covariances = [float(x) for c in ctl for x in np.ravel(c[2])]
    out.control_gaps = [bool(c[3]) for c in ctl]
    return out


def pose_with_covariance(stamp, frame_id, xy, cov_xy):
    """A PoseWithCovarianceStamped of a 2-D position (z, rotations: fixed, variance 1e6)."""
    p = PoseWithCovarianceStamped()
    p.header = header(stamp, frame_id)
    p.pose.pose.position.x, p.pose.pose.position.y = float(xy[0]), float(xy[1])
    p.pose.pose.orientation.w = 1.0
    c = np.zeros((6, 6))
    c[:2, :2] = cov_xy
    c[2, 2] = c[3, 3] = c[4, 4] = c[5, 5] = 1e6
    p.pose.covariance = c.ravel().tolist()
    return p
