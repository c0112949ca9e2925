"""The per-robot fusion node: runs the robot's filter at the scenario's dt on ROS time.

Private parameters (``~name``, type, default). Those that are settings of the node (published on
``settings``) are the fields of :class:`~fgddf_ros.runtime.node_settings.NodeSettings`, which
holds their defaults and validates them (:func:`fgddf_ros.ros.params.node_settings` reads them):

* ``~scenario`` (str, required): scenario YAML path.
* ``~robot`` (str, required): this robot's name in the scenario (also its namespace).
* ``~rule`` (str, scenario's ``fusion.rule``): ``hs_cf``, ``hs_ci``, ``hs_ici``, ``naive`` or ``isolated``.
* ``~conservative`` (str, scenario's): ``conditional``, ``uniform`` or ``none``.
* ``~success_prob`` (float in [0, 1], scenario's): probability a received fusion message is kept.
* ``~seed`` (int, 0): seeds the drop draws.
* ``~start_time`` (float, s of ROS time, 0): the epoch of the team's step grid: step k is valid
  at ``start_time + k dt``. The default 0 puts the grid on multiples of dt of ROS time (the Unix
  epoch on wall time), so robots started in any order, at any time, with nothing else agree on
  step numbers. A node joins at the grid step due when its loop starts (no catching up from the
  epoch, nor over its own set-up time);
  a start time in the future is waited for.
* ``~latency`` (float s, 0.3 dt): a step is processed at the latest this long after its time.
* ``~sensor_min_period`` (float s, 0.5 dt; 0: never early): a step is processed as soon as its
  inputs are final, before ``t_k + latency``: ``t_k`` has come, every sensor of the robot has
  delivered a measurement stamped in ``(t_k - sensor_min_period, t_k]`` (sensors silent for 10
  steps are not waited for) and a valid message of step k-1 came from every neighbour. It must
  not exceed the measurement producer's rate limit
  (the Vicon node's ``~sensor_min_period``, 0.5 dt by default): a producer that sends a sensor's
  measurements closer together than this may have one for step k after the step was processed
  (counted ``stale``). The estimate is the one of processing at ``t_k + latency`` with the same
  inputs; it is published earlier (``early_steps`` in the diagnostics counts such steps).
  ``~min_period``, robot.launch's former name of it, is read when ``~sensor_min_period`` is not
  set, with a deprecation warning.
* ``~late_margin`` (float s, 0): fusion messages of step k are fused until
  ``t_{k+1} + latency - late_margin``, i.e. until the node processes step k+1. Acks change no
  estimate (HS-CF reconciles from the accounts the messages carry), so the window runs to the
  next step by default; a margin only makes an ack more likely to reach the sender before its
  next step (its counters).
* ``~max_catchup`` (float s, 30): the largest gap between the node's clock and the step
  due that the node catches up (after a stall, step by step, with the queued measurements).
  A clock jump larger than this ends the node with an error naming the clock (wall or sim) and
  both times: no silent busy loop.
* ``~clock_offset`` (float s, 0): added to every ROS time the node reads (its own clock only;
  stamps it receives are unchanged): emulates a robot whose clock is off by this much (chrony
  over WiFi: tens of ms) when all robots share one machine's clock.
* ``~max_start_wait`` (float s, 600): a start time further in the future of the clock is an
  error (nearer ones are waited for, logged once).
* ``~connect_wait`` (float s, 2.0): a node that starts after its start time (joining a running
  team, or restarting) first waits at most this long (wall) until it is connected to every
  neighbour fusion topic's publisher that the master lists, so that it fuses from its first step,
  and as long again until every subscriber the master lists for its estimates, settings and
  fusion messages (a recorder subscribed by name, the neighbours) is connected, so that its first
  steps are recorded.
* ``~shutdown_grace`` (float s, 0.3): on SIGINT/SIGTERM the node finishes the current step,
  publishes its estimate and diagnostics and waits this long (wall) before leaving ROS, so
  that a recorder still running gets them.
* ``~team_key_file`` (str, none): path of the team key; every fusion message and ack is then
  signed and checked (HMAC-SHA256, :mod:`fgddf_ros.runtime.auth`); a failure is counted
  ``unauthenticated`` and never acked. The key itself never goes into a parameter.
* ``~check_publisher`` (bool, true): accept fusion messages and acks from robot R only when
  their publisher (the connection header's caller id) is ``~publisher_pattern`` (str,
  ``/{robot}/fusion``) with R filled in; others count as ``unauthenticated``.
* ``~frame_id`` (str, ``world``); ``~diagnostics_period`` (float s, 1.0).

Control inputs (the nonlinear scenarios: a robot whose pose moves by a unicycle or bicycle, a
target with a known motion; :mod:`fgddf_ros.runtime.controls`, docs/ros.md "Nonlinear teams:
odometry as the control input"):

* ``~control_source`` (str, ``odometry``): ``odometry`` takes the robot's own odometry,
  nav_msgs/Odometry on ``~odom_topic`` (str, ``odom``; on a Jackal ``/odometry/filtered`` from
  robot_localization, or the velocity controller's ``odom``): ``twist.twist.linear.x`` and
  ``angular.z`` with their twist covariance, by the header's stamp; ``twist`` takes velocity
  commands, geometry_msgs/Twist on ``~cmd_vel_topic`` (str, ``cmd_vel``), stamped on arrival, with
  noise ``~cmd_vel_std`` ([sigma_v, sigma_omega], [0.1, 0.1]). A command counts for the step it
  arrives in only: a step without a new command is a gap, so commands must come at least at the
  filter's rate (a base that holds its last command between them is not modelled).
* a known-motion target's velocity: geometry_msgs/TwistStamped on ``<~twist_prefix>/<body>/twist``
  (``~twist_prefix``: the scenario's ``vicon.topic_prefix`` when not set; robot.launch sets it to
  its ``vicon_prefix``, as the Vicon node's ``~topic_prefix``).

A step is predicted with the mean of the samples stamped in it; with none (a gap), with zero
velocity and a wide noise, counted ``controls/gap`` and reported WARN. A bad sample is counted
``controls/rejected:<reason>`` and changes nothing. With ``~sensor_min_period`` the step also waits
(up to ``t_k + latency``) for a sample stamped in ``(t_k - sensor_min_period, t_k]``.

Clock. With ``/use_sim_time`` (``robot.launch use_sim_time:=true``) the node waits for
the first ``/clock`` message before it looks at the time, so robots may be started before
``rosbag play --clock``.

Topics (relative to the robot namespace ``/<robot>``): subscribes ``measurements``
(fgddf_ros/Measurement), ``/<peer>/fusion/to_<robot>``, ``/<peer>/fusion/ack_to_<robot>`` and
``/<peer>/settings`` (compared with this robot's: :mod:`fgddf_ros.runtime.settings`);
publishes ``fusion/to_<peer>``, ``fusion/ack_to_<peer>``, ``estimate_local`` (fgddf_ros/Estimate of
phase ``local``: the step's prediction and measurements, as soon as they are in and at the latest at
``t_k + latency``, before any fusion),
``estimate`` (fgddf_ros/Estimate of phase ``fused``, when the step's fusion window has closed: once
every neighbour's message of the step is in and every own one acked, at the latest when the next step
is processed),
``settings`` (std_msgs/String, latched YAML: the effective settings and the scenario),
``targets/<variable>`` (geometry_msgs/PoseWithCovarianceStamped), ``ellipses``
(visualization_msgs/MarkerArray, 2-sigma) and ``/diagnostics`` through diagnostic_updater:
``<node>: status`` (the robot: counters, trust, problems), ``<node>: link <peer>`` (one per
neighbour) and ``<node>: step rate`` (its frequency check against 1/dt, from the first step on).
"""
import os
import signal
import threading
import time
from dataclasses import replace

import numpy as np
import rospy
import yaml
import diagnostic_updater
from geometry_msgs.msg import Point, PoseWithCovarianceStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from std_msgs.msg import String
from visualization_msgs.msg import Marker, MarkerArray

from ..engine import MessageError
from ..engine.errors import FgddfError
from ..msg import Estimate as EstimateMsg
from ..msg import FusionAck as AckMsg
from ..msg import FusionMessage as FusionMsg
from ..msg import Measurement as MeasurementMsg
from ..runtime.clock import StepClock
from ..runtime.robot import RobotRuntime
from ..runtime import health
from ..runtime.health import HealthReport, RobotHealth
from ..runtime.settings import DIGEST, fusion_digest, settings_mismatch
from ..runtime import auth, wire
from . import connections, convert, params
from .team_view import robot_color
from .throttle import ReasonThrottle

#: queue of the neighbours' fusion and ack topics (see the subscribers in FusionNode.__init__)
FUSION_QUEUE = 1000
#: after a stall, a sensor that sent nothing for this long (wall s) is no longer waited for
#: (FusionNode._drain): it fell silent, rather than its producer is still being scheduled
DRAIN_QUIET = 0.5

NODE = "fgddf_fusion"


class FusionNode:
    """Wires a :class:`~fgddf_ros.runtime.robot.RobotRuntime` to ROS topics under a lock."""

    def __init__(self):
        sc, robot = params.common()
        self.frame = params.get("frame_id", "world")
        key_file = params.get("team_key_file", "")
        try:
            self.key = auth.load_team_key(key_file) if key_file else None
        except auth.TeamKeyError as e:
            raise params.ParamError("parameter %s: %s" % (rospy.resolve_name("~team_key_file"), e))
        # the start step and incarnation are set below, once the clock is known
        st = params.node_settings(sc, robot, team_key=self.key is not None)
        self.diag_period = params.number("diagnostics_period", 1.0, 0.01)
        self.check_publisher, self.publisher_pattern = st.check_publisher, st.publisher_pattern
        self.throttle = ReasonThrottle(rospy.logwarn, 5.0)
        self.authn = auth.Authenticator(self.key, self.check_publisher, self.publisher_pattern)
        self.health = RobotHealth(sc.dt)
        self.max_catchup = params.number("max_catchup", 30.0, sc.dt)
        self.max_start_wait = params.number("max_start_wait", 600.0, 0.0)
        self.grace = params.number("shutdown_grace", 0.3, 0.0, 5.0)
        self.start_param = start = st.start_time
        self.stop = threading.Event()
        self.wake = threading.Event()   # set by the callbacks: an input came (the step may be ready)
        self.catchups = 0           # times the loop caught up several steps (stall, late start)
        self.drain_ends = dict.fromkeys(("caught_up", "silent_sensor", "timeout"), 0)   # _drain
        self.overslept = False      # a wait chunk took far longer than asked (stopped, swapped out)
        self.clock_offset = st.clock_offset
        connect_wait = params.number("connect_wait", 2.0, 0.0)
        if start and not rospy.get_rostime().to_sec() > 0:
            now = start   # sim time before /clock, start time set: nothing waits (topics come up first)
        else:
            now = self._wait_for_time()
        self.joining = now > start    # joining a running team (late, or a restart)
        probes = []
        if self.joining:
            # joining a running team (late, or after a restart): connected to the neighbours that run
            # before the first step, so that it fuses from that step. rospy shares one connection per
            # topic, so the node's own subscribers below use the probes' connections (same queue size).
            # Before a future start time there is nothing to wait for: the connections form meanwhile.
            probes = self._connect_neighbours(sc, robot, connect_wait)
            now = self.now()
        first = max(0, StepClock(start, sc.dt, st.latency, st.late_margin).due_step(now))   # the grid step due
        # a random id of this run: a neighbour that sees it change resets the link (docs/conservative.md)
        self.incarnation = int.from_bytes(os.urandom(4), "little") or 1
        self.sc, self.robot = sc, robot
        self.settings = replace(st, start_step=first, incarnation=self.incarnation)
        self.rt = RobotRuntime(sc, robot, settings=self.settings)
        self.lock = threading.Lock()
        if self.joining:
            # held until spin() has fixed the start step: a message that arrives meanwhile waits in its
            # subscriber's queue instead of being fused into a prior that is about to move
            self.lock.acquire()
        self.pub_est = rospy.Publisher("estimate", EstimateMsg, queue_size=20)
        self.pub_ell = rospy.Publisher("ellipses", MarkerArray, queue_size=5)
        # /diagnostics through ROS's own diagnostic_updater: the standard statuses and frequency check
        # that rqt_robot_monitor and diagnostic_aggregator expect (config/diagnostics_analyzers.yaml)
        self.updater = diagnostic_updater.Updater()
        self.updater.setHardwareID(robot)
        self._last = HealthReport(health.OK, "starting", [], {nb: (health.OK, "starting", [])
                                                              for nb in self.rt.neighbours})
        self.updater.add("status", lambda st: self._fill(st, lambda: (self._last.level, self._last.message,
                                                                      self._last.values)))
        for nb in sorted(self.rt.neighbours):
            self.updater.add("link %s" % nb, lambda st, nb=nb: self._fill(st, lambda: self._last.link(nb)))
        rate = 1.0 / sc.dt
        self.step_rate = diagnostic_updater.FrequencyStatus(
            diagnostic_updater.FrequencyStatusParam({"min": rate, "max": rate}, 0.1, 10), "step rate")
        self.rate_checked = False   # the check starts with the first step (not while waiting for step 0)
        self.pub_local = rospy.Publisher("estimate_local", EstimateMsg, queue_size=50)
        self.pub_targets = {v: rospy.Publisher("targets/%s" % v.name, PoseWithCovarianceStamped, queue_size=5)
                            for v in self.rt.scope if v.kind.value == "target"}
        self.pub_fusion, self.pub_ack = {}, {}
        # queue sizes: measurements arrive at ~10-100 Hz; 2000 holds a 20 s stall at 100 Hz (rospy
        # trims a read batch to queue_size); fusion messages and acks: one per step and link
        self.subs = [rospy.Subscriber("measurements", MeasurementMsg, self.on_measurement, queue_size=2000,
                                      buff_size=1 << 20)]
        self.subs += self._control_subscribers(sc, robot)
        for nb in self.rt.neighbours:
            self.pub_fusion[nb] = rospy.Publisher("fusion/to_%s" % nb, FusionMsg, queue_size=10)
            self.pub_ack[nb] = rospy.Publisher("fusion/ack_to_%s" % nb, AckMsg, queue_size=10)
            # one message and one ack per step and link; rospy drops, uncounted, the oldest of a read batch
            # beyond the queue: 1000 lets a burst of forged traffic at 250/s through a 4 s stall of the
            # callback (the lock held by a step on a loaded machine) be counted; a queue of 100 lost 7 of
            # 313 in a CI run with 3 stalls
            self.subs.append(rospy.Subscriber("/%s/fusion/to_%s" % (nb, robot), FusionMsg, self.on_fusion,
                                              queue_size=FUSION_QUEUE))
            self.subs.append(rospy.Subscriber("/%s/fusion/ack_to_%s" % (nb, robot), AckMsg, self.on_ack,
                                              queue_size=FUSION_QUEUE))
        # what the settings message carries besides the settings (fixed: made once)
        self.message_extras = {"fusion_message_md5": FusionMsg._md5sum, "fusion_ack_md5": AckMsg._md5sum,
                               "scenario_yaml": yaml.safe_dump(sc.raw, sort_keys=False)}
        self.message_extras[DIGEST], self.message_extras[DIGEST + "_entries"] = fusion_digest(sc, st.rule,
                                                                                              st.conservative)
        self.settings_message = self._settings_message()
        # a neighbour whose team-wide settings differ cannot fuse with this robot: say which, by name
        self.peer_mismatch = {nb: [] for nb in self.rt.neighbours}   # -> ["key: theirs, here ours", ...]
        for nb in self.rt.neighbours:
            self.subs.append(rospy.Subscriber("/%s/settings" % nb, String, self.on_peer_settings, callback_args=nb,
                                              queue_size=5))
        for sub in probes:
            sub.unregister()
        self.pub_settings = rospy.Publisher("settings", String, queue_size=1, latch=True)
        if self.joining:
            # a recorder (or a neighbour) subscribed to these topics by name connects only after the
            # master tells it about the new publishers: wait (bounded) so that the first steps are
            # recorded; spin() then starts from the step due (no steps lost to the wait)
            outputs = [self.pub_est, self.pub_local, self.pub_settings] + list(self.pub_fusion.values())
            connections.wait_for_connections([(p.resolved_name, p) for p in outputs], "subscribers",
                                             connect_wait)
        rospy.loginfo("%s: scenario %s, rule %s, conservative %s, success_prob %.2f, seed %d, start_time %.3f,"
                      " dt %.3f, latency %.3f, late_margin %.3f, neighbours [%s]"
                      % (robot, sc.name, st.rule, st.conservative, st.success_prob, st.seed, start, sc.dt,
                         st.latency, st.late_margin, ", ".join(self.rt.neighbours)))

    def _control_subscribers(self, sc, robot):
        """Subscribers of the control inputs (docs/ros.md, "Nonlinear teams"): the robot's
        pose from its odometry (``~control_source`` ``odometry``: nav_msgs/Odometry on
        ``~odom_topic``) or its velocity commands (``twist``: geometry_msgs/Twist on
        ``~cmd_vel_topic``, stamped on arrival, noise ``~cmd_vel_std``); a known-motion target from
        its motion-capture body's ``twist`` (geometry_msgs/TwistStamped on
        ``<~twist_prefix>/<body>/twist``)."""
        subs = []
        poses = [(n, v) for n, (v, _, form) in self.rt.controlled.items() if form == "twist"]
        if len(poses) > 1:
            raise params.ParamError("parameter %s: robot %s has %d controlled poses (%s); the node takes one "
                                    "odometry" % (rospy.resolve_name("~scenario"), robot, len(poses),
                                                  ", ".join(n for n, _ in poses)))
        source = params.get("control_source", "odometry")
        if source not in ("odometry", "twist"):
            raise params.ParamError("parameter %s = %r: expected odometry or twist"
                                    % (rospy.resolve_name("~control_source"), source))
        for name, v in poses:
            if source == "odometry":
                topic = params.get("odom_topic", "odom")
                subs.append(rospy.Subscriber(topic, Odometry, self.on_control, queue_size=500,
                                             callback_args=lambda m, n=name: wire.decode_odometry(m, robot, n)))
            else:
                topic = params.get("cmd_vel_topic", "cmd_vel")
                std = params.get("cmd_vel_std", [0.1, 0.1])
                try:
                    std = [float(x) for x in std]
                    ok = len(std) == 2 and all(np.isfinite(std)) and min(std) >= 0
                except (TypeError, ValueError):
                    ok = False
                if not ok:
                    raise params.ParamError("parameter %s = %r: expected [sigma_v, sigma_omega], two non-negative "
                                            "numbers" % (rospy.resolve_name("~cmd_vel_std"), std))
                subs.append(rospy.Subscriber(topic, Twist, self.on_control, queue_size=500,
                                             callback_args=lambda m, n=name, std=std: wire.decode_command(
                                                 m, robot, n, self.now(), std)))
            rospy.loginfo("%s: control of %s from %s (%s)" % (robot, name, rospy.resolve_name(topic), source))
        prefix = params.get("twist_prefix", sc.vicon.topic_prefix)
        for name, (v, _, form) in self.rt.controlled.items():
            if form != "velocity":
                continue
            body = sc.vicon.bodies.get(v)
            if body is None:
                raise params.ParamError("parameter %s: target %s moves by a known control, but vicon.bodies names "
                                        "no motion-capture body for it (its velocity comes from <body>/twist)"
                                        % (rospy.resolve_name("~scenario"), name))
            topic = "%s/%s/twist" % (prefix, body)
            subs.append(rospy.Subscriber(topic, TwistStamped, self.on_control, queue_size=500,
                                         callback_args=lambda m, n=name: wire.decode_target_twist(m, robot, n)))
        return subs

    def _settings_message(self):
        """What the ``settings`` topic carries: :attr:`settings` (:meth:`NodeSettings.to_dict`), the
        message definitions' md5 sums, the scenario's YAML and the fusion digest with its entries."""
        out = self.settings.to_dict()
        out.update(self.message_extras)
        return out

    @staticmethod
    def _connect_neighbours(sc, robot, timeout):
        """Subscribe to the neighbours' fusion topics and wait (at most ``timeout`` s, wall) until
        connected to every publisher of them that the master knows; returns the probe subscribers."""
        topics = ["/%s/fusion/to_%s" % (nb, robot) for nb in sc.neighbours(robot)]
        probes = [rospy.Subscriber(t, FusionMsg, lambda m: None, queue_size=FUSION_QUEUE) for t in topics]
        connections.wait_for_connections(list(zip(topics, probes)), "publishers", timeout)
        return probes

    def now(self):
        """ROS time as this node sees it: the clock plus ``~clock_offset``."""
        return rospy.get_rostime().to_sec() + self.clock_offset

    def _running(self):
        return not self.stop.is_set() and not rospy.is_shutdown()

    def _wait_for_time(self):
        """Wait until ROS time is non-zero (sim time starts at 0 until /clock arrives)."""
        while self._running():
            if rospy.get_rostime().to_sec() > 0:
                return self.now()
            self.stop.wait(0.01)
        return 0.0

    def _wait_until(self, t, early=False):
        """Wait until ROS time ``t``, a stop request or, with ``early``, until the next step is
        ready (its inputs are in: :meth:`RobotRuntime.ready`) or the current one's fusion window
        closed (:meth:`RobotRuntime.close_window`: its fused estimate is to be published), woken
        by the callbacks; wall waits are short so SIGINT acts at once."""
        wall = rospy.rostime.is_wallclock()
        while self._running():
            now = self.now()
            if now >= t:
                return now
            self.wake.clear()   # cleared before the check: an input after it ends the wait below
            until = t
            if early:
                with self.lock:
                    if self.rt.finished or self.rt.ready(now):   # a closed window, or the next step's inputs
                        return now
                    # ready() needs t_k: inputs that came before it (a clock behind the sensors') wake nobody
                    t_k = self.rt.step_time(self.rt.step + 1)
                if now < t_k < t:
                    until = t_k
            # sim time may run faster than the wall: poll it at 100 Hz; wall time: sleep the rest
            w0 = time.monotonic()
            if self.wake.wait(min(until - now, 0.1) if wall else 0.01) and early:
                self.stop.wait(0.001)   # inputs come in bursts (all bodies of a mocap frame): check once
            if time.monotonic() - w0 > 0.5:   # a chunk of at most 0.1 s took this long: stopped, swapped
                self.overslept = True
        return self.now()

    def clock_name(self):
        return "wall time" if rospy.rostime.is_wallclock() else "sim time (/clock)"

    def check_start(self, now):
        """Refuse a start time the node cannot reach without a busy loop or an endless wait."""
        first = self.rt.next_tick()
        name = rospy.resolve_name("~start_time")
        behind = now - first
        if behind > self.max_catchup:
            raise params.ParamError(
                "parameter %s = %.3f is %.3g s in the past of the node's clock (%s = %.3f), more than "
                "~max_catchup = %.1f s. Playing a recorded bag? Start the robots with use_sim_time:=true and "
                "play it with `rosbag play --clock`; otherwise pass a start time a few seconds ahead of now"
                % (name, self.rt.start_time, behind, self.clock_name(), now, self.max_catchup))
        if -behind > self.max_start_wait:
            raise params.ParamError(
                "parameter %s = %.3f is %.3g s in the future of the node's clock (%s = %.3f), more than "
                "~max_start_wait = %.0f s" % (name, self.rt.start_time, -behind, self.clock_name(), now,
                                               self.max_start_wait))
        if -behind > 2 * self.rt.dt:
            rospy.loginfo("%s: waiting %.1f s (%s) for step 0 at %.3f" % (self.robot, -behind, self.clock_name(),
                                                                        self.rt.start_time))

    def request_stop(self, *_):
        """SIGINT/SIGTERM handler: the spin loop finishes the step, publishes and leaves."""
        self.stop.set()
        self.wake.set()

    # -- callbacks ---------------------------------------------------------------------------
    def _offer(self, offer, rec, kind, describe):
        """Hand input ``rec`` to the runtime's ``offer`` (measurements, control samples) under the
        lock; a queued one wakes the loop (the step's inputs may be complete: it checks), a
        rejected one is logged, throttled per reason, as ``describe()``."""
        now = self.now()
        with self.lock:
            status = offer(rec, now=now if now > 0 else None)
        if status == "queued":
            self.wake.set()
        elif status.startswith("rejected"):
            self.throttle.log("%s %s" % (kind, status.split(":")[1].strip()),
                              "%s: %s %s (counted)" % (self.robot, describe(), status))

    def on_measurement(self, m):
        self._offer(self.rt.on_measurement, convert.measurement_from_msg(m, self.robot), "measurement",
                    lambda: "measurement %s/%d" % (m.source, m.seq))

    def on_control(self, m, decode):
        """A control sample (odometry, a command, a target's twist), decoded by ``decode``."""
        rec = decode(m)
        self._offer(self.rt.on_control, rec, "control", lambda: "control sample of %s" % rec.variable)

    def on_peer_settings(self, m, nb):
        """A neighbour's latched settings: compare what the whole team must share
        (:data:`fgddf_ros.runtime.settings.TEAM_SETTINGS`); a difference is logged once, by key
        and both values, and shown in the diagnostics (``<peer>/settings_mismatch``, and the
        status message) until settings that agree come."""
        if not self.authn.publisher_ok(convert.caller_id(m), nb):
            self.throttle.log("foreign settings", "%s: settings for %s from %s ignored (not %s)" % (
                self.robot, nb, convert.caller_id(m), self.authn.publisher_of(nb)))
            return
        try:
            theirs = yaml.safe_load(m.data)
        except yaml.YAMLError:
            theirs = None
        if not isinstance(theirs, dict):
            self.throttle.log("undecodable settings",
                              "%s: the settings of %s are not a YAML mapping" % (self.robot, nb))
            return
        diff = settings_mismatch(self.settings_message, theirs, nb)
        if diff and diff != self.peer_mismatch.get(nb):
            rospy.logerr("%s: %s cannot fuse with this robot, its settings differ: %s"
                         % (self.robot, nb, "; ".join(diff)))
        elif not diff and self.peer_mismatch.get(nb):
            rospy.loginfo("%s: the settings of %s agree again" % (self.robot, nb))
        self.peer_mismatch[nb] = diff

    def on_fusion(self, m):
        now = self.now()
        if not self.authn.genuine(convert.caller_id(m), m.sender, lambda: convert.fusion_fields(m), m.auth):
            with self.lock:
                self.rt.on_unauthenticated(m.sender)
            self.throttle.log("unauthenticated", "%s: fusion message claiming to be from %r failed authentication "
                              "(publisher %s), ignored and counted" % (self.robot, m.sender, convert.caller_id(m)))
            return
        with self.lock:
            heard = self.rt.heard(m.sender)
            try:
                em = convert.fusion_from_msg(m, self.rt.scope)
            except MessageError as e:
                ack = self.rt.on_undecodable(m.sender, m.recipient, m.step, m.seq, e.reason, now)
                detail = str(e)
            else:
                ack = self.rt.on_fusion_message(em, now)
                detail = ""
            # the neighbour's message may be the last input the next step waits for, or close the step
            if self.rt.heard(m.sender) != heard or self.rt.finished:
                self.wake.set()
        if ack is None and m.sender not in self.pub_ack:
            self.throttle.log("unknown_sender", "%s: fusion message from unknown sender %r ignored (counted)"
                              % (self.robot, m.sender))
        self._answer(ack, detail)

    def _answer(self, ack, detail=""):
        """Publish an ack; log rejections, throttled per reason (drops and stale are only counted)."""
        if ack is None or ack.recipient not in self.pub_ack:
            return
        out = convert.ack_to_msg(ack, self.frame)
        out.auth = self.authn.sign(lambda: convert.ack_fields(out))
        self.pub_ack[ack.recipient].publish(out)
        if not ack.fused and ack.reason not in ("dropped", "stale", "late"):
            self.throttle.log(ack.reason, "%s: fusion message from %s rejected (%s), counted in diagnostics %s"
                              % (self.robot, ack.recipient, ack.reason, detail))

    def on_ack(self, m):
        now = self.now()
        ok = self.authn.genuine(convert.caller_id(m), m.sender, lambda: convert.ack_fields(m), m.auth)
        with self.lock:
            status = self.rt.on_ack(convert.ack_from_msg(m), now, authenticated=ok)
        if status == "confirmed":
            self.wake.set()   # the last ack of the step closes its fusion window: publish the fused estimate
        if status == "unauthenticated":
            self.throttle.log("ack_unauthenticated", "%s: ack claiming to be from %r failed authentication, "
                              "ignored and counted" % (self.robot, m.sender))
        elif status == "late" and m.fused:
            self.throttle.log("late_ack_fused", "%s: ack from %s for step %d arrived after the step; the channel "
                              "filters of the link now differ" % (self.robot, m.sender, m.step))

    # -- publishing --------------------------------------------------------------------------
    def publish_records(self, records):
        for rec in records:
            self.pub_est.publish(convert.estimate_to_msg(rec, self.frame))
        if not records:
            return
        # the views (a target's pose with covariance, the 2-sigma ellipses) are for RViz and the
        # team view only: drawn when someone listens (nothing an evaluation or a replay reads)
        ellipses = self.pub_ell.get_num_connections() > 0
        shown = [(i, v) for i, v in enumerate(self.rt.scope) if v.kind.value == "target"
                 and (ellipses or self.pub_targets[v].get_num_connections() > 0)]
        if not shown:
            return
        rec = records[-1]
        markers = MarkerArray()
        for i, v in shown:
            s = rec.block(v.name)
            pos = list(self.sc.specs[v].position)
            mu = rec.mean[s][pos]
            P = rec.cov[s, s][np.ix_(pos, pos)]
            self.pub_targets[v].publish(convert.pose_with_covariance(rec.stamp, self.frame, mu, P))
            if ellipses:
                markers.markers.append(self._ellipse(i, v.name, rec.stamp, mu, P))
        if ellipses:
            self.pub_ell.publish(markers)

    _CIRCLE = np.vstack([np.cos(np.linspace(0.0, 2 * np.pi, 33)), np.sin(np.linspace(0.0, 2 * np.pi, 33))])

    def _ellipse(self, i, name, stamp, mu, P):
        m = Marker()
        m.header = convert.header(stamp, self.frame)
        m.ns = "%s/2sigma" % self.robot
        m.id = i
        m.type = Marker.LINE_STRIP
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x = 0.03
        m.color.r, m.color.g, m.color.b = robot_color(self.sc, self.robot)   # the team view's colours
        m.color.a = 0.9
        w, V = np.linalg.eigh(P)
        A = V * (2.0 * np.sqrt(np.maximum(w, 0.0)))   # only for drawing: 2-sigma semi-axes
        q = mu[:, None] + A @ self._CIRCLE
        m.points = [Point(x, y, 0.0) for x, y in zip(q[0].tolist(), q[1].tolist())]
        m.text = name
        return m

    def _diagnostics(self):
        """This period's :class:`~fgddf_ros.runtime.health.HealthReport` (the policy is
        :class:`~fgddf_ros.runtime.health.RobotHealth`); runs once per period."""
        with self.lock:
            d = self.rt.diagnostics()
            finite = self.rt.estimate_finite()
        return self.health.report(d, self.now(), catchups=self.catchups, catchup_ends=self.drain_ends,
                                  peer_mismatch=self.peer_mismatch, finite=finite)

    def _fill(self, stat, part):
        """A diagnostic_updater task: the status ``part`` of the last :meth:`_diagnostics`."""
        level, message, values = part()
        stat.summary(level, message)
        for k, v in values:
            stat.add(str(k), str(v))
        return stat

    def publish_diagnostics(self):
        """The robot's statuses on ``/diagnostics`` through diagnostic_updater (docs/ros.md,
        "Diagnostics"): ``<node>: status`` (the whole robot), ``<node>: link <peer>`` (one per
        neighbour) and ``<node>: step rate`` (the standard frequency check of the processed steps)."""
        self._last = self._diagnostics()
        self.updater.force_update()

    # -- main loop -----------------------------------------------------------------------------
    def _drain(self):
        """After a stall (SIGSTOP, swap, a blocked disk: the loop was not running), let the
        subscriber threads hand over the measurements and /clock messages queued meanwhile, so
        that the skipped steps are processed with them instead of counting them stale.

        All threads resume together, so the node first yields 0.2 s (wall) to the subscriber
        threads, then waits until every sensor heard before the stall has delivered measurements
        up to the step due at the (re-read) clock (:meth:`RobotRuntime.caught_up`); after
        :data:`DRAIN_QUIET` of that wait, a sensor that sent nothing for :data:`DRAIN_QUIET` is no
        longer waited for (it fell silent); 1 s at most. The socket's backlog comes first, then
        the producer's queue, body by body: on a loaded machine the producer (the Vicon node) may
        take tenths of a second to be scheduled. How each wait ended is counted
        (:attr:`drain_ends`, in the diagnostics as ``catchup_ends/<how>``)."""
        t0 = time.monotonic()
        self.stop.wait(0.2)
        while self._running() and time.monotonic() - t0 < 1.0:
            now, wall = self.now(), time.monotonic()
            idle = wall - DRAIN_QUIET if wall - t0 - 0.2 > DRAIN_QUIET else None
            with self.lock:
                if self.rt.caught_up(now):
                    self.drain_ends["caught_up"] += 1
                    return
                if idle is not None and self.rt.caught_up(now, idle):
                    self.drain_ends["silent_sensor"] += 1
                    return
            self.stop.wait(0.01)
        self.drain_ends["timeout"] += 1

    def _tick(self, now):
        """The runtime's tick at ``now`` and what it finished (the caller holds :attr:`lock`)."""
        outgoing, acks = self.rt.tick(now)
        return outgoing, acks, self.rt.take_finished(), self.rt.take_local()

    def _publish_tick(self, outgoing, acks, records, local):
        for msg in outgoing:
            out = convert.fusion_to_msg(msg, self.frame)
            out.auth = self.authn.sign(lambda: convert.fusion_fields(out))
            self.pub_fusion[msg.recipient].publish(out)
        for rec in local:   # the step's estimate before fusion: nobody waits for the window
            self.pub_local.publish(convert.estimate_to_msg(rec, self.frame))
            self.step_rate.tick()
            if not self.rate_checked:
                self.rate_checked = True
                self.updater.add(self.step_rate)
        for a in acks:
            self._answer(a)
        self.publish_records(records)

    def spin(self):
        first = None   # a joining node's first tick, made under the set-up hold of the lock
        try:
            now = self._wait_for_time()
            if self.joining and self._running():
                # the ROS set-up above may have taken more than a step on a loaded machine: start from
                # the step due now rather than catch up steps without fusion (the prior moves to the step
                # before the one due, so that one is processed, with fusion, at once). The first tick runs
                # under the same hold of the lock: the callbacks queued meanwhile (measurements, messages)
                # cannot delay it into a catch-up
                due = self.rt.due_step(now)
                if due > self.rt.step + 1:
                    planned = self.rt.step
                    self.rt.start_at(due - 1)   # nothing ran yet: the lock kept every callback out
                    self.settings = replace(self.settings, start_step=due - 1)
                    self.settings_message = self._settings_message()
                    rospy.loginfo("%s: set-up took %d steps; starting from step %d instead of %d"
                                  % (self.robot, due - 1 - planned, due - 1, planned))
                self._wait_until(self.rt.next_tick())
                first = self._tick(self.now())
        finally:
            if self.joining:
                self.lock.release()
        if not self._running():
            return self.shutdown()
        self.pub_settings.publish(String(yaml.safe_dump(self.settings_message, sort_keys=False)))
        self.check_start(now)
        if first is not None:
            self._publish_tick(*first)
        last = now
        next_diag = now + self.diag_period
        while self._running():
            now = self.now()
            if now + 1e-6 < last:
                rospy.logerr("%s: ROS time moved backwards (%.3f -> %.3f); stopping (restart the node, e.g. "
                             "after restarting rosbag play)" % (self.robot, last, now))
                break
            last = now
            due = self.rt.due_step(now)
            gap = (due - self.rt.step) * self.rt.dt
            if gap > self.max_catchup:
                rospy.logerr("%s: the clock (%s) jumped to %.3f, %.3g s past step %d, more than ~max_catchup = "
                             "%.1f s; stopping" % (self.robot, self.clock_name(), now, gap, self.rt.step,
                                                   self.max_catchup))
                break
            # stalled: a wait chunk (<= 0.1 s) or the previous iteration's processing took over 0.5 s
            # of wall time; a long wait before the start time or for the next diagnostics is not a stall
            t_top = time.monotonic()
            stalled = self.overslept
            self.overslept = False
            if stalled or due > self.rt.step + 1:   # catching up: take the queued inputs first
                self.catchups += 1
                self._drain()
                now = max(now, self.now())
                t_top = time.monotonic()   # the drain's own wait is not a stall
            with self.lock:
                done = self._tick(now)
            self._publish_tick(*done)
            if now >= next_diag:
                self.publish_diagnostics()
                next_diag = now + self.diag_period
            if time.monotonic() - t_top > 0.5:   # this iteration's processing itself stalled
                self.overslept = True
            self._wait_until(min(self.rt.next_tick(), next_diag), early=True)
        self.shutdown()

    def shutdown(self):
        """Publish the current step's estimate and the final diagnostics, give subscribers
        ``~shutdown_grace`` seconds (wall) to receive them, then leave ROS."""
        with self.lock:
            self.rt.flush()
            records = self.rt.take_finished()
        if not rospy.is_shutdown():
            self.publish_records(records)
            self.publish_diagnostics()
            if self.pub_est.get_num_connections() or self.updater.publisher.get_num_connections():
                time.sleep(self.grace)   # publishing is asynchronous: let the queues drain
            rospy.signal_shutdown("%s: stopped" % self.robot)


def main():
    # rospy's own SIGINT handler would close the publishers before the last estimate is out:
    # the node handles SIGINT/SIGTERM itself (FusionNode.request_stop, then FusionNode.shutdown)
    rospy.init_node(NODE, disable_signals=True)
    try:
        node = FusionNode()
        signal.signal(signal.SIGINT, node.request_stop)
        signal.signal(signal.SIGTERM, node.request_stop)
        node.spin()
    except (params.ParamError, FgddfError) as e:
        params.fail(rospy.get_name(), e)
    finally:
        if not rospy.is_shutdown():
            rospy.signal_shutdown("fusion node done")
