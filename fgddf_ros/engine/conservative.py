"""Conservative filtering for heterogeneous fusion in dynamic systems.

Filtering (eliminating the past state) couples variables that the heterogeneous
fusion rule needs conditionally independent given the common variables
(Dagan & Ahmed, IROS 2022; docs/theory.md §6.1): marginalizing a common dynamic
variable :math:`x_k` links every robot's local variables that depended on it, a
*hidden* dependency no single robot holds. Two remedies are offered, chosen by name:

``uniform`` (the paper's method)
    Approximate the exact filtered information :math:`\\Lambda` by a sparse
    :math:`\\Lambda_s` in which each link's common variables and the local variables
    are decoupled (block diagonal of the marginals), and deflate it by the smallest
    generalized eigenvalue

    .. math:: \\lambda = \\lambda_{\\min}(\\Lambda, \\Lambda_s),\\qquad
              \\Lambda_{cons} = \\lambda\\Lambda_s \\preceq \\Lambda,\\qquad
              \\zeta_{cons} = \\Lambda_{cons}\\mu

    The channel filters are deflated by the same :math:`\\lambda`.

``conditional`` (default; derived for this package, see ``docs/conservative.md``)
    Keep the exact marginal of the shared dynamic variables :math:`D` and inflate
    only the conditional of the other variables :math:`N` given them, by the part
    that every holder of :math:`D` shares: with :math:`N_k = K D_k + n`,
    :math:`D_k = G D_{k+1} + e`, :math:`e \\sim \\mathcal N(0, P_e)`,

    .. math:: K = \\Sigma_{ND}\\Sigma_{DD}^{-1},\\qquad
              P_e = \\Sigma_{DD} - \\Sigma_{DD}F_D^T(F_D\\Sigma_{DD}F_D^T+Q_D)^{-1}F_D\\Sigma_{DD}

    .. math:: \\Sigma_{NN,k+1} \\mathrel{+}= (m-1)\\,F_N K P_e K^T F_N^T

    where :math:`m` is the number of robots holding any variable of :math:`D`. Since a
    PSD matrix :math:`M` with :math:`m\\times m` blocks satisfies
    :math:`M \\preceq m\\,\\mathrm{blkdiag}(M_{ii})`, replacing the shared residual
    :math:`e` by independent copies of covariance :math:`mP_e` bounds the hidden
    dependency and restores conditional independence. The common marginal is
    untouched, so channel filters need no deflation. The reported
    :math:`\\lambda = \\lambda_{\\min}(\\Lambda_{cons}, \\Lambda)` is the deflation in the
    worst direction.

``none``
    Exact local filtering; over-confident after fusion (measured in the note).
"""
import numpy as np
from scipy.linalg import lapack

from .errors import InputError, NotPositiveDefiniteError
from .gaussian import sub
from .linalg import cholesky, eye, potrs, smallest_generalized_eigenvalue, spd_inverse


class ConservativeLayout:
    """Which parts of a robot's scope conservative filtering must treat.

    Parameters
    ----------
    scope : Scope
        The robot's scope.
    link_commons : sequence of Scope
        Common variables of each link (:math:`\\chi_C^{ij}`).
    shared_dynamic : sequence of Variable
        Dynamic (non-static) variables held by at least one other robot.
    multiplicity : int
        Number of robots (this one included) that hold any of ``shared_dynamic``.
    link_multiplicities : sequence of int, optional
        Per link (in the order of ``link_commons``): the robots that hold any of the link's
        dynamic common variables. With two or more links that have some, each link's term
        inflates the other links' shared variables given its own (:attr:`cross`); default 2.
    """

    def __init__(self, scope, link_commons, shared_dynamic, multiplicity, link_multiplicities=None):
        self.scope = scope
        shared = set(shared_dynamic)
        dvars = [v for v in scope if v in shared]
        self.D = scope.indices(dvars)
        self.D_block = scope.block(dvars) if dvars else self.D
        self.D_dim = len(self.D)
        self.N = np.setdiff1d(np.arange(scope.dim), self.D)
        self.multiplicity = int(multiplicity)
        # per link l with dynamic common variables D_l: (D_l, the other links' shared variables
        # D \ D_l, the robots holding D_l); only when two or more links have some
        mults = list(link_multiplicities) if link_multiplicities is not None else [2] * len(link_commons)
        per_link = []
        for c, m_l in zip(link_commons, mults):
            own = [v for v in scope if v in set(c) and v in shared]
            if own:
                per_link.append((scope.indices(own), np.setdiff1d(self.D, scope.indices(own)), int(m_l)))
        # with the index grids of the hot path: (D_l, O, m_l, D_l x D_l, D_l x O, O x O); a grid of two
        # contiguous blocks is a pair of slices (a view, where np.ix_ copies: the same entries)
        self.cross = [(d, o, m_l, _grid(d, d), _grid(d, o), _grid(o, o))
                      for d, o, m_l in per_link if len(o)] if len(per_link) > 1 else []
        # groups for the uniform (paper) scheme: merge overlapping common sets, rest local
        groups = []
        for c in link_commons:
            s = set(c)
            merged = [g for g in groups if g & s]
            for g in merged:
                groups.remove(g)
                s |= g
            groups.append(s)
        covered = set().union(*groups) if groups else set()
        local = [v for v in scope if v not in covered]
        blocks = [scope.indices([v for v in scope if v in g]) for g in groups]
        if local:
            blocks.append(scope.indices(local))
        self.groups = blocks


def _grid(rows, cols):
    """Index of the block ``rows x cols`` (index arrays): ``(slice, slice)`` when both are contiguous
    and ascending, else ``np.ix_(rows, cols)``. Both select the same entries; basic slicing saves the
    fancy-indexing copy per read and the scatter per ``+=`` in the hot path."""
    def block(ix):
        if len(ix) and np.array_equal(ix, np.arange(ix[0], ix[0] + len(ix))):
            return slice(int(ix[0]), int(ix[0]) + len(ix))
        return None
    r, c = block(rows), block(cols)
    if r is not None and c is not None:
        return r, c
    return np.ix_(rows, cols)


_gesv = lapack.dgesv


def _solve(A, B):
    """:math:`A^{-1}B` by LAPACK ``dgesv``: the routine ``np.linalg.solve`` calls (same pivoting, same
    result), without its ~25 us of Python overhead per call on these small blocks."""
    _, _, x, info = _gesv(A, B)
    if info:
        raise np.linalg.LinAlgError("Singular matrix")
    return x


class ConservativeScheme:
    """Interface: turn an exact :class:`~.graph.Prediction` into a conservative one."""

    name = "abstract"
    deflates_channel_filters = False

    def apply(self, prediction, layout):
        """Return ``(zeta, Lambda, lam)`` to commit, or ``None`` to commit ``prediction`` as is.

        ``lam`` is the deflation constant reported in the diagnostics.
        """
        raise NotImplementedError


class NoConservative(ConservativeScheme):
    """Exact local filtering; no deflation (:math:`\\lambda = 1`)."""

    name = "none"

    def apply(self, prediction, layout):
        return None


class UniformDeflation(ConservativeScheme):
    """The paper's deflation: :math:`\\Lambda_{cons}=\\lambda\\Lambda_s`, :math:`\\lambda=\\lambda_{\\min}(\\Lambda,\\Lambda_s)`."""

    name = "uniform"
    deflates_channel_filters = True

    @staticmethod
    def sparse_approximation(cov, groups):
        """:math:`\\Lambda_s`: block diagonal of the marginal informations of ``groups``."""
        n = cov.shape[0]
        Ls = np.zeros((n, n))
        for g in groups:
            ix = np.ix_(g, g)
            Ls[ix] = spd_inverse(cov[ix], "marginal covariance of a conservative-filtering group")
        return Ls

    @staticmethod
    def deflation_constant(Lam, Ls):
        """Smallest generalized eigenvalue of :math:`(\\Lambda, \\Lambda_s)` (``scipy.linalg.eigh``)."""
        return smallest_generalized_eigenvalue(Lam, Ls)

    def apply(self, prediction, layout):
        if len(layout.groups) < 2:
            return None
        cov = prediction.cov
        Lam = spd_inverse(cov, "predicted covariance")
        Ls = self.sparse_approximation(cov, layout.groups)
        lam = self.deflation_constant(Lam, Ls)
        if not 0.0 < lam <= 1.0 + 1e-9:
            raise InputError("uniform deflation: lambda=%r outside (0, 1]" % lam)
        lam = min(lam, 1.0)  # round-off above 1 only; lambda <= 1 holds exactly
        L_cons = lam * Ls
        return L_cons @ prediction.mean, L_cons, lam


class _LazyLambda:
    """A deflation constant evaluated on first use (``float(x)``)."""

    __slots__ = ("fn", "args", "value")

    def __init__(self, fn, args):
        self.fn = fn
        self.args = args
        self.value = None

    def __float__(self):
        if self.value is None:
            self.value = self.fn(*self.args)
            self.args = None
        return self.value


class ConditionalInflation(ConservativeScheme):
    """Inflate only the conditional of the non-shared states given the shared dynamic ones."""

    name = "conditional"

    def apply(self, prediction, layout):
        D = layout.D_block
        m = layout.multiplicity
        if layout.D_dim == 0 or len(layout.N) == 0 or m < 2:
            return None
        S0 = prediction.cov_prior
        F = prediction.F
        S_dd = sub(S0, D, D)
        c_dd = cholesky(S_dd, "covariance of the shared dynamic variables")
        Kt, _ = potrs(c_dd, S0[D] if D.__class__ is slice else S0.take(D, 0), 1)  # S_dd^-1 S_d*
        c_p = cholesky(sub(prediction.cov, D, D),   # F_D S_DD F_D^T + Q_D
                       "predicted covariance of the shared dynamic variables")
        F_d = sub(F, D, D)
        X = F_d.dot(S_dd)
        Y, _ = potrs(c_p, X, 1)
        Pm = (m - 1) * (S_dd - X.T.dot(Y))     # (m - 1) P_e, P_e the backward residual covariance
        W = F.dot(Kt.T)                       # rows N: F_N K, the load of e on N_{k+1}
        W[D] = 0.0                          # (F is block diagonal: D rows carry no inflation)
        cov = W.dot(Pm).dot(W.T)
        cov += prediction.cov
        for term in layout.cross:
            cov[term[5]] += self._cross_term(S0, F, prediction.cov, term)
        c = cholesky(cov, "inflated predicted covariance")
        Lam, _ = potrs(c, eye(cov.shape[0]), 1)
        # lambda is a diagnostic: computed on first read (Agent.lam), not in the hot path.
        # (ndarray.dot is used in this hot path: ~2x less call overhead than @ on small matrices)
        if layout.cross:
            return Lam.dot(prediction.mean), Lam, _LazyLambda(self._lambda_general, (Lam, prediction.cov))
        return Lam.dot(prediction.mean), Lam, _LazyLambda(self._lambda, (Lam, W, Pm))

    @staticmethod
    def _cross_term(S0, F, P_pred, term):
        """The inflation of the other links' shared variables :math:`O = D \\setminus D_l` given link
        :math:`l`'s own, :math:`D_l` (docs/conservative.md, "Two links: a term per link"):

        .. math:: (m_l - 1)\\,F_O K_l P_{e,l} K_l^T F_O^T,\\qquad K_l = \\Sigma_{O D_l}\\Sigma_{D_lD_l}^{-1}

        with :math:`P_{e,l}` the backward residual covariance of :math:`D_l` alone (as
        :math:`P_e` for the whole of :math:`D`). ``term`` is an entry of
        :attr:`ConservativeLayout.cross`. The blocks solved are principal blocks of positive
        definite matrices (the filtered and the predicted covariance), so they are too."""
        _, _, m_l, ll, lo, oo = term
        S_ll = S0[ll]
        Kt = _solve(S_ll, S0[lo])                   # Sigma_ll^-1 Sigma_lO = K_l^T
        X = F[ll].dot(S_ll)
        Pm = (m_l - 1) * (S_ll - X.T.dot(_solve(P_pred[ll], X)))   # (m_l - 1) P_e,l
        Wo = F[oo].dot(Kt.T)                         # F_O K_l
        return Wo.dot(Pm).dot(Wo.T)

    @staticmethod
    def _lambda_general(Lam_cons, P_pred):
        """:math:`\\lambda_{\\min}(\\Lambda_{cons}, \\Lambda)` by a generalized eigenvalue (several terms)."""
        return float(smallest_generalized_eigenvalue(Lam_cons, spd_inverse(P_pred, "predicted covariance")))

    @staticmethod
    def _lambda(Lam_cons, W, Pm):
        """:math:`\\lambda_{\\min}(\\Lambda_{cons}, \\Lambda) = 1 - s_{\\max}`, with :math:`s` the eigenvalues of
        :math:`(m-1)P_e W^T\\Lambda_{cons}W` (``W`` zero on the rows of D).

        With :math:`\\Sigma_{cons} = \\Sigma + UU^T`, :math:`U^T\\Lambda_{cons}U = T(I+T)^{-1}` for
        :math:`T = U^T\\Sigma^{-1}U`, and the generalized eigenvalues of
        :math:`(\\Lambda_{cons}, \\Lambda)` below 1 are :math:`1/(1+t) = 1 - t/(1+t)`.
        """
        M = W.T.dot(Lam_cons).dot(W)     # (ndarray.dot: the same dgemm as @, less call overhead)
        try:            # P_e > 0: symmetric form Le^T M Le, LAPACK dsyev
            Le = cholesky(Pm, "backward residual covariance", clean=1)
            w, _, _ = lapack.dsyev(Le.T.dot(M).dot(Le), compute_v=0)
            s = w[-1]
        except NotPositiveDefiniteError:   # P_e only semi-definite: eigenvalues of the (similar) product
            s = np.linalg.eigvals(Pm @ M).real.max()
        return float(1.0 - s)


SCHEMES = {s.name: s for s in (NoConservative, UniformDeflation, ConditionalInflation)}


def make_scheme(name):
    """The conservative-filtering scheme called ``name`` (``none``, ``uniform``, ``conditional``)."""
    if isinstance(name, ConservativeScheme):
        return name
    try:
        return SCHEMES[name]()
    except KeyError:
        raise InputError("unknown conservative filtering scheme %r (known: %s)"
                         % (name, ", ".join(sorted(SCHEMES))))
