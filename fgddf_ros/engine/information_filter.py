"""A robot's local factor graph, kept in dense information form.

Each robot's graph over its own scope :math:`\\chi^i` is collapsed into one
information vector and matrix: adding a factor adds its (scope-aligned) parameters,
and eliminating a node is a Schur complement. The filter runs the three steps of the
paper's Fig. 1 (a)-(c):

* **Prediction and marginalization of the past state.** Adding the prediction factor
  :math:`f(x_{k+1}, x_k)` and eliminating :math:`x_k` gives, in closed form
  (Eustice et al. 2006; docs/theory.md §4),

  .. math:: \\bar\\Lambda = (F\\Lambda_k^{-1}F^T + Q)^{-1},\\qquad \\bar\\zeta = \\bar\\Lambda\\,f(\\mu_k, u)

  which is valid for singular :math:`Q` (static variables have :math:`Q=0`, no time
  index and no prediction factor). The nonlinear case linearizes at :math:`\\mu_k`
  (extended information filter).
* **Measurement factors** :math:`\\Lambda \\mathrel{+}= H^T R^{-1} H`,
  :math:`\\zeta \\mathrel{+}= H^T R^{-1}(r + H\\bar\\mu)` with the (wrapped) residual
  :math:`r = z - h(\\bar\\mu)` (Thrun et al., Table 3.6).
* **Fusion factors** over common variables are added by :mod:`.agent`.

The filter never copies itself; prediction returns a :class:`Prediction` record that
conservative-filtering schemes may modify before it is committed.
"""
import math
from collections import OrderedDict

import numpy as np

from .errors import ModelError, UnknownVariableError
from .gaussian import InfoGaussian
from .linalg import as_vector, cholesky, eye, is_psd_spectrum, potrs, symmetrize
from .models import Dynamics, Measurement, wrap_angle

#: update plans kept per filter (least recently used first out)
PLAN_CACHE = 64


class Control:
    """A control input with its noise: :math:`u` and the covariance :math:`M` of its error (an
    odometry message's twist and twist covariance).

    Where a plain array is a control known exactly (the simulated robots' commands), a
    :class:`Control` adds its noise to the prediction through the control Jacobian:

    .. math:: \\Sigma_{k+1} = F\\Sigma_kF^\\top + Q + G_u M G_u^\\top

    (docs/theory.md §11.3; :math:`G_u` the model's ``control_jacobian``, or ``G`` of a linear one).

    Parameters
    ----------
    value : array_like, (m,)
    cov : array_like, (m, m)
        Symmetric positive semi-definite (zeros: exact, as many drivers publish).
    """

    __slots__ = ("value", "cov")

    def __init__(self, value, cov):
        self.value = np.asarray(value, dtype=float)
        self.cov = np.asarray(cov, dtype=float)

    def __repr__(self):
        return "Control(%s, cov diag %s)" % (self.value.tolist(), np.diag(self.cov).tolist())


def _control(u, dim, label, v):
    """A control input checked for shape and finiteness (fast path for float arrays).

    The fast path returns ``u`` when its sum is finite. :math:`u^Tu` (one BLAS ``ddot``, about half
    the cost of ``u.sum()`` on these short vectors) is tried first: it is finite only if every entry
    is, and then the sum is finite too (a sum that overflows has an entry above ``max/n``, whose
    square overflows), so the verdict is the same; ``u.sum()`` decides only when the square overflows.
    """
    if u.__class__ is np.ndarray and u.shape == (dim,) and u.dtype.kind == "f" and (
            math.isfinite(u.dot(u)) or math.isfinite(u.sum())):
        return u
    return as_vector(u, dim, "%s: control of %s" % (label, v.name))


def _control_noise(c, dim, label, v):
    """The covariance of a :class:`Control`, checked: ``(dim, dim)``, finite, symmetric, PSD."""
    M = c.cov
    what = "%s: control noise of %s" % (label, v.name)
    if M.shape != (dim, dim) or not np.isfinite(M).all():
        raise ModelError("%s must be a finite %dx%d matrix" % (what, dim, dim))
    if not np.array_equal(M, M.T):
        raise ModelError("%s is not symmetric" % what)
    if not is_psd_spectrum(np.linalg.eigvalsh(M)):   # up to round-off (a rank-1 M has eigenvalues ~ -1e-19)
        raise ModelError("%s is not positive semi-definite" % what)
    return M


class Prediction:
    """The moments of one prediction step, before they are committed.

    Attributes
    ----------
    mean_prior, cov_prior : ndarray
        :math:`\\mu_k, \\Sigma_k` (filtered, before prediction).
    F, Q : ndarray
        Block-diagonal transition Jacobian and process noise of the whole scope.
    mean, cov : ndarray
        :math:`\\mu_{k+1} = f(\\mu_k,u)`, :math:`\\Sigma_{k+1} = F\\Sigma_kF^T+Q` (:math:`+\\,G_uMG_u^T` for a
        :class:`Control` with its noise; exact for
        the robot's own data). Conservative schemes may replace ``cov``.
    """

    __slots__ = ("mean_prior", "cov_prior", "F", "Q", "mean", "cov")

    def __init__(self, mean_prior, cov_prior, F, Q, mean, cov):
        self.mean_prior = mean_prior
        self.cov_prior = cov_prior
        self.F = F
        self.Q = Q
        self.mean = mean
        self.cov = cov


class InformationFilter:
    """Dense information filter over a fixed scope; the robot's collapsed factor graph.

    Parameters
    ----------
    prior : InfoGaussian
        Prior over the whole scope (must be positive definite).
    dynamics : mapping Variable -> Dynamics
        One model per variable of the scope (use :class:`~.models.Static` for
        constant variables such as biases).
    label : str
        Name used in error messages (e.g. the robot name).
    max_iterations : int
        Linearizations per nonlinear measurement update (1 = EIF; more = iterated).
    tolerance : float
        Stop relinearizing when the mean moves less than this (largest component).
    """

    def __init__(self, prior, dynamics, label="filter", max_iterations=1, tolerance=1e-3):
        self.label = label
        self.max_iterations = int(max_iterations)
        self.tolerance = float(tolerance)
        self.scope = prior.scope
        n = self.scope.dim
        self.zeta = np.array(prior.zeta, dtype=float)
        self.Lambda = np.array(prior.Lambda, dtype=float)
        cholesky(self.Lambda, "%s: prior information" % label)
        self.step = 0
        self._models = []
        Q = np.zeros((n, n))
        F = np.eye(n)
        for v in self.scope:
            try:
                m = dynamics[v]
            except KeyError:
                raise ModelError("%s: no dynamics model for variable %r" % (label, v.name))
            if not isinstance(m, Dynamics):
                raise ModelError("%s: dynamics of %r is not a Dynamics model" % (label, v.name))
            if m.dim != v.dim:
                raise ModelError("%s: dynamics of %r has dim %d, variable has dim %d"
                                 % (label, v.name, m.dim, v.dim))
            s = self.scope.slice(v)
            Q[s, s] = m.Q
            if m.linear and not m.static:
                F[s, s] = m.F
            self._models.append((v, s, m))
        self.dynamics = {v: m for v, _, m in self._models}
        self._nonlinear = [(v, s, m) for v, s, m in self._models if not m.linear and not m.static]
        self._controlled = [(v, s, m) for v, s, m in self._models
                            if m.linear and not m.static and getattr(m, "G", None) is not None]
        self._Q = Q
        self._F_lin = F
        self._F_identity = bool(np.array_equal(F, np.eye(n)))
        self._eye = eye(n)
        self._meas_cache = OrderedDict()   # tuple of models -> update plan, LRU (PLAN_CACHE)
        self._nis_index = {}               # model -> its variables' indices in the scope (bounded)
        # components that are angles (wrapped by their dynamics): a linearization point is moved to
        # the mean's branch of them
        self._angles = np.array([s.start + i for v, s, m in self._models for i in m.angle_indices], dtype=int)
        self._point = None    # fixed linearization point (linearize_at), None: the mean
        self._moments = None  # cached (mean, cov) of the current information
        self._chol = None     # cached Cholesky factor of the current information
        self.version = 0      # incremented on every change of (zeta, Lambda)

    # -- state access ------------------------------------------------------------
    def _changed(self):
        self._moments = None
        self._chol = None
        self.version += 1

    def information(self):
        """The current joint as an :class:`InfoGaussian` (copies)."""
        return InfoGaussian(self.scope, self.zeta.copy(), self.Lambda.copy(), check=False)

    def set_information(self, zeta, Lam, chol=None):
        """Replace the joint (used by fusion and conservative filtering).

        ``chol``, if given, is the lower Cholesky factor of ``Lam`` with zeros above the
        diagonal (from a positive-definiteness check); :meth:`cholesky` returns it.
        """
        self.zeta = zeta
        self.Lambda = Lam
        self._changed()
        self._chol = chol

    def cholesky(self):
        """Lower Cholesky factor of the current information, zero above the diagonal (cached)."""
        if self._chol is None:
            self._chol = cholesky(self.Lambda, "information", clean=1, owner=self.label)
        return self._chol

    def moments(self):
        """``(mean, cov)`` of the joint (cached until the state changes)."""
        if self._moments is None:
            cov, _ = potrs(self.cholesky(), self._eye, 1)
            self._moments = (cov.dot(self.zeta), cov)
        return self._moments

    def mean(self):
        """Current mean :math:`\\mu=\\Lambda^{-1}\\zeta`."""
        return self.moments()[0]

    def estimate(self, v):
        """``(mean, cov)`` of one variable (its marginal)."""
        s = self.scope.slice(v)
        mu, cov = self.moments()
        return mu[s].copy(), cov[s, s].copy()

    # -- linearization point -------------------------------------------------------------
    def linearize_at(self, values):
        """Linearize the nonlinear models at ``values`` instead of the mean, until changed.

        The filter is then the linearized (Kalman) filter about that point: a transition
        :math:`f(x) \approx f(p) + F_p(x - p)` and a measurement
        :math:`z - h(p) + H_p p \approx H_p x` (Bar-Shalom, Li & Kirubarajan 2001, 10.3.1).
        Given the true trajectory, every filter of a team and the centralized one share the
        same Jacobians, so their information matrices do not depend on their estimates and
        can be compared (the evaluation mode of ``fgddf losssweep --linearize truth``;
        docs/conservative.md). Angle components of the point are moved to the mean's branch.

        Parameters
        ----------
        values : mapping Variable -> array_like, or None
            A value for every variable of the scope; ``None`` returns to the mean (EKF).
        """
        if values is None:
            self._point = None
            return
        parts = []
        for v in self.scope:
            if v not in values:
                raise ModelError("%s: the linearization point has no value for variable %r" % (self.label, v.name))
            parts.append(as_vector(values[v], v.dim, "%s: linearization point of %s" % (self.label, v.name)))
        self._point = np.concatenate(parts)

    @property
    def linearization_point(self):
        """The fixed linearization point as one vector in scope order (None: the mean); set it
        back with the value read (what :meth:`linearize_at` stored)."""
        return self._point

    @linearization_point.setter
    def linearization_point(self, point):
        self._point = None if point is None else np.array(point, dtype=float)

    def rewind(self, zeta, Lam, step):
        """Set the information and the step counter back to a state the filter held before
        (the agent's replay of a prediction, :meth:`~fgddf_ros.engine.Agent.receive`)."""
        self.set_information(zeta, Lam)
        self.step = int(step)

    def _point_near(self, mu):
        """The fixed linearization point with its angles on the branch of ``mu``, or ``mu``."""
        if self._point is None:
            return mu
        p = self._point.copy()
        if len(self._angles):
            a = self._angles
            p[a] = mu[a] + wrap_angle(p[a] - mu[a])
        return p

    # -- prediction ------------------------------------------------------------------
    def propagate(self, controls=None):
        """Compute the prediction to the next step without committing it.

        Parameters
        ----------
        controls : mapping Variable -> array_like, optional
            Control inputs; only the entries of this filter's variables are read (a
            team-wide broadcast is fine). Each is checked for shape and finiteness.
        """
        mu, cov = self.moments()
        noise = []   # (block, G M G^T) of the controls that carry a noise (Control)
        if self._F_identity and not self._nonlinear:   # random walk / static: F = I
            mean = mu.copy()
            self._add_controls(mean, controls, noise)
            pcov = cov + self._Q
            for s, N in noise:
                pcov[s, s] += N
            return Prediction(mu, cov, self._F_lin, self._Q, mean, pcov)
        if not self._nonlinear and not (controls and self._controlled):
            F = self._F_lin
            mean = F.dot(mu)
        else:
            F = self._F_lin.copy() if self._nonlinear else self._F_lin
            # F_lin = I (the linear models are random walks; a nonlinear block is overwritten below):
            # I mu is mu exactly, without the matrix product
            mean = mu.copy() if self._F_identity else self._F_lin.dot(mu)
            pt = self._point_near(mu)
            for v, s, m in self._nonlinear:
                u = controls.get(v) if controls else None
                if u is None and m.control_dim:
                    raise ModelError("%s: variable %r needs a control input" % (self.label, v.name))
                M = None
                if u.__class__ is Control:
                    u, M = u.value, _control_noise(u, m.control_dim, self.label, v)
                if u is not None:
                    u = _control(u, m.control_dim, self.label, v)
                fx, Fv = m.propagate(pt[s], u)
                if M is not None:   # G_u M G_u^T at the linearization point
                    G = m.control_jacobian(pt[s], u)
                    noise.append((s, G.dot(M).dot(G.T)))
                if pt is not mu:   # linearized about the fixed point: f(p) + F_p (mu - p)
                    fx = fx + Fv.dot(mu[s] - pt[s])
                    for i in m.angle_indices:
                        fx[i] = wrap_angle(fx[i])
                mean[s] = fx
                F[s, s] = Fv
            self._add_controls(mean, controls, noise)
        pcov = F.dot(cov).dot(F.T)
        pcov += self._Q
        for s, N in noise:
            pcov[s, s] += N
        return Prediction(mu, cov, F, self._Q, mean, pcov)

    def _add_controls(self, mean, controls, noise):
        """``mean += G u`` for the linear models that take a control input (in place); a
        :class:`Control`'s ``G M G^T`` is appended to ``noise`` as ``(block, matrix)``."""
        if not controls:
            return
        for v, s, m in self._controlled:
            u = controls.get(v)
            if u is not None:
                if u.__class__ is Control:
                    M = _control_noise(u, m.control_dim, self.label, v)
                    noise.append((s, m.G.dot(M).dot(m.G.T)))
                    u = u.value
                mean[s] += m.G.dot(_control(u, m.control_dim, self.label, v))

    def commit(self, prediction):
        """Commit a (possibly modified) prediction: :math:`\\Lambda=\\Sigma^{-1}`, :math:`\\zeta=\\Lambda\\mu`."""
        c = cholesky(prediction.cov, "predicted covariance", owner=self.label)
        Lam, _ = potrs(c, self._eye, 1)
        self.zeta = Lam.dot(prediction.mean)
        self.Lambda = Lam
        self._moments = (prediction.mean, prediction.cov)
        self._chol = None
        self.version += 1
        self.step += 1

    def commit_information(self, zeta, Lam):
        """Commit a prediction given directly in information form (conservative schemes)."""
        self.set_information(zeta, Lam)
        self.step += 1

    def predicted(self, zeta, Lam, controls=None):
        """``(zeta, Lambda)`` of the joint ``(zeta, Lam)`` predicted one step, in new arrays.

        The arithmetic of :meth:`set_information` followed by :meth:`predict`: the same
        :meth:`propagate`, then :math:`\\Lambda=\\Sigma^{-1}` by Cholesky and :math:`\\zeta=\\Lambda\\mu` as in
        :meth:`commit`, so the result is the same to the bit. Nothing is committed (the filter's
        step does not change, and its state is not to be read after this call): for a filter used
        only to predict, the channel filter of a link (:meth:`~.agent.Link.predict_common`), without
        the commit's bookkeeping and without the copies its callers needed when the result was the
        filter's own arrays.
        """
        if not self._nonlinear:
            # propagate's linear branches inlined (the common variables of a link are targets): the
            # same calls on the same arrays, without the filter's state, its caches and the Prediction
            c = cholesky(Lam, "information", clean=1, owner=self.label)
            cov, _ = potrs(c, self._eye, 1)
            mu = cov.dot(zeta)
            noise = []
            if self._F_identity:   # random walk / static: F = I
                mean = mu          # (a new array: propagate's copy of it is not needed)
                self._add_controls(mean, controls, noise)
                pcov = cov + self._Q
            else:
                F = self._F_lin
                mean = F.dot(mu)
                self._add_controls(mean, controls, noise)
                pcov = F.dot(cov).dot(F.T)
                pcov += self._Q
            for s, N in noise:
                pcov[s, s] += N
        else:
            self.set_information(zeta, Lam)
            p = self.propagate(controls)
            mean, pcov = p.mean, p.cov
        c = cholesky(pcov, "predicted covariance", owner=self.label)
        L, _ = potrs(c, self._eye, 1)
        return L.dot(mean), L

    def predict(self, controls=None):
        """Predict one step and marginalize the past state (no conservative filtering)."""
        p = self.propagate(controls)
        self.commit(p)
        return p

    # -- measurement update --------------------------------------------------------
    def _linear_terms(self, model):
        """Embedded :math:`H^TR^{-1}H` (n x n) and :math:`H^TR^{-1}` (n x m) of a linear model."""
        n = self.scope.dim
        H = np.zeros((model.dim, n))
        for v, Hv in zip(model.variables, model.H_blocks):
            if v not in self.scope:
                raise UnknownVariableError(v, "%s scope (measurement %s)" % (self.label, model.name))
            H[:, self.scope.slice(v)] = Hv
        B = H.T @ model.R_inv
        return symmetrize(B @ H), B

    def nis(self, measurement):
        """Normalized innovation squared of a linear measurement against the current estimate.

        .. math:: \\nu = z - H\\hat x,\\qquad S = H P H^T + R,\\qquad
                  \\epsilon_\\nu = \\nu^T S^{-1} \\nu \\sim \\chi^2_{\\dim z}

        (Bar-Shalom, Li & Kirubarajan 2001, 5.4.2; docs/theory.md §10). None for a nonlinear
        model (not gated).
        """
        m = measurement.model
        if not m.linear:
            return None
        idx = self._nis_index.get(m)
        if idx is None:
            idx = self._nis_index[m] = self.scope.indices(m.variables)
            if len(self._nis_index) > PLAN_CACHE:
                self._nis_index.pop(next(iter(self._nis_index)))
        mu, cov = self.moments()
        H = m.H
        nu = measurement.value - H.dot(mu[idx])
        S = H.dot(cov[np.ix_(idx, idx)]).dot(H.T) + m.R
        return float(nu.dot(np.linalg.solve(S, nu)))

    def _plan(self, models):
        """Cached update plan of a tuple of measurement models (checked once per tuple).

        Linear models: summed :math:`H^TR^{-1}H` and stacked :math:`H^TR^{-1}`.
        Nonlinear models: their variables' slices, their rows in a stacked Jacobian,
        the block-diagonal whitening :math:`W` (:math:`W^TW = R^{-1}`) and the angle rows.
        """
        cache = self._meas_cache
        plan = cache.get(models)
        if plan is not None:
            cache.move_to_end(models)
            return plan
        lin = [i for i, m in enumerate(models) if m.linear]
        nl = [i for i, m in enumerate(models) if not m.linear]
        if lin:
            terms = [self._linear_terms(models[i]) for i in lin]
            dL = sum(a for a, _ in terms)
            B = np.hstack([b for _, b in terms])
        else:
            dL = B = None
        rows, angle_rows, Ws, row = [], [], [], 0
        for i in nl:
            m = models[i]
            sl = []
            for v in m.variables:
                if v not in self.scope:
                    raise UnknownVariableError(v, "%s scope (measurement %s)" % (self.label, m.name))
                sl.append(self.scope.slice(v))
            rows.append((i, m, sl, row))
            if not m.fills_rows:   # those wrap their own residuals
                angle_rows.extend(row + a for a in m.angle_indices)
            Ws.append(np.linalg.cholesky(m.R_inv).T)
            row += m.dim
        W = np.zeros((row, row))
        r0 = 0
        for Wi in Ws:
            W[r0:r0 + len(Wi), r0:r0 + len(Wi)] = Wi
            r0 += len(Wi)
        plan = (lin, dL, B, rows, row, W, np.array(angle_rows, dtype=int))
        cache[models] = plan
        if len(cache) > PLAN_CACHE:   # bounded: each new combination of models (or of R) is an entry
            cache.popitem(last=False)
        return plan

    def _nonlinear_terms(self, measurements, plan, mu):
        """Whitened stacked Jacobian and residual terms of the nonlinear measurements at ``mu``.

        Returns :math:`(\\sum H^TR^{-1}H,\\ \\sum H^TR^{-1}(r + H\\mu))` with the wrapped
        residual :math:`r = z - h(\\mu)` (Thrun et al., Table 3.6).
        """
        _, _, _, rows, M, W, angle_rows = plan
        H = np.zeros((M, self.scope.dim))
        r = np.empty(M)
        for i, m, sl, row in rows:
            if m.fills_rows:   # writes its Jacobian blocks and wrapped residual in place
                m.linearize_into(measurements[i].value, mu, sl, H, r, row)
                continue
            h, blocks = m.linearize([mu[s] for s in sl])
            d = m.dim
            for s, Hv in zip(sl, blocks):
                H[row:row + d, s] = Hv
            r[row:row + d] = measurements[i].value - h
        if len(angle_rows):
            r[angle_rows] = wrap_angle(r[angle_rows])
        Hw = W.dot(H)
        return Hw.T.dot(Hw), Hw.T.dot(W.dot(r + H.dot(mu)))

    def update(self, measurements, max_iterations=None, tolerance=None):
        """Add measurement factors; nonlinear models are linearized at the current mean.

        With ``max_iterations`` > 1 the nonlinear part is relinearized at the updated
        mean (iterated EKF, Gauss-Newton on the MAP cost) until the mean moves less
        than ``tolerance`` (largest absolute component), which removes most of the
        linearization error when the prior is wide. Defaults: :attr:`max_iterations`,
        :attr:`tolerance` of the filter.

        Every measurement is checked first (variables in scope, finite values, a
        defined Jacobian); if any fails, the state is unchanged and the error names it.
        """
        if not measurements:
            return
        try:
            models = tuple(m.model for m in measurements)
        except AttributeError:
            bad = next(m for m in measurements if not isinstance(m, Measurement))
            raise ModelError("%s: update() takes Measurement objects, got %r" % (self.label, bad))
        plan = self._plan(models)
        lin, dL_lin, B = plan[0], plan[1], plan[2]
        if lin:
            z = np.concatenate([measurements[i].value for i in lin]) if len(lin) > 1 else measurements[lin[0]].value
            L = self.Lambda + dL_lin
            Z = self.zeta + B.dot(z)
        else:
            L, Z = self.Lambda, self.zeta
        if plan[3]:
            iters = self.max_iterations if max_iterations is None else int(max_iterations)
            tol = self.tolerance if tolerance is None else float(tolerance)
            mu = self.mean()
            if self._point is not None:   # a fixed point: one linearization there (linearize_at)
                mu, iters = self._point_near(mu), 1
            for it in range(max(1, iters)):
                dL, dz = self._nonlinear_terms(measurements, plan, mu)
                L_it, Z_it = L + dL, Z + dz
                if it + 1 >= iters:
                    break
                c = cholesky(L_it, "information after the measurement update", owner=self.label)
                new_mu, _ = potrs(c, Z_it, 1)
                if np.abs(new_mu - mu).max() < tol:
                    break
                mu = new_mu
            L, Z = L_it, Z_it
        self.Lambda = L
        self.zeta = Z
        self._changed()
