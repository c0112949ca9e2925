"""The team's shared step clock.

All robots share ``start_time`` (ROS time of step 0) and ``dt``: step :math:`k` is valid at
:math:`t_k = t_0 + k\\,dt`, processed at :math:`t_k + \\text{latency}` (so that its
measurements can arrive) and fuses neighbours' step-:math:`k` messages until it processes
step :math:`k+1`, less the late margin: :math:`t_{k+1} + \\text{latency} - \\text{late margin}`
(default margin 0; acks change no estimate, so nothing needs the time back). A neighbour's
clock may then lag this robot's by up to about :math:`dt` less the transport time before its
messages are late (docs/ros.md, "Clocks").
See docs/ros.md, "Steps and the shared clock".
"""
import math

#: time tolerance [s]: ROS stamps are integer nanoseconds and epoch-sized doubles resolve ~0.2 us,
#: so a stamp "at t_k" may differ from start_time + k dt by that much
TIME_EPS = 1e-4


class StepClock:
    """Step times of one team (immutable).

    Parameters
    ----------
    start_time, dt : float
        ROS time [s] of step 0 and the step period.
    latency, late_margin : float
        Seconds (see the module docstring).
    """

    __slots__ = ("start_time", "dt", "latency", "late_margin")

    def __init__(self, start_time, dt, latency, late_margin):
        self.start_time, self.dt = float(start_time), float(dt)
        self.latency, self.late_margin = float(latency), float(late_margin)

    def step_time(self, k):
        """:math:`t_k`, the ROS time at which step ``k`` is valid."""
        return self.start_time + k * self.dt

    def process_time(self, k):
        """When step ``k`` is processed: :math:`t_k + \\text{latency}`."""
        return self.step_time(k) + self.latency

    def fusion_deadline(self, k):
        """Last time a step-``k`` fusion message is fused:
        :math:`t_{k+1} + \\text{latency} - \\text{late margin}`, i.e. until the robot processes
        step :math:`k+1` (default margin 0)."""
        return self.process_time(k + 1) - self.late_margin

    def due_step(self, now):
        """The latest step whose processing time has come at ``now``."""
        return int(math.floor((now - self.latency - self.start_time) / self.dt + TIME_EPS / self.dt))

    def step_of(self, stamp):
        """The step a measurement stamped ``stamp`` belongs to: the first ``k`` with :meth:`in_step`."""
        return int(math.ceil((stamp - self.start_time - TIME_EPS) / self.dt))

    def in_step(self, stamp, k):
        """Whether a measurement stamped ``stamp`` belongs to step ``k`` or earlier: :math:`\\le t_k`."""
        return stamp <= self.step_time(k) + TIME_EPS
