"""Wheel odometry and target velocities of a simulated run: what the mocap simulator publishes
beside the poses, so that a fusion node can predict with the controls as on a Jackal team.

A robot whose pose variable (``kind: pose``) has a controlled dynamics (``bicycle``: control
:math:`[v, \\phi]`; ``unicycle``: control :math:`[v, \\omega]`) reports, for the interval
:math:`(t_k, t_{k+1}]`, its body velocities as a Jackal's odometry (``nav_msgs/Odometry`` on
``/<robot>/odom``) does, stamped :math:`t_{k+1}`. A ``controlled_position`` target reports its
known displacement per step as a world-frame velocity (``geometry_msgs/TwistStamped`` on
``<topic_prefix>/<body>/twist``, as vrpn_client_ros publishes beside the pose), exact.

The odometry noise (``truth.robots.odometry_std``) is drawn from a stream of its own per robot,
``[seed, ODOMETRY_STREAM, robot index]``: the truth, the measurements and the mocap frames of a
seed are the same with and without it, and the truth always moves with the exact control.
"""
import math

import numpy as np

from ..engine import Bicycle, Kind, Unicycle
from ..engine.errors import ModelError
from .mocap import robot_pose
from .recording import ODOMETRY_STREAM

__all__ = ["RobotOdometry", "TargetTwist", "SimulatedOdometry", "simulated_odometry", "body_velocity",
           "odom_topic", "odom_frame", "base_frame", "twist_topic"]


def odom_topic(robot):
    """``/<robot>/odom``: the absolute odometry topic of ``robot`` (its scenario name)."""
    return "/%s/odom" % robot


def odom_frame(robot):
    """``<robot>/odom``: the frame of the odometry's pose (the robot's pose at step 0)."""
    return "%s/odom" % robot


def base_frame(robot):
    """``<robot>/base_link``: the body frame of the odometry's twist."""
    return "%s/base_link" % robot


def twist_topic(prefix, body):
    """``<prefix>/<body>/twist``: a motion-capture body's velocity topic (vrpn_client_ros)."""
    return "%s/%s/twist" % (prefix, body)


def body_velocity(dynamics, u):
    """The body velocities :math:`(v, \\omega)` of a robot driven by control ``u``.

    .. math::
        \\text{unicycle } u = [v, \\omega]:\\ \\omega = u_1, \\qquad
        \\text{bicycle } u = [v, \\phi]:\\ \\omega = \\frac{v \\tan\\phi}{L}

    with :math:`L` the bicycle's wheelbase: the heading rate of
    :class:`~fgddf_ros.engine.Bicycle` (:math:`\\theta^+ = \\theta + \\frac{v}{L}\\tan\\phi\\,dt`),
    which is what a Jackal's odometry measures (it has no steering angle).

    Parameters
    ----------
    dynamics : Bicycle or Unicycle
    u : array_like (2,)

    Returns
    -------
    (float, float)
        Speed [m/s] and yaw rate [rad/s].

    Raises
    ------
    ModelError
        ``dynamics`` is neither.
    """
    v = float(u[0])
    if isinstance(dynamics, Unicycle):
        return v, float(u[1])
    if isinstance(dynamics, Bicycle):
        return v, v / dynamics.L * math.tan(float(u[1]))   # as Bicycle.propagate computes it
    raise ModelError("body velocities of %r: not a bicycle or unicycle" % (dynamics,))


class RobotOdometry:
    """The odometry samples of one robot, one per step interval.

    Sample ``k`` covers :math:`(t_k, t_{k+1}]` and is stamped :math:`t_{k+1} = t_0 + (k+1)\\,dt`
    (``stamp_steps[k] = k + 1``):

    .. math::
        \\tilde v_k = v_k + \\sigma_v\\, n_{k,0}, \\qquad
        \\tilde\\omega_k = \\omega_k + \\sigma_\\omega\\, n_{k,1}, \\qquad n_k \\sim \\mathcal N(0, I_2)

    Attributes
    ----------
    robot : str
    variable : Variable
        Its pose variable.
    index : int
        The robot's position in the scenario (its noise stream).
    std : (float, float)
        :math:`(\\sigma_v, \\sigma_\\omega)` [m/s, rad/s].
    stamp_steps : ndarray of int (steps,)
        Step of each sample's stamp, ``k + 1``.
    true_v, true_omega : ndarray (steps,)
        The exact body velocities (:func:`body_velocity` of the recording's control).
    v, omega : ndarray (steps,)
        What is published: the exact ones plus the noise (equal to them when ``std`` is 0).
    pose : ndarray (steps + 1, 3)
        Dead-reckoned :math:`[x, y, \\theta]` in :func:`odom_frame` (row 0 the origin, the robot's
        pose at step 0), integrated from ``v``, ``omega`` with the engine's Euler step.
    """

    def __init__(self, robot, variable, index, std, stamp_steps, true_v, true_omega, v, omega, pose):
        self.robot, self.variable, self.index, self.std = robot, variable, index, std
        self.stamp_steps = stamp_steps
        self.true_v, self.true_omega, self.v, self.omega, self.pose = true_v, true_omega, v, omega, pose

    @property
    def covariance(self):
        """The 6x6 row-major ``twist.covariance``: :math:`\\sigma_v^2` at [0] (linear x),
        :math:`\\sigma_\\omega^2` at [35] (angular z), the unused axes 0."""
        c = [0.0] * 36
        c[0], c[35] = self.std[0] ** 2, self.std[1] ** 2
        return c


class TargetTwist:
    """The known velocity of one ``controlled_position`` target per step interval.

    .. math::
        \\dot p_k = \\frac{u_k}{dt}

    with :math:`u_k` the recording's control displacement from step k to k + 1 (world frame,
    exact), stamped :math:`t_{k+1}` (``stamp_steps[k] = k + 1``).

    Attributes
    ----------
    body : str
        Its motion-capture body.
    variable : Variable
    stamp_steps : ndarray of int (steps,)
    velocity : ndarray (steps, 2)
    """

    def __init__(self, body, variable, stamp_steps, velocity):
        self.body, self.variable, self.stamp_steps, self.velocity = body, variable, stamp_steps, velocity


class SimulatedOdometry:
    """Odometry of every controlled robot and velocity of every controlled target of a run.

    Attributes
    ----------
    robots : list of RobotOdometry
        Scenario order.
    targets : list of TargetTwist
        Scenario order of the global variables.
    dt : float
    steps : int
        Number of step intervals (samples per series).
    """

    def __init__(self, robots, targets, dt, steps):
        self.robots, self.targets, self.dt, self.steps = robots, targets, dt, steps


def simulated_odometry(sc, rec):
    """The :class:`SimulatedOdometry` of recording ``rec`` of scenario ``sc``.

    Robots: each robot whose pose variable (:func:`~fgddf_ros.sim.mocap.robot_pose`) has a
    :class:`~fgddf_ros.engine.Bicycle` or :class:`~fgddf_ros.engine.Unicycle` dynamics, with the
    body velocities of :func:`body_velocity` and noise of standard deviations
    ``truth.robots.odometry_std``: two standard normals per step, always drawn (whatever the
    std), from ``default_rng([seed, ODOMETRY_STREAM, i])``, ``i`` the robot's index in the
    scenario. Targets: each target variable the recording has a control for (a
    ``controlled_position`` target driven by the model), velocity :math:`u_k / dt`.

    Parameters
    ----------
    sc : Scenario
    rec : Recording
        A run of ``sc`` (:func:`~fgddf_ros.sim.recording.simulate`); it is only read.

    Raises
    ------
    ModelError
        The recording lacks the control of a controlled robot at some step (not a recording of
        ``sc``); the message names the variable and the step.
    """
    n = rec.steps
    dt = float(sc.dt)
    stamp_steps = np.arange(1, n + 1)
    sigma = tuple(float(s) for s in sc.truth.robots.odometry_std)
    robots = []
    for i, r in enumerate(sc.robots):
        pose_var = robot_pose(sc, r)
        if pose_var is None:
            continue
        model = sc.specs[pose_var].dynamics
        if not isinstance(model, (Bicycle, Unicycle)):
            continue
        true_v, true_omega = np.zeros(n), np.zeros(n)
        for k in range(n):
            if pose_var not in rec.controls[k]:
                raise ModelError("no control of %s at step %d in the recording" % (pose_var.name, k))
            true_v[k], true_omega[k] = body_velocity(model, rec.controls[k][pose_var])
        z = np.random.default_rng([int(rec.seed), ODOMETRY_STREAM, i]).standard_normal((n, 2))
        v, omega = true_v + sigma[0] * z[:, 0], true_omega + sigma[1] * z[:, 1]
        pose = np.zeros((n + 1, 3))
        step = Unicycle(dt, np.zeros((3, 3)))
        for k in range(n):
            pose[k + 1] = step.propagate(pose[k], (v[k], omega[k]))[0]
        robots.append(RobotOdometry(r, pose_var, i, sigma, stamp_steps, true_v, true_omega, v, omega, pose))
    targets = []
    for var in sc.global_variables:
        if var.kind is not Kind.TARGET or not n or var not in rec.controls[0]:
            continue
        vel = np.array([np.asarray(rec.controls[k][var], dtype=float) / dt for k in range(n)]).reshape(n, -1)
        targets.append(TargetTwist(sc.vicon.bodies[var], var, stamp_steps, vel))
    return SimulatedOdometry(robots, targets, dt, n)
