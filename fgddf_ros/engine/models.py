"""Dynamics and measurement models, linear and nonlinear, with Jacobians.

Dynamics act on one variable each (each variable's motion is independent of the
others, as in every scenario of the paper):

.. math:: x_{k+1} = f(x_k, u_k) + w_k,\\qquad w_k\\sim\\mathcal N(0, Q)

Measurement models act on an ordered tuple of variables:

.. math:: z = h(\\chi_s) + v,\\qquad v\\sim\\mathcal N(0, R)

Nonlinear models are linearized at the current mean (extended information filter,
Thrun et al., *Probabilistic Robotics*, Table 3.6); bearings are wrapped to
:math:`(-\\pi, \\pi]` in the residual.
"""
import math

import numpy as np

from .errors import ModelError
from .linalg import as_matrix, as_vector, check_psd, check_spd, spd_inverse
from .variables import Variable


_TWO_PI = 2.0 * math.pi


def wrap_angle(a):
    """Wrap angle(s) to :math:`(-\\pi, \\pi]` (a float for a scalar, else an array)."""
    if isinstance(a, (float, int)):
        w = math.fmod(a + math.pi, _TWO_PI)
        w = w + math.pi if w <= 0.0 else w - math.pi
        return w
    w = np.mod(np.asarray(a, dtype=float) + np.pi, _TWO_PI) - np.pi
    return np.where(w == -np.pi, np.pi, w)


# ---------------------------------------------------------------------------
# Dynamics
# ---------------------------------------------------------------------------
class Dynamics:
    """Base class: the motion of one variable over one time step.

    Attributes
    ----------
    dim : int
        State dimension.
    control_dim : int
        Dimension of the control input :math:`u` (0: none).
    Q : ndarray
        Additive process noise covariance per step (symmetric PSD).
    static : bool
        True for a variable that does not move (bias, landmark): no prediction
        factor, no time index.
    linear : bool
        True if :math:`f` is affine with a constant Jacobian.
    angle_indices : tuple of int
        Components that are angles; :meth:`propagate` returns them wrapped to (-pi, pi].
    """

    dim = 0
    control_dim = 0
    static = False
    linear = True
    angle_indices = ()

    def propagate(self, x, u=None):
        """Return :math:`(f(x,u), F=\\partial f/\\partial x)` at ``x``."""
        raise NotImplementedError


class Static(Dynamics):
    """A variable that does not change: :math:`x_{k+1} = x_k` with no noise."""

    static = True

    def __init__(self, dim):
        self.dim = int(dim)
        self.Q = np.zeros((self.dim, self.dim))
        self.F = np.eye(self.dim)

    def propagate(self, x, u=None):
        return x, self.F

    def __repr__(self):
        return "Static(%d)" % self.dim


class LinearDynamics(Dynamics):
    """:math:`x_{k+1} = F x_k + G u_k + w_k`.

    Parameters
    ----------
    F : array_like, (n, n)
        State transition.
    Q : array_like, (n, n)
        Process noise covariance (symmetric PSD).
    G : array_like, (n, m), optional
        Control input matrix.
    name : str
        Used in error messages.
    """

    def __init__(self, F, Q, G=None, name="linear dynamics"):
        F = np.asarray(F, dtype=float)
        if F.ndim != 2 or F.shape[0] != F.shape[1]:
            raise ModelError("%s: F must be square, got shape %s" % (name, F.shape))
        n = F.shape[0]
        self.dim = n
        self.F = as_matrix(F, (n, n), name + ": F")
        self.Q = check_psd(Q, n, name + ": Q")
        if G is None:
            self.G = None
            self.control_dim = 0
        else:
            G = np.asarray(G, dtype=float)
            if G.ndim != 2 or G.shape[0] != n:
                raise ModelError("%s: G must have %d rows, got shape %s" % (name, n, G.shape))
            self.G = as_matrix(G, G.shape, name + ": G")
            self.control_dim = G.shape[1]
        self.name = name

    def propagate(self, x, u=None):
        fx = self.F @ x
        if u is not None:
            if self.G is None:
                raise ModelError("%s takes no control input" % self.name)
            fx = fx + self.G @ u
        return fx, self.F

    def __repr__(self):
        return "LinearDynamics(dim=%d, control_dim=%d)" % (self.dim, self.control_dim)


def constant_velocity(dt, Q, name="constant velocity"):
    """Nearly-constant-velocity model for :math:`t=[x,\\dot x,y,\\dot y]`.

    .. math::
        F=\\begin{bmatrix}1&dt&0&0\\\\0&1&0&0\\\\0&0&1&dt\\\\0&0&0&1\\end{bmatrix},\\quad
        G=\\begin{bmatrix}dt^2/2&0\\\\dt&0\\\\0&dt^2/2\\\\0&dt\\end{bmatrix}

    ``Q`` is the full additive covariance per step (the paper's hardware experiment, Section V:
    ``Q = 0.08 I4``); a scalar is read as ``Q * I4``.
    """
    dt = float(dt)
    if not dt > 0:
        raise ModelError("%s: dt must be positive, got %r" % (name, dt))
    F = np.array([[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1]], dtype=float)
    G = np.array([[dt * dt / 2, 0], [dt, 0], [0, dt * dt / 2], [0, dt]], dtype=float)
    Q = np.asarray(Q, dtype=float)
    if Q.ndim == 0:
        Q = float(Q) * np.eye(4)
    return LinearDynamics(F, Q, G, name=name)


def controlled_position(Q, name="controlled position"):
    """Position with a known control displacement: :math:`x_{k+1} = x_k + u_k + w_k`.

    The paper's simulated targets (Section IV-A): 2-D position, known motion control
    :math:`u^m_k`, additive Gaussian noise.
    """
    Q = np.asarray(Q, dtype=float)
    n = Q.shape[0] if Q.ndim == 2 else 2
    if Q.ndim == 0:
        Q = float(Q) * np.eye(2)
    return LinearDynamics(np.eye(n), Q, np.eye(n), name=name)


def _pose_step(x, v, rate, dt):
    """One Euler step of a pose :math:`[x, y, \\theta]` moving at speed ``v`` and heading rate
    ``rate``: :math:`(f, F)` of the bicycle (rate :math:`v\\tan\\phi/L`) and the unicycle
    (rate :math:`\\omega`), docs/theory.md §11.2-11.3."""
    th = float(x[2])
    c, s = math.cos(th), math.sin(th)
    fx = np.array([x[0] + v * c * dt, x[1] + v * s * dt, wrap_angle(th + rate * dt)])
    F = np.array([[1.0, 0.0, -v * s * dt], [0.0, 1.0, v * c * dt], [0.0, 0.0, 1.0]])
    return fx, F


#: the largest steering angle :meth:`Bicycle.from_twist` gives [rad] (89 deg; a real car steers
#: below 45 deg): a larger one is a rate at near-zero speed, which a bicycle cannot follow
STEER_LIMIT = math.radians(89.0)


class Bicycle(Dynamics):
    """Discrete Dubins/bicycle model of a robot pose :math:`r=[x, y, \\theta]`.

    .. math::
        x^+ = x + v\\cos\\theta\\,dt,\\quad y^+ = y + v\\sin\\theta\\,dt,\\quad
        \\theta^+ = \\theta + \\frac{v}{L}\\tan\\phi\\,dt

    with control :math:`u=[v, \\phi]` (speed in m/s, steering angle in rad) and
    additive noise :math:`Q` (paper, Section IV-A; docs/theory.md §11.2).

    .. math::
        F = \\begin{bmatrix}1&0&-v\\sin\\theta\\,dt\\\\0&1&v\\cos\\theta\\,dt\\\\0&0&1\\end{bmatrix}
    """

    dim = 3
    control_dim = 2
    linear = False
    angle_indices = (2,)

    def __init__(self, dt, wheelbase, Q, name="bicycle"):
        self.dt = float(dt)
        self.L = float(wheelbase)
        if not self.dt > 0 or not self.L > 0:
            raise ModelError("%s: dt and wheelbase must be positive" % name)
        self.Q = check_psd(Q, 3, name + ": Q")
        self.name = name

    def propagate(self, x, u=None):
        if u is None:
            raise ModelError("%s needs a control input [v, phi]" % self.name)
        v, phi = float(u[0]), float(u[1])
        return _pose_step(x, v, v / self.L * math.tan(phi), self.dt)

    def control_jacobian(self, x, u):
        """:math:`G_u=\\partial f/\\partial[v,\\phi]` (docs/theory.md §11.2): maps a control's
        covariance into the state's (:class:`~.information_filter.Control`)."""
        v, phi = float(u[0]), float(u[1])
        th = float(x[2])
        dt = self.dt
        return np.array([[math.cos(th) * dt, 0.0], [math.sin(th) * dt, 0.0],
                         [math.tan(phi) * dt / self.L, v * dt / (self.L * math.cos(phi) ** 2)]])

    def from_twist(self, v, omega, M):
        """The control :math:`[v, \\phi]` and its covariance from body velocities :math:`[v, \\omega]`
        (a robot's odometry) with covariance ``M``: the steering angle that turns at that rate,

        .. math::
            \\phi = \\arctan\\frac{L\\,\\omega}{v},\\qquad
            J = \\frac{\\partial[v, \\phi]}{\\partial[v, \\omega]}
              = \\begin{bmatrix}1 & 0\\\\ -\\frac{L\\omega}{v^2 + L^2\\omega^2} &
                \\frac{L v}{v^2 + L^2\\omega^2}\\end{bmatrix},\\qquad M_u = J M J^T

        (docs/theory.md §11.2; first order). At :math:`v = 0` a bicycle does not turn: :math:`\\omega = 0`
        gives :math:`\\phi = 0` (whose noise then moves nothing, :math:`G_u` of
        :meth:`control_jacobian` has :math:`v` in its steering column). A rate that needs a
        steering angle beyond :data:`STEER_LIMIT` (:math:`|L\\omega| > \\tan(\\text{STEER\\_LIMIT})\\,|v|`,
        a bicycle turning in place, where :math:`G_u J` cancels catastrophically) raises
        :class:`ModelError`."""
        v, omega = float(v), float(omega)
        M = np.array(M, dtype=float)
        if abs(self.L * omega) > math.tan(STEER_LIMIT) * abs(v):
            raise ModelError("%s: a yaw rate of %g rad/s at %g m/s needs a steering angle beyond %.1f deg (a "
                             "bicycle cannot turn in place)" % (self.name, omega, v, math.degrees(STEER_LIMIT)))
        if v == 0.0:   # (then omega == 0)
            J = np.array([[1.0, 0.0], [0.0, 0.0]])
            return np.array([0.0, 0.0]), J @ M @ J.T
        d = v * v + (self.L * omega) ** 2
        J = np.array([[1.0, 0.0], [-self.L * omega / d, self.L * v / d]])
        return np.array([v, math.atan(self.L * omega / v)]), J @ M @ J.T

    def __repr__(self):
        return "Bicycle(dt=%g, L=%g)" % (self.dt, self.L)


class Unicycle(Dynamics):
    """Discrete unicycle (skid-steer) model of a robot pose :math:`r=[x, y, \\theta]`, driven by
    its body velocities, as a Jackal's odometry reports them.

    .. math::
        x^+ = x + v\\cos\\theta\\,dt,\\quad y^+ = y + v\\sin\\theta\\,dt,\\quad
        \\theta^+ = \\theta + \\omega\\,dt

    with control :math:`u=[v, \\omega]` (forward speed in m/s, yaw rate in rad/s: ``twist.linear.x``
    and ``twist.angular.z`` of ``nav_msgs/Odometry``) and additive noise :math:`Q` (Euler
    discretisation, as the bicycle; docs/theory.md §11.3). A skid-steer robot turns on the spot,
    so :math:`\\omega` is not tied to :math:`v` as the bicycle's :math:`v\\tan\\phi/L` is.

    .. math::
        F = \\begin{bmatrix}1&0&-v\\sin\\theta\\,dt\\\\0&1&v\\cos\\theta\\,dt\\\\0&0&1\\end{bmatrix},\\qquad
        G_u = \\begin{bmatrix}\\cos\\theta\\,dt&0\\\\\\sin\\theta\\,dt&0\\\\0&dt\\end{bmatrix}
    """

    dim = 3
    control_dim = 2
    linear = False
    angle_indices = (2,)

    def __init__(self, dt, Q, name="unicycle"):
        self.dt = float(dt)
        if not self.dt > 0:
            raise ModelError("%s: dt must be positive" % name)
        self.Q = check_psd(Q, 3, name + ": Q")
        self.name = name

    def propagate(self, x, u=None):
        if u is None:
            raise ModelError("%s needs a control input [v, omega]" % self.name)
        return _pose_step(x, float(u[0]), float(u[1]), self.dt)

    def control_jacobian(self, x, u):
        """:math:`G_u=\\partial f/\\partial[v,\\omega]` (docs/theory.md §11.3): maps a control's
        covariance (odometry's twist covariance) into the state's."""
        th = float(x[2])
        dt = self.dt
        return np.array([[math.cos(th) * dt, 0.0], [math.sin(th) * dt, 0.0], [0.0, dt]])

    def from_twist(self, v, omega, M):
        """The control :math:`u = [v, \\omega]` and its covariance from a robot's odometry: the body
        velocities themselves (the bicycle's :meth:`Bicycle.from_twist` converts them)."""
        return np.array([float(v), float(omega)]), np.array(M, dtype=float)

    def __repr__(self):
        return "Unicycle(dt=%g)" % self.dt


# ---------------------------------------------------------------------------
# Measurements
# ---------------------------------------------------------------------------
class MeasurementModel:
    """Base class: :math:`z = h(\\chi_s) + v`, :math:`v \\sim \\mathcal N(0, R)`.

    Attributes
    ----------
    variables : tuple of Variable
        The measured variables :math:`\\chi_s`, in order.
    dim : int
        Measurement dimension.
    R : ndarray
        Noise covariance (SPD).
    linear : bool
        True if :math:`h(\\chi)=H\\chi` with constant blocks (then the information
        contribution :math:`H^T R^{-1} H` is cached).
    angle_indices : tuple of int
        Components that are angles, wrapped in the residual.
    """

    linear = False
    angle_indices = ()
    #: True if the model implements :meth:`linearize_into` (a faster path of the filter)
    fills_rows = False

    def _init_noise(self, R, name):
        self.R = check_spd(R, self.dim, name + ": R")
        self.R_inv = spd_inverse(self.R, name + ": R")

    def linearize(self, means):
        """Return ``(h, blocks)``: :math:`h(\\bar\\chi)` and one Jacobian block per variable."""
        raise NotImplementedError

    def h(self, values):
        """:math:`h(\\chi)` alone (e.g. to synthesize measurements from the truth)."""
        return self.linearize(values)[0]

    def residual(self, z, h):
        """:math:`z - h`, with angle components wrapped."""
        r = z - h
        for i in self.angle_indices:
            r[i] = wrap_angle(r[i])
        return r

    def check_value(self, z):
        """Validate a measured value (shape and finiteness)."""
        return as_vector(z, self.dim, "measurement %s" % self.name)


class LinearMeasurement(MeasurementModel):
    """:math:`z = \\sum_v H_v v + v`, e.g. the hardware scenario's
    :math:`y = t + s + v` (``H_t=[[1,0,0,0],[0,0,1,0]]``, ``H_s = I_2``).

    Parameters
    ----------
    blocks : sequence of (Variable, array_like)
        The measured variables with their Jacobian blocks, in order.
    R : array_like
        Noise covariance.
    name : str
        Used in messages and logs.
    """

    linear = True

    def __init__(self, blocks, R, name="linear measurement"):
        blocks = list(blocks)
        if not blocks:
            raise ModelError("%s: needs at least one measured variable" % name)
        self.name = name
        self.variables = tuple(v for v, _ in blocks)
        dim = None
        Hs = []
        for v, H in blocks:
            if not isinstance(v, Variable):
                raise ModelError("%s: %r is not a Variable" % (name, v))
            H = np.asarray(H, dtype=float)
            if H.ndim != 2 or H.shape[1] != v.dim:
                raise ModelError("%s: block of %r must have %d columns, got shape %s"
                                 % (name, v.name, v.dim, H.shape))
            if dim is None:
                dim = H.shape[0]
            elif H.shape[0] != dim:
                raise ModelError("%s: block of %r has %d rows, expected %d"
                                 % (name, v.name, H.shape[0], dim))
            Hs.append(as_matrix(H, H.shape, "%s: block of %s" % (name, v.name)))
        self.dim = dim
        self.H_blocks = tuple(Hs)
        self.H = np.hstack(Hs)
        self._init_noise(R, name)

    def linearize(self, means):
        h = sum(H @ m for H, m in zip(self.H_blocks, means))
        return h, self.H_blocks

    def __repr__(self):
        return "LinearMeasurement(%s, [%s])" % (self.name, ", ".join(v.name for v in self.variables))


class RangeBearing(MeasurementModel):
    """Range and bearing from a robot pose :math:`[x, y, \\theta]` to a point.

    The point is either a known landmark position or an estimated target variable
    (position components ``target_xy``). With :math:`\\delta = p - [x, y]`,
    :math:`q = \\delta^T\\delta`:

    .. math::
        h = \\begin{bmatrix}\\sqrt q\\\\ \\operatorname{atan2}(\\delta_y, \\delta_x) - \\theta\\end{bmatrix},\\quad
        H_{pose} = \\begin{bmatrix}-\\delta_x/\\sqrt q & -\\delta_y/\\sqrt q & 0\\\\
        \\delta_y/q & -\\delta_x/q & -1\\end{bmatrix},\\quad
        H_{p} = \\begin{bmatrix}\\delta_x/\\sqrt q & \\delta_y/\\sqrt q\\\\
        -\\delta_y/q & \\delta_x/q\\end{bmatrix}

    (Thrun et al., eq. 7.14; docs/theory.md §11.1). The bearing residual is wrapped.

    Raises :class:`ModelError` if the predicted range is below ``min_range`` (the
    Jacobian is undefined there; the measurement is rejected, not clamped).
    """

    dim = 2
    angle_indices = (1,)

    def __init__(self, pose, R, landmark=None, target=None, target_xy=(0, 1),
                 min_range=1e-6, name="range-bearing"):
        if (landmark is None) == (target is None):
            raise ModelError("%s: give exactly one of landmark or target" % name)
        if not isinstance(pose, Variable) or pose.dim != 3:
            raise ModelError("%s: pose must be a 3-dim Variable [x, y, theta]" % name)
        self.name = name
        self.pose = pose
        self.min_range = float(min_range)
        if landmark is not None:
            self.landmark = as_vector(landmark, 2, name + ": landmark position")
            self._lx, self._ly = float(self.landmark[0]), float(self.landmark[1])
            self.target = None
            self.variables = (pose,)
        else:
            if not isinstance(target, Variable):
                raise ModelError("%s: target must be a Variable" % name)
            ix, iy = int(target_xy[0]), int(target_xy[1])
            if not (0 <= ix < target.dim and 0 <= iy < target.dim and ix != iy):
                raise ModelError("%s: target_xy %r out of range for %r" % (name, target_xy, target.name))
            self.landmark = None
            self.target = target
            self.target_xy = (ix, iy)
            self.variables = (pose, target)
        self._init_noise(R, name)

    def point(self, means):
        """Position of the observed point at the linearization means."""
        if self.target is None:
            return self.landmark
        t = means[1]
        return np.array([t[self.target_xy[0]], t[self.target_xy[1]]])

    def _geometry(self, x, y, px, py):
        """:math:`(\\delta_x, \\delta_y, q, \\sqrt q)` from the pose position to the point; refuses
        a range below ``min_range`` (the Jacobian is undefined there)."""
        dx, dy = px - x, py - y
        q = dx * dx + dy * dy
        if q < self.min_range ** 2:
            raise ModelError("%s: predicted range %.3g m is below min_range %.3g m"
                             % (self.name, math.sqrt(q), self.min_range))
        return dx, dy, q, math.sqrt(q)

    def h(self, values):
        r = values[0]
        p = self.point(values)
        dx, dy, q, sq = self._geometry(float(r[0]), float(r[1]), float(p[0]), float(p[1]))
        return np.array([sq, wrap_angle(math.atan2(dy, dx) - float(r[2]))])

    def linearize(self, means):
        r = means[0]
        th = float(r[2])
        p = self.point(means)
        dx, dy, q, sq = self._geometry(float(r[0]), float(r[1]), float(p[0]), float(p[1]))
        h = np.array([sq, wrap_angle(math.atan2(dy, dx) - th)])
        H_pose = np.array([[-dx / sq, -dy / sq, 0.0], [dy / q, -dx / q, -1.0]])
        if self.target is None:
            return h, (H_pose,)
        H_t = np.zeros((2, self.target.dim))
        H_t[:, self.target_xy[0]] = -H_pose[:, 0]   # the point enters with the opposite sign
        H_t[:, self.target_xy[1]] = -H_pose[:, 1]
        return h, (H_pose, H_t)

    fills_rows = True

    def linearize_into(self, z, mu, slices, H, r, row):
        """:meth:`linearize` and :meth:`residual` at the stacked mean ``mu`` in one pass: writes
        the Jacobian blocks into rows ``row:row+2`` of ``H`` (columns ``slices``) and the
        wrapped residual :math:`z - h(\\mu)` into ``r[row:row+2]`` (the filter's fast path)."""
        ps = slices[0].start
        if self.target is None:
            px, py = self._lx, self._ly
        else:
            ts = slices[1].start
            px, py = float(mu[ts + self.target_xy[0]]), float(mu[ts + self.target_xy[1]])
        dx, dy, q, sq = self._geometry(float(mu[ps]), float(mu[ps + 1]), px, py)
        r0, r1 = H[row], H[row + 1]
        r0[ps], r0[ps + 1] = -dx / sq, -dy / sq
        r1[ps], r1[ps + 1], r1[ps + 2] = dy / q, -dx / q, -1.0
        if self.target is not None:
            ix, iy = ts + self.target_xy[0], ts + self.target_xy[1]
            r0[ix], r1[ix] = dx / sq, -dy / q
            r0[iy], r1[iy] = dy / sq, dx / q
        r[row] = float(z[0]) - sq
        r[row + 1] = wrap_angle(float(z[1]) - wrap_angle(math.atan2(dy, dx) - float(mu[ps + 2])))

    def __repr__(self):
        return "RangeBearing(%s)" % self.name


class Measurement:
    """A measured value together with the model that explains it.

    Parameters
    ----------
    model : MeasurementModel
    value : array_like, shape (model.dim,)
        Validated at construction (shape, finiteness).
    """

    __slots__ = ("model", "value")

    def __init__(self, model, value):
        self.model = model
        self.value = model.check_value(value)

    @classmethod
    def trusted(cls, model, value):
        """A measurement from a source that already guarantees shape and finiteness
        (the simulator); skips the per-value checks."""
        m = cls.__new__(cls)
        m.model = model
        m.value = value
        return m

    def __repr__(self):
        return "Measurement(%s, %s)" % (self.model.name, np.array2string(self.value, precision=3))
