"""Gaussians in information (canonical) form over a scope of variables.

A factor :math:`f(\\chi) \\propto \\exp(-\\tfrac12 \\chi^T \\Lambda \\chi + \\zeta^T \\chi)`
is stored as its information vector :math:`\\zeta` and matrix :math:`\\Lambda`
(GTSAM's HessianFactor with :math:`G=\\Lambda`, :math:`g=\\zeta`). A single factor may
be rank deficient (a measurement factor) or even indefinite (a channel-filter
difference); the product of all factors of a graph must be positive definite, and
operations that need an inverse check it and raise
:class:`~fgddf_ros.engine.errors.NotPositiveDefiniteError`.

The low-level functions (:func:`schur_marginal`) work on raw arrays and index blocks
and are what the filters call in their hot path; :class:`InfoGaussian` wraps them
with scope alignment for everything else. Operations return new objects.
"""
import numpy as np

from .errors import InputError, UnknownVariableError
from .linalg import (as_symmetric, as_vector, chol_solve, cholesky, eye, potrs, spd_inverse, trtrs,
                     symmetrize, symmetrize_inplace)
from .variables import Scope, as_scope


def sub(M, rows, cols):
    """Block of ``M`` for row/column blocks given as slices or integer index arrays."""
    if rows.__class__ is slice:
        if cols.__class__ is slice:
            return M[rows, cols]
        return M[rows].take(cols, 1)
    if cols.__class__ is slice:
        return M.take(rows, 0)[:, cols]
    return M.take(rows, 0).take(cols, 1)


def is_empty(block):
    """True for an empty slice or index array."""
    if block.__class__ is slice:
        return block.stop <= block.start
    return len(block) == 0


def schur_marginal(zeta, Lam, keep, drop, what="marginal"):
    """Marginalize the ``drop`` block out of :math:`\\mathcal N^{-1}(\\zeta, \\Lambda)`.

    .. math::
        \\bar\\Lambda_K = \\Lambda_{KK} - \\Lambda_{KD}\\Lambda_{DD}^{-1}\\Lambda_{DK},\\qquad
        \\bar\\zeta_K = \\zeta_K - \\Lambda_{KD}\\Lambda_{DD}^{-1}\\zeta_D

    (docs/theory.md §2, eq. A2). :math:`\\Lambda_{DD}` is factorized by Cholesky; the
    result is symmetrized.

    Parameters
    ----------
    zeta, Lam : ndarray
        Information vector and matrix of the joint.
    keep, drop : slice or ndarray
        Index blocks of the kept (K) and eliminated (D) states.
    what : str
        Name used in the error if :math:`\\Lambda_{DD}` is not positive definite.
    """
    L_kk = sub(Lam, keep, keep)
    z_k = zeta[keep]
    if is_empty(drop):
        return z_k.copy(), L_kk.copy()
    L_kd = sub(Lam, keep, drop)
    c = cholesky(sub(Lam, drop, drop), what)
    # X = Lambda_DD^{-1} [Lambda_DK, zeta_D]
    nk = L_kk.shape[0]
    rhs = np.empty((c.shape[0], nk + 1))
    rhs[:, :nk] = L_kd.T
    rhs[:, nk] = zeta[drop]
    X, _ = potrs(c, rhs, 1)
    P = L_kd.dot(X)                     # [Lambda_KD Lambda_DD^-1 Lambda_DK, Lambda_KD Lambda_DD^-1 zeta_D]
    L_bar = L_kk - P[:, :nk]
    z_bar = z_k - P[:, nk]
    return z_bar, symmetrize_inplace(L_bar)


def trailing_marginal(zeta, chol, start):
    """Marginal over the trailing block ``[start:]`` from the Cholesky factor of the joint.

    With :math:`\\Lambda = LL^T` ordered :math:`[R; K]` and :math:`Ly = \\zeta`,

    .. math:: \\bar\\Lambda_K = L_{KK}L_{KK}^T,\\qquad \\bar\\zeta_K = L_{KK}\\,y_K

    which equals the Schur complement (A2): the trailing block of a Cholesky factor
    factorizes the Schur complement of the leading block. ``chol`` is the lower factor
    with zeros above the diagonal (:meth:`~.graph.InformationFilter.cholesky`).
    """
    Lkk = chol[start:, start:]
    y, _ = trtrs(chol, zeta, 1)
    return Lkk.dot(y[start:]), Lkk.dot(Lkk.T)


class InfoGaussian:
    """A Gaussian (or Gaussian factor) :math:`\\mathcal N^{-1}(\\zeta, \\Lambda)` over a scope.

    Parameters
    ----------
    scope : Scope or sequence of Variable
        Variables, in the order of the stacked vector.
    zeta : array_like, shape (n,)
        Information vector :math:`\\zeta = \\Sigma^{-1}\\mu`.
    Lambda : array_like, shape (n, n)
        Information matrix :math:`\\Lambda = \\Sigma^{-1}`; symmetric, checked.
    check : bool
        Validate shapes, finiteness and symmetry (default). Internal callers that
        built the arrays themselves pass ``False``.
    """

    __slots__ = ("scope", "zeta", "Lambda")

    def __init__(self, scope, zeta, Lambda, check=True):
        scope = as_scope(scope)
        if check:
            name = "information of (%s)" % ", ".join(scope.names)
            zeta = as_vector(zeta, scope.dim, "information vector of (%s)" % ", ".join(scope.names))
            Lambda = as_symmetric(Lambda, scope.dim, name)
        self.scope = scope
        self.zeta = zeta
        self.Lambda = Lambda

    # -- construction ---------------------------------------------------------
    @classmethod
    def from_moments(cls, scope, mean, cov):
        """From mean and covariance: :math:`\\Lambda=\\Sigma^{-1}`, :math:`\\zeta=\\Lambda\\mu`."""
        scope = as_scope(scope)
        label = ", ".join(scope.names)
        mean = as_vector(mean, scope.dim, "mean of (%s)" % label)
        cov = as_symmetric(cov, scope.dim, "covariance of (%s)" % label)
        Lam = spd_inverse(cov, "covariance of (%s)" % label)
        return cls(scope, Lam @ mean, Lam, check=False)

    @classmethod
    def zeros(cls, scope):
        """The uninformative factor over ``scope`` (identity of the product)."""
        scope = as_scope(scope)
        return cls(scope, np.zeros(scope.dim), np.zeros((scope.dim, scope.dim)), check=False)

    def __repr__(self):
        return "InfoGaussian(%r)" % (self.scope,)

    # -- alignment --------------------------------------------------------------
    def aligned(self, scope):
        """This factor expressed over ``scope`` (reordered, zero-padded).

        Raises :class:`UnknownVariableError` if a variable of this factor is not in
        ``scope``.
        """
        scope = as_scope(scope)
        if scope == self.scope:
            return self
        scope.require(self.scope, "target scope %r" % (scope,))
        idx = scope.indices(self.scope)
        z = np.zeros(scope.dim)
        L = np.zeros((scope.dim, scope.dim))
        z[idx] = self.zeta
        L[np.ix_(idx, idx)] = self.Lambda
        return InfoGaussian(scope, z, L, check=False)

    def reordered(self, scope):
        """The same variables in another order (``scope`` must hold exactly them)."""
        scope = as_scope(scope)
        if set(scope) != set(self.scope):
            raise InputError("reorder: scopes %r and %r differ" % (scope, self.scope))
        idx = self.scope.indices(scope)
        return InfoGaussian(scope, self.zeta[idx], self.Lambda[np.ix_(idx, idx)], check=False)

    # -- product, division --------------------------------------------------------
    def product(self, other):
        """:math:`\\mathcal N^{-1}(\\zeta_1+\\zeta_2, \\Lambda_1+\\Lambda_2)` over the union scope (A1)."""
        scope = self.scope.union(other.scope)
        a = self.aligned(scope)
        b = other.aligned(scope)
        return InfoGaussian(scope, a.zeta + b.zeta, a.Lambda + b.Lambda, check=False)

    def divide(self, other):
        """:math:`\\mathcal N^{-1}(\\zeta_1-\\zeta_2, \\Lambda_1-\\Lambda_2)` (A1); ``other``'s scope
        must be contained in this one."""
        self.scope.require(other.scope, "dividend scope %r" % (self.scope,))
        b = other.aligned(self.scope)
        return InfoGaussian(self.scope, self.zeta - b.zeta, self.Lambda - b.Lambda, check=False)

    __mul__ = product
    __truediv__ = divide

    def scaled(self, c):
        """:math:`\\mathcal N^{-1}(c\\,\\zeta, c\\,\\Lambda)`, e.g. deflation by :math:`\\lambda`."""
        return InfoGaussian(self.scope, c * self.zeta, c * self.Lambda, check=False)

    # -- marginal, conditional, moments ------------------------------------------
    def marginal(self, keep):
        """Marginal over ``keep`` (Schur complement, eq. A2), in ``keep``'s order."""
        keep = as_scope(keep)
        self.scope.require(keep, "scope %r" % (self.scope,))
        drop = self.scope.difference(keep)
        z, L = schur_marginal(self.zeta, self.Lambda, self.scope.indices(keep),
                              self.scope.indices(drop),
                              "information of (%s) to eliminate" % ", ".join(drop.names))
        return InfoGaussian(keep, z, L, check=False)

    def conditional(self, given):
        """The conditional :math:`p(\\chi_L \\mid \\chi_C)` as a factor over ``(C, L)`` (eq. A3).

        .. math::
            \\Lambda_{L|C} = \\begin{bmatrix}\\Lambda_{CL}\\Lambda_{LL}^{-1}\\Lambda_{LC} & \\Lambda_{CL}\\\\
            \\Lambda_{LC} & \\Lambda_{LL}\\end{bmatrix},\\quad
            \\zeta_{L|C} = \\begin{bmatrix}\\Lambda_{CL}\\Lambda_{LL}^{-1}\\zeta_L\\\\ \\zeta_L\\end{bmatrix}

        The product of this factor with :meth:`marginal` over ``given`` is the joint.
        The result's scope is ``given`` followed by the remaining variables.
        """
        given = as_scope(given)
        self.scope.require(given, "scope %r" % (self.scope,))
        rest = self.scope.difference(given)
        scope = given.union(rest)
        ic, il = self.scope.indices(given), self.scope.indices(rest)
        L_ll = self.Lambda[np.ix_(il, il)]
        L_lc = self.Lambda[np.ix_(il, ic)]
        z_l = self.zeta[il]
        c = cholesky(L_ll, "information of (%s)" % ", ".join(rest.names))
        X = chol_solve(c, np.column_stack([L_lc, z_l]))
        nc = given.dim
        L = np.empty((scope.dim, scope.dim))
        L[:nc, :nc] = symmetrize(L_lc.T @ X[:, :nc])
        L[:nc, nc:] = L_lc.T
        L[nc:, :nc] = L_lc
        L[nc:, nc:] = L_ll
        z = np.concatenate([L_lc.T @ X[:, nc], z_l])
        return InfoGaussian(scope, z, L, check=False)

    def moments(self):
        """``(mean, covariance)``: :math:`\\Sigma=\\Lambda^{-1}`, :math:`\\mu=\\Sigma\\zeta`."""
        c = cholesky(self.Lambda, "information of (%s)" % ", ".join(self.scope.names))
        cov = symmetrize(chol_solve(c, eye(self.scope.dim)))
        return cov @ self.zeta, cov

    def mean(self):
        """:math:`\\mu = \\Lambda^{-1}\\zeta`."""
        c = cholesky(self.Lambda, "information of (%s)" % ", ".join(self.scope.names))
        return chol_solve(c, self.zeta)

    def covariance(self):
        """:math:`\\Sigma = \\Lambda^{-1}`."""
        return self.moments()[1]

    def block(self, v):
        """``(zeta_v, Lambda_vv)`` of one variable (a view, not a marginal)."""
        s = self.scope.slice(v)
        return self.zeta[s], self.Lambda[s, s]

    def allclose(self, other, atol=1e-9, rtol=1e-9):
        """Equal scope (as sets) and parameters within tolerance."""
        if set(self.scope) != set(other.scope):
            return False
        o = other.reordered(self.scope)
        return (np.allclose(self.zeta, o.zeta, atol=atol, rtol=rtol)
                and np.allclose(self.Lambda, o.Lambda, atol=atol, rtol=rtol))


def product_of(factors, scope=None):
    """Product of several factors over ``scope`` (default: union of their scopes)."""
    factors = list(factors)
    if scope is None:
        scope = Scope()
        for f in factors:
            scope = scope.union(f.scope)
    scope = as_scope(scope)
    z = np.zeros(scope.dim)
    L = np.zeros((scope.dim, scope.dim))
    for f in factors:
        try:
            idx = scope.indices(f.scope)
        except UnknownVariableError:
            raise UnknownVariableError(next(v for v in f.scope if v not in scope), repr(scope))
        z[idx] += f.zeta
        L[np.ix_(idx, idx)] += f.Lambda
    return InfoGaussian(scope, z, L, check=False)
