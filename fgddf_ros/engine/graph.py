"""A robot's local factor graph, kept in dense information form.

Each robot's graph over its own scope :math:`\\chi^i` is collapsed into one
information vector and matrix: adding a factor adds its (scope-aligned) parameters,
and eliminating a node is a Schur complement. The filter runs the three steps of the
paper's Fig. 1 (a)-(c):

* **Prediction and marginalization of the past state.** Adding the prediction factor
  :math:`f(x_{k+1}, x_k)` and eliminating :math:`x_k` gives, in closed form
  (Eustice et al. 2006; theory notes 5.2),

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
import numpy as np

from .errors import ModelError, NotPositiveDefiniteError, UnknownVariableError
from .gaussian import InfoGaussian
from .linalg import as_vector, cholesky, eye, is_positive_definite, potrf, potrs, symmetrize
from .models import Dynamics, Measurement, Static, wrap_angle


class Prediction:
    """The moments of one prediction step, before they are committed.

    Attributes
    ----------
    mean_prior, cov_prior : ndarray
        :math:`\\mu_k, \\Sigma_k` (filtered, before prediction).
    F, Q : ndarray
        Block-diagonal transition Jacobian and process noise of the whole scope.
    mean, cov : ndarray
        :math:`\\mu_{k+1} = f(\\mu_k,u)`, :math:`\\Sigma_{k+1} = F\\Sigma_kF^T+Q` (exact for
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
    """

    def __init__(self, prior, dynamics, label="filter"):
        self.label = label
        self.scope = prior.scope
        n = self.scope.dim
        self.zeta = np.array(prior.zeta, dtype=float)
        self.Lambda = np.array(prior.Lambda, dtype=float)
        cholesky(self.Lambda, "%s: prior information" % label)
        self.step = 0
        self._models = []
        Q = np.zeros((n, n))
        F = np.eye(n)
        all_linear = True
        angle_idx = []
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
            all_linear &= m.linear
            angle_idx.extend(s.start + i for i in m.angle_indices)
            self._models.append((v, s, m))
        self.dynamics = {v: m for v, _, m in self._models}
        self._Q = Q
        self._F_lin = F
        self._F_lin_T = np.ascontiguousarray(F.T)
        self._eye = eye(n)
        self._all_linear = all_linear
        self._angle_idx = np.array(angle_idx, dtype=int)
        self._meas_cache = {}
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

        ``chol``, if given, is the lower Cholesky factor of ``Lam`` (from a positive
        definiteness check) and is reused by :meth:`moments`.
        """
        self.zeta = zeta
        self.Lambda = Lam
        self._changed()
        self._chol = chol

    def moments(self):
        """``(mean, cov)`` of the joint (cached until the state changes)."""
        if self._moments is None:
            c = self._chol
            if c is None:
                c, info = potrf(self.Lambda, lower=1, clean=0)
                if info != 0:
                    raise NotPositiveDefiniteError("%s: information" % self.label)
            cov, _ = potrs(c, self._eye, lower=1)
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

    # -- prediction ------------------------------------------------------------------
    def propagate(self, controls=None):
        """Compute the prediction to the next step without committing it.

        Parameters
        ----------
        controls : mapping Variable -> array_like, optional
            Control inputs of the variables that take one.
        """
        mu, cov = self.moments()
        if self._all_linear and not controls:
            F = self._F_lin
            mean = F.dot(mu)
            pcov = F.dot(cov).dot(self._F_lin_T)
            pcov += self._Q
            return Prediction(mu, cov, F, self._Q, mean, pcov)
        else:
            F = self._F_lin.copy()
            mean = mu.copy()
            for v, s, m in self._models:
                if m.static:
                    continue
                u = None
                if controls is not None and v in controls:
                    u = as_vector(controls[v], m.control_dim, "%s: control of %s" % (self.label, v.name))
                elif m.control_dim and not m.linear:
                    raise ModelError("%s: variable %r needs a control input" % (self.label, v.name))
                fx, Fv = m.propagate(mu[s], u)
                mean[s] = fx
                F[s, s] = Fv
        if controls:
            for v in controls:
                if v not in self.scope:
                    raise UnknownVariableError(v, "%s scope (control input)" % self.label)
        if len(self._angle_idx):
            mean[self._angle_idx] = wrap_angle(mean[self._angle_idx])
        pcov = F @ cov @ F.T
        pcov += self._Q
        return Prediction(mu, cov, F, self._Q, mean, pcov)

    def commit(self, prediction):
        """Commit a (possibly modified) prediction: :math:`\\Lambda=\\Sigma^{-1}`, :math:`\\zeta=\\Lambda\\mu`."""
        c, info = potrf(prediction.cov, lower=1, clean=0)
        if info != 0:
            raise NotPositiveDefiniteError("%s: predicted covariance" % self.label)
        Lam, _ = potrs(c, self._eye, lower=1)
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

    def predict(self, controls=None):
        """Predict one step and marginalize the past state (no conservative filtering)."""
        p = self.propagate(controls)
        self.commit(p)
        return p

    # -- measurement update --------------------------------------------------------
    def _linear_terms(self, model):
        """Cached embedded :math:`H^TR^{-1}H` (n x n) and :math:`H^TR^{-1}` (n x m) of a linear model."""
        t = self._meas_cache.get(model)
        if t is None:
            n = self.scope.dim
            H = np.zeros((model.dim, n))
            for v, Hv in zip(model.variables, model.H_blocks):
                if v not in self.scope:
                    raise UnknownVariableError(v, "%s scope (measurement %s)" % (self.label, model.name))
                H[:, self.scope.slice(v)] = Hv
            B = H.T @ model.R_inv
            t = (symmetrize(B @ H), B)
            self._meas_cache[model] = t
        return t

    def _linear_batch(self, models):
        """Cached sum of :math:`H^TR^{-1}H` and stacked :math:`H^TR^{-1}` for a tuple of linear models."""
        t = self._meas_cache.get(models)
        if t is None:
            terms = [self._linear_terms(m) for m in models]
            dL = sum(a for a, _ in terms)
            B = np.hstack([b for _, b in terms])
            t = (dL, B)
            self._meas_cache[models] = t
        return t

    def update(self, measurements):
        """Add measurement factors; all nonlinear models are linearized at the same mean.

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
        linear = [m for m in measurements if m.model.linear]
        nonlinear = [m for m in measurements if not m.model.linear] if len(linear) < len(models) else ()
        if linear:
            lm = models if not nonlinear else tuple(m.model for m in linear)
            dL, B = self._linear_batch(lm)
            z = np.concatenate([m.value for m in linear]) if len(linear) > 1 else linear[0].value
            dz = B.dot(z)
            dL = dL.copy() if nonlinear else dL
        else:
            dL = np.zeros_like(self.Lambda)
            dz = np.zeros_like(self.zeta)
        if nonlinear:
            mu = self.mean()
            for meas in nonlinear:
                model = meas.model
                sl = []
                for v in model.variables:
                    if v not in self.scope:
                        raise UnknownVariableError(v, "%s scope (measurement %s)" % (self.label, model.name))
                    sl.append(self.scope.slice(v))
                h, blocks = model.linearize([mu[s] for s in sl])
                H = np.zeros((model.dim, self.scope.dim))
                for s, Hv in zip(sl, blocks):
                    H[:, s] = Hv
                r = model.residual(meas.value, h)
                B = H.T @ model.R_inv
                dL += B @ H
                dz += B @ (r + H @ mu)
        self.Lambda = self.Lambda + dL
        self.zeta = self.zeta + dz
        self._changed()

    def add_factor(self, factor):
        """Add a factor (scope-aligned) to the graph, e.g. a fusion factor."""
        idx = self.scope.indices(factor.scope)
        Lam = self.Lambda.copy()
        Lam[np.ix_(idx, idx)] += factor.Lambda
        z = self.zeta.copy()
        z[idx] += factor.zeta
        if not is_positive_definite(Lam):
            raise NotPositiveDefiniteError("%s: information after adding a factor on (%s)"
                                           % (self.label, ", ".join(factor.scope.names)))
        self.set_information(z, Lam)


def static_dynamics(variables):
    """``{v: Static(v.dim)}`` for the given variables."""
    return {v: Static(v.dim) for v in variables}
