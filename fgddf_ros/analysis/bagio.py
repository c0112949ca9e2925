"""Reading fgddf_ros bags without ROS (PyPI ``rosbags``).

Message types are registered from the definitions embedded in the bag itself, so a
laptop without ROS (and without this package's ``msg/`` files) decodes them. Arrays
come back as numpy arrays.
"""
import os

import numpy as np
import yaml

from ..engine.errors import FgddfError
from ..runtime import wire
from ..runtime.health import status_key
from ..runtime.node_settings import NodeSettings, SettingsError, field_default
from ..scenario.spec import TRUTH_PREFIX

FGDDF_TYPES = ("fgddf_ros/msg/Estimate", "fgddf_ros/msg/FusionMessage", "fgddf_ros/msg/FusionAck",
               "fgddf_ros/msg/Measurement")


class BagError(FgddfError, ValueError):
    """A bag cannot be read or holds no fgddf_ros data; the message says which."""


stamp = wire.stamp_of


class BagData:
    """Everything an evaluation needs, decoded from one bag.

    Attributes
    ----------
    path : str
    estimates : dict robot -> list of EstimateRecord (sorted by step): the fused estimates
    local_estimates : dict robot -> list of EstimateRecord (sorted by step): the estimates of phase
        "local" (before fusion, ``/<robot>/estimate_local``), with the recorder's ``received`` time
    fusion : dict (sender, recipient) -> list of FusionMessage (variables as names)
    acks : dict (sender, recipient) -> list of Ack
    measurements : dict robot -> list of MeasurementRecord
    mocap : dict body -> (stamps, xy) arrays (the motion-capture topics ``<prefix>/<body>/pose``)
    mocap_truth : dict body -> (stamps, xy) arrays: the simulator's clean truth
        (``/mocap_truth/<body>/pose``, recorded when it injects marker confusions; else empty)
    settings : dict robot -> NodeSettings (the fusion node's latched settings; the last run's)
    settings_history : dict robot -> list of NodeSettings, one per run of the node (incarnation) in
        the order recorded: a robot that restarted has several (each with its ``start_step``)
    settings_messages : dict robot -> dict, the last settings message as published: the settings
        and what is not a setting of the node (``scenario_yaml``, the md5 sums, the fusion digest)
    diagnostics : dict status name -> dict key -> value (last message)
    diagnostic_levels : dict status name -> list of (stamp, level, message), every message in order
        (level 0 OK, 1 WARN, 2 ERROR)
    foreign : dict (sender, recipient) -> int
        Fusion messages and acks recorded from a publisher that was not the sender's node
        (removed from ``fusion`` and ``acks``).
    settings_rejected : dict robot -> int
        Messages on ``/<robot>/settings`` that are not valid settings (garbled YAML, another
        node's string, a field out of range): left out, the robot's last valid settings kept;
        ``settings_errors`` says why the first of them was not.
    """

    def __init__(self, path):
        self.path = path
        self.estimates, self.fusion, self.acks, self.measurements = {}, {}, {}, {}
        self.local_estimates = {}
        self.mocap, self.settings, self.diagnostics = {}, {}, {}
        self.mocap_truth = {}
        self.diagnostic_levels = {}
        self.settings_history = {}
        self.settings_messages = {}
        self.foreign = {}   # (sender, recipient) -> fusion messages and acks from another publisher
        self.settings_rejected = {}   # robot -> settings messages that are not valid settings
        self.settings_errors = {}     # robot -> why the first of them was not
        self.topics = {}

    @property
    def robots(self):
        return sorted(self.estimates)

    def runs(self, robot):
        """The settings of each run of ``robot``'s node (a restart is a new run), by start step:
        the settings history when it holds several runs, else the last settings ([] if none)."""
        hist = self.settings_history.get(robot, [])
        if len(hist) > 1:
            return sorted(hist, key=lambda h: h.start_step)
        return [self.settings[robot]] if robot in self.settings else []


def _msgdef_text(connection):
    """The embedded message definition: a ``MessageDefinition`` with ``.data`` in rosbags
    >= 0.10, a plain string in rosbags 0.9 (the Noetic stack)."""
    d = connection.msgdef
    return d if isinstance(d, str) else d.data


def _typestore(connections):
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg
    ts = get_typestore(Stores.EMPTY)
    types = {}
    for c in connections:
        if c.msgtype in types:
            continue
        try:
            types.update(get_types_from_msg(_msgdef_text(c), c.msgtype))
        except Exception as e:   # a malformed definition in a foreign bag
            raise BagError("%s: cannot parse the definition of %s: %s" % (c.topic, c.msgtype, e))
    ts.register(types)
    return ts


def read_bag(path, require_estimates=True, require_fgddf=True):
    """Decode an fgddf_ros bag; raises :class:`BagError` for missing, truncated or foreign bags.

    ``require_fgddf=False`` reads any ROS 1 bag (e.g. a motion-capture recording used as truth).
    """
    if not os.path.exists(path):
        raise BagError("bag %s does not exist" % path)
    if os.path.getsize(path) == 0:
        raise BagError("bag %s is empty (0 bytes)" % path)
    try:
        from rosbags.rosbag1 import Reader
    except ImportError:  # pragma: no cover
        raise BagError("reading bags needs the PyPI package 'rosbags' (pip install rosbags)")
    out = BagData(path)
    try:
        with Reader(path) as r:
            conns = list(r.connections)
            ts = _typestore(conns)
            out.topics = {c.topic: c.msgtype for c in conns}
            if require_fgddf and not any(t in FGDDF_TYPES for t in out.topics.values()):
                raise BagError("bag %s holds no fgddf_ros topics (topics: %s)"
                               % (path, ", ".join(sorted(out.topics)) or "none"))
            publishers = []   # (record, caller id of its connection) of fusion messages and acks
            for conn, t_ns, raw in r.messages(connections=conns):
                msg = ts.deserialize_ros1(raw, conn.msgtype)
                rec = _collect(out, conn.topic, conn.msgtype, msg, t_ns * 1e-9)
                if rec is not None:
                    publishers.append((rec, getattr(getattr(conn, "ext", None), "callerid", None)))
            _drop_foreign(out, publishers)
    except BagError:
        raise
    except Exception as e:
        raise BagError("cannot read bag %s (truncated or not a ROS 1 bag?): %s: %s"
                       % (path, type(e).__name__, e))
    if require_fgddf and require_estimates and not out.estimates:
        raise BagError("bag %s has fgddf_ros topics but no /<robot>/estimate messages" % path)
    for series in (out.mocap, out.mocap_truth):
        for body, rows in list(series.items()):
            rows.sort()
            series[body] = (np.array([r[0] for r in rows]), np.array([r[1:] for r in rows]))
    for d in (out.estimates, out.local_estimates):
        for r in d.values():
            r.sort(key=lambda e: e.step)
    return out


def _drop_foreign(out, publishers):
    """Remove the fusion messages and acks that the receiving node did not accept as its
    neighbour's: a recorded publisher (caller id) other than the recorded ``publisher_pattern``
    of the receiver (default ``/{robot}/fusion``). Such traffic (an impostor on the master) was
    counted ``unauthenticated`` by the node and never used; a replay must not use it either.
    Counted per (sender, recipient) in :attr:`BagData.foreign`. Bags of nodes run with
    ``check_publisher:=false`` keep everything (a team key's HMAC cannot be checked without it)."""
    bad = set()
    for rec, caller in publishers:
        st = out.settings.get(rec.recipient)   # none recorded: the defaults
        check = field_default("check_publisher") if st is None else st.check_publisher
        pattern = field_default("publisher_pattern") if st is None else st.publisher_pattern
        if caller is None or not check:
            continue
        if caller != pattern.format(robot=rec.sender):
            bad.add(id(rec))
            key = (rec.sender, rec.recipient)
            out.foreign[key] = out.foreign.get(key, 0) + 1
    if bad:
        for d in (out.fusion, out.acks):
            for k in list(d):
                d[k] = [x for x in d[k] if id(x) not in bad]


def _collect(out, topic, msgtype, m, received=None):
    """Decode one message into ``out``; returns the fusion message or ack record, else None."""
    if msgtype == "fgddf_ros/msg/Estimate":
        rec = wire.decode_estimate(m)
        rec.received = received
        (out.local_estimates if rec.phase == "local" else out.estimates).setdefault(rec.robot, []).append(rec)
    elif msgtype == "fgddf_ros/msg/FusionMessage":
        f = wire.decode_fusion(m)          # variables stay names: resolved against a scope by replay
        out.fusion.setdefault((f.sender, f.recipient), []).append(f)
        return f
    elif msgtype == "fgddf_ros/msg/FusionAck":
        a = wire.decode_ack(m)
        out.acks.setdefault((a.sender, a.recipient), []).append(a)
        return a
    elif msgtype == "fgddf_ros/msg/Measurement":
        robot = topic.strip("/").split("/")[0]
        out.measurements.setdefault(robot, []).append(wire.decode_measurement(m, robot))
    elif msgtype == "geometry_msgs/msg/PoseStamped":
        parts = topic.strip("/").split("/")
        if len(parts) >= 2 and parts[-1] == "pose":
            series = out.mocap_truth if "/" + parts[0] == TRUTH_PREFIX else out.mocap
            series.setdefault(parts[-2], []).append((stamp(m.header), m.pose.position.x, m.pose.position.y))
    elif msgtype == "std_msgs/msg/String" and topic.endswith("/settings"):
        robot = topic.strip("/").split("/")[0]
        try:
            message = yaml.safe_load(m.data)
            st = NodeSettings.from_message(message)
        except (yaml.YAMLError, SettingsError, TypeError, AttributeError) as e:
            # a foreign or garbled settings message (the topic is not publisher-checked): counted,
            # and the robot's last valid settings stay
            out.settings_rejected[robot] = out.settings_rejected.get(robot, 0) + 1
            out.settings_errors.setdefault(robot, str(e))
            return
        out.settings[robot], out.settings_messages[robot] = st, message
        hist = out.settings_history.setdefault(robot, [])
        if not hist or hist[-1].incarnation != st.incarnation:
            hist.append(st)
    elif msgtype == "diagnostic_msgs/msg/DiagnosticArray":
        for st in m.status:   # by runtime.health.status_key: the same keys before and after diagnostic_updater
            key = status_key(st.name, st.hardware_id)
            out.diagnostics[key] = {kv.key: kv.value for kv in st.values}
            out.diagnostic_levels.setdefault(key, []).append((stamp(m.header), int(st.level), st.message))
