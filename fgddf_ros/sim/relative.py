"""Relative (range and bearing) measurements synthesised from known poses: the truth of the
offline simulator or the poses of a motion-capture system (the Vicon node).

A robot at pose :math:`r = [x, y, \\psi]` (:math:`\\psi` its yaw) observes a point :math:`p` (a
known landmark, or the 2-D position of a target) with a
:class:`~fgddf_ros.engine.models.RangeBearing` model:

.. math::
    \\delta = p - [x, y],\\qquad
    z = \\begin{bmatrix}\\|\\delta\\|\\\\ \\operatorname{atan2}(\\delta_y, \\delta_x) - \\psi\\end{bmatrix}
    + v,\\qquad v \\sim \\mathcal N(0, R)

with the bearing wrapped to :math:`(-\\pi, \\pi]`. A sensor with a sensing range ``max_range``
(:attr:`fgddf_ros.scenario.loader.Sensor.max_range`, infinite by default) and a blind zone
``min_range`` (0 by default) sees the point only if its true range :math:`\\|\\delta\\|` is in
``[min_range, max_range]``.

Pure functions (no ROS, no random state): the caller draws the noise.
"""
import math

import numpy as np

from ..engine import wrap_angle
from ..engine.errors import ModelError


def observed_point(model, target_xy=None):
    """The point :math:`p` that ``model`` observes: its landmark, or the target position given.

    Parameters
    ----------
    model : RangeBearing
    target_xy : array_like, shape (2,), optional
        The target's true 2-D position; required for a target model, refused for a landmark model.

    Raises
    ------
    ModelError
        Naming the model, when ``target_xy`` is missing for a target model or given for a landmark model.
    """
    if model.target is None:
        if target_xy is not None:
            raise ModelError("%s observes a landmark: target_xy must not be given" % model.name)
        return np.asarray(model.landmark, dtype=float)
    if target_xy is None:
        raise ModelError("%s observes target %s: target_xy is required" % (model.name, model.target.name))
    p = np.asarray(target_xy, dtype=float).reshape(-1)
    if p.shape != (2,):
        raise ModelError("%s: target_xy must have 2 components, got shape %s" % (model.name, p.shape))
    return p


def true_range(model, pose, target_xy=None):
    """The true range :math:`\\|p - [x, y]\\|` from ``pose`` to the point ``model`` observes.

    Parameters
    ----------
    model : RangeBearing
    pose : array_like, shape (3,)
        The robot's pose :math:`[x, y, \\psi]` (only the position is used).
    target_xy : array_like, shape (2,), optional
        See :func:`observed_point`.

    Returns
    -------
    float
    """
    p = observed_point(model, target_xy)
    return math.hypot(float(p[0]) - float(pose[0]), float(p[1]) - float(pose[1]))


def within_range(model, pose, max_range, target_xy=None, min_range=0.0):
    """True if the point ``model`` observes is within the sensing range of a robot at ``pose``.

    .. math:: \\text{min\\_range} \\le \\|p - [x, y]\\| \\le \\text{max\\_range}

    Parameters
    ----------
    model : RangeBearing
    pose : array_like, shape (3,)
    max_range : float
        The sensor's sensing range [m]; ``math.inf`` sees everything.
    target_xy : array_like, shape (2,), optional
        See :func:`observed_point`.
    min_range : float
        The sensor's blind zone [m] (0: none).
    """
    if math.isinf(max_range) and min_range <= 0.0:
        return True
    return min_range <= true_range(model, pose, target_xy) <= max_range


def measure(model, pose, target_xy=None, noise=None):
    """The measurement :math:`z = h(r, p) + v` of ``model`` from ``pose``, bearing wrapped.

    .. math::
        h(r, p) = \\begin{bmatrix}\\sqrt{\\delta^T\\delta}\\\\
        \\operatorname{atan2}(\\delta_y, \\delta_x) - \\psi\\end{bmatrix},\\qquad
        z_2 \\leftarrow \\operatorname{wrap}(z_2) \\in (-\\pi, \\pi]

    :math:`h` is the engine model's own (:meth:`RangeBearing.h`), so a measurement synthesised
    here is exactly what the filters predict at the truth.

    Parameters
    ----------
    model : RangeBearing
    pose : array_like, shape (3,)
        The robot's true pose :math:`[x, y, \\psi]`.
    target_xy : array_like, shape (2,), optional
        The target's true 2-D position (target models only; see :func:`observed_point`).
    noise : array_like, shape (2,), optional
        The noise draw :math:`v` (e.g. :math:`L e`, :math:`LL^T = R`); None: no noise.

    Returns
    -------
    ndarray, shape (2,)

    Raises
    ------
    ModelError
        A missing or superfluous ``target_xy``, or a true range below the model's ``min_range``
        (the robot on the point: the bearing is undefined).
    """
    p = observed_point(model, target_xy)
    r = np.asarray(pose, dtype=float).reshape(-1)
    if r.shape != (3,):
        raise ModelError("%s: pose must be [x, y, yaw], got shape %s" % (model.name, r.shape))
    if model.target is None:
        z = model.h([r])
    else:
        t = np.zeros(model.target.dim)
        t[list(model.target_xy)] = p
        z = model.h([r, t])
    if noise is not None:
        z = z + np.asarray(noise, dtype=float)
    for i in model.angle_indices:
        z[i] = wrap_angle(z[i])
    return z


def yaw_of_quaternion(x, y, z, w):
    """The yaw :math:`\\psi` (rotation about the world z axis) of a unit quaternion, after normalising.

    .. math:: \\psi = \\operatorname{atan2}\\big(2(wz + xy),\\ 1 - 2(y^2 + z^2)\\big)

    Returns
    -------
    float or None
        None if a component is not finite or the norm is too small to normalise (below 1e-6).
    """
    q = (float(x), float(y), float(z), float(w))
    if not all(math.isfinite(c) for c in q):
        return None
    n = math.sqrt(sum(c * c for c in q))
    if not n > 1e-6 or not math.isfinite(n):
        return None
    x, y, z, w = (c / n for c in q)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
