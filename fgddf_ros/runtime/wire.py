"""One decoder per wire message, by field access only.

The same functions decode rospy messages (``header.stamp.secs/nsecs``) and rosbags
messages (``header.stamp.sec/nanosec``): the ROS node and bag reading share them, so a
bag is read exactly as the node read the live topic. Decoding never guesses: names are
matched exactly against a scope and sizes are checked; a bad message raises
:class:`~fgddf_ros.engine.MessageError` with its reason.
"""
import numpy as np

from ..engine import FusionMessage, MessageError
from ..engine.channel import MODE_NAMES, Header
from .controls import ControlRecord
from .records import Ack, EstimateRecord, MeasurementRecord


def stamp_of(header):
    """Seconds of a ``std_msgs/Header`` stamp from rospy or rosbags."""
    st = header.stamp
    if hasattr(st, "secs"):
        return st.secs + 1e-9 * st.nsecs
    return st.sec + 1e-9 * st.nanosec


def _matrix(values, n, what):
    a = np.asarray(values, dtype=float)
    if a.size != n * n:
        raise MessageError("wrong_dims", "%s has %d values for dimension %d" % (what, a.size, n))
    return a.reshape(n, n)


def decode_fusion(msg, scope=None):
    """A ``fgddf_ros/FusionMessage`` as an engine :class:`FusionMessage`.

    With ``scope`` (the receiver's), names are resolved to its variables exactly and their
    dimensions checked; without, the variables stay names (offline inspection).
    """
    names, dims = list(msg.variables), [int(d) for d in msg.dims]
    if len(names) != len(dims):
        raise MessageError("wrong_dims", "%d variable names but %d dims" % (len(names), len(dims)))
    variables = names
    if scope is not None:
        variables = []
        for name, dim in zip(names, dims):
            if name not in scope.names:
                raise MessageError("unknown_variable", "variable %r is not estimated here" % (name,))
            v = scope.by_name(name)
            if v.dim != dim:
                raise MessageError("wrong_dims", "variable %r has dim %d, message says %d" % (name, v.dim, dim))
            variables.append(v)
    n = sum(dims)
    z = np.asarray(msg.information_vector, dtype=float)
    if z.size != n:
        raise MessageError("wrong_dims", "information vector has %d values for dimension %d" % (z.size, n))
    L = _matrix(msg.information_matrix, n, "information matrix")
    mode = int(getattr(msg, "prev_mode", 0))
    if mode not in MODE_NAMES:
        raise MessageError("wrong_dims", "prev_mode %d is none of %s" % (mode, sorted(MODE_NAMES)))
    az = np.asarray(getattr(msg, "prev_after_information_vector", ()), dtype=float)
    aL = np.asarray(getattr(msg, "prev_after_information_matrix", ()), dtype=float)
    after = None
    if az.size or aL.size:   # (absent in older bags)
        if az.size != n:
            raise MessageError("wrong_dims", "the marginal after the previous step has %d values for dimension %d"
                               % (az.size, n))
        after = (az, _matrix(aL, n, "the information matrix after the previous step"))
    header = Header(mode, bool(getattr(msg, "prev_clean", False)), int(getattr(msg, "incarnation", 0)),
                    int(getattr(msg, "peer_incarnation", 0)), after)
    return FusionMessage(msg.sender, msg.recipient, int(msg.step), msg.rule, variables, z, L, seq=int(msg.seq),
                         stamp=stamp_of(msg.header), header=header)


def decode_ack(msg):
    """A ``fgddf_ros/FusionAck`` as an :class:`Ack`."""
    return Ack(msg.sender, msg.recipient, int(msg.step), int(msg.seq), bool(msg.fused), msg.reason,
               stamp_of(msg.header))


def decode_estimate(msg):
    """A ``fgddf_ros/Estimate`` as an :class:`EstimateRecord`."""
    dims = tuple(int(d) for d in msg.dims)
    n = sum(dims)
    return EstimateRecord(
        robot=msg.robot, step=int(msg.step), stamp=stamp_of(msg.header), rule=msg.rule,
        variables=tuple(msg.variables), dims=dims, mean=np.asarray(msg.mean, dtype=float),
        cov=_matrix(msg.covariance, n, "estimate covariance"), deflation=float(msg.deflation),
        fused=list(zip(msg.fused_senders, [int(x) for x in msg.fused_seqs])),
        fused_omegas=[float(x) for x in getattr(msg, "fused_omegas", [])],
        measurements=list(zip(msg.measurement_sources, [int(x) for x in msg.measurement_seqs])),
        confirmed=(list(zip(msg.confirmed_recipients, [int(x) for x in msg.confirmed_seqs],
                            [bool(x) for x in msg.confirmed_delivered]))
                   if hasattr(msg, "confirmed_seqs") else None),
        sent=(list(zip(msg.sent_recipients, [int(x) for x in msg.sent_seqs]))
              if hasattr(msg, "sent_seqs") else None),
        phase=getattr(msg, "phase", "") or "fused", processed=getattr(msg, "processed", 0.0) or None,
        controls=decode_controls(msg) if hasattr(msg, "control_variables") else None)


def decode_controls(msg):
    """The controls of a ``fgddf_ros/Estimate`` (``control_*`` fields) as
    :attr:`EstimateRecord.controls`; sizes are checked (:class:`MessageError` ``wrong_dims``)."""
    names, dims = list(msg.control_variables), [int(d) for d in msg.control_dims]
    gaps = [bool(g) for g in msg.control_gaps]
    u, M = np.asarray(msg.control_values, dtype=float), np.asarray(msg.control_covariances, dtype=float)
    if not (len(names) == len(dims) == len(gaps)) or u.size != sum(dims) or M.size != sum(d * d for d in dims):
        raise MessageError("wrong_dims", "%d control variables, %d dims, %d gap flags, %d values, %d covariance "
                           "entries" % (len(names), len(dims), len(gaps), u.size, M.size))
    out, i, j = [], 0, 0
    for name, d, gap in zip(names, dims, gaps):
        out.append((name, u[i:i + d].copy(), M[j:j + d * d].reshape(d, d).copy(), gap))
        i, j = i + d, j + d * d
    return out


def decode_measurement(msg, robot):
    """A ``fgddf_ros/Measurement`` of ``robot`` as a :class:`MeasurementRecord` (arrays unchecked:
    the runtime's intake validates them against the robot's sensors)."""
    return MeasurementRecord(robot=robot, stamp=stamp_of(msg.header), source=msg.source, seq=int(msg.seq),
                             sensor=msg.sensor, variables=tuple(msg.variables), landmark=int(msg.landmark),
                             value=np.asarray(msg.value, dtype=float), cov=np.asarray(msg.covariance, dtype=float))


#: twist covariance indices (6x6 row-major over x, y, z, rot x, rot y, rot z) of [v, omega]
_TWIST_VW = (0, 5)


def decode_odometry(msg, robot, variable):
    """A ``nav_msgs/Odometry`` as the :class:`~.controls.ControlRecord` of ``variable`` (the robot's
    pose): body velocities :math:`[v, \\omega]` = ``twist.twist.linear.x``, ``twist.twist.angular.z``
    and their 2x2 block of ``twist.covariance`` (rows and columns 0 and 5), stamped with the header
    (the intake validates them; a covariance of the wrong size gives an empty one: ``wrong_dims``)."""
    t = msg.twist.twist
    C = np.asarray(msg.twist.covariance, dtype=float)
    cov = C.reshape(6, 6)[np.ix_(_TWIST_VW, _TWIST_VW)].ravel() if C.size == 36 else np.zeros(0)
    return ControlRecord(robot, stamp_of(msg.header), "odometry", int(getattr(msg.header, "seq", 0)), variable,
                         np.array([t.linear.x, t.angular.z], dtype=float), cov)


def decode_command(msg, robot, variable, stamp, std):
    """A velocity command (``geometry_msgs/Twist``, no header) as a :class:`~.controls.ControlRecord`
    stamped ``stamp`` (its arrival on the node's clock) with covariance :math:`\\mathrm{diag}(\\sigma^2)`,
    ``std`` = :math:`(\\sigma_v, \\sigma_\\omega)`: how far the robot follows its commands."""
    return ControlRecord(robot, float(stamp), "command", 0, variable, np.array([msg.linear.x, msg.angular.z], dtype=float),
                         np.diag(np.square(np.asarray(std, dtype=float))).ravel())


def decode_target_twist(msg, robot, variable):
    """A ``geometry_msgs/TwistStamped`` of a target's body (the motion capture's ``twist``) as the
    known-velocity :class:`~.controls.ControlRecord` of ``variable``: ``twist.linear`` x and y, exact."""
    t = msg.twist.linear
    return ControlRecord(robot, stamp_of(msg.header), "twist", int(getattr(msg.header, "seq", 0)), variable,
                         np.array([t.x, t.y], dtype=float), np.zeros(4))
