"""Small dense linear-algebra helpers: validation and Cholesky-based solves.

The hot path calls LAPACK (``dpotrf``/``dpotrs``) directly: for the 4-20 state
matrices of a robot these calls cost 1-3 microseconds, several times less than the
``numpy.linalg`` wrappers. Nothing here repairs a bad matrix: a failed Cholesky is a
:class:`~fgddf_ros.engine.errors.NotPositiveDefiniteError` naming the matrix.
"""
import inspect

import numpy as np
import scipy.linalg
from scipy.linalg import lapack

from .errors import NonFiniteError, NotPositiveDefiniteError, NotSymmetricError, ShapeError

#: Relative tolerance of the symmetry check, scaled by the matrix's largest entry.
SYMMETRY_RTOL = 1e-9
#: Relative tolerance of the positive-semi-definiteness check, scaled by the largest eigenvalue.
PSD_RTOL = 1e-12

try:   # scipy's work-size query helper (smallest_generalized_eigenvalue)
    from scipy.linalg.lapack import _compute_lwork
except ImportError:  # pragma: no cover - a scipy without it: eigh is called
    _compute_lwork = None
#: whether ``scipy.linalg.eigh`` takes ``subset_by_index`` (scipy >= 1.5)
_EIGH_SUBSET = "subset_by_index" in inspect.signature(scipy.linalg.eigh).parameters

#: raw LAPACK routines for the hot path (lower triangle; callers check ``info``). The engine calls
#: them positionally, ``potrs(c, b, 1)``: keyword parsing costs f2py ~0.3 us per call (same routine)
potrf = lapack.dpotrf
potrs = lapack.dpotrs
trtrs = lapack.dtrtrs

_EYE = {}


def generalized_eigh(A, B, vectors=False):
    """Eigenpairs of the symmetric-definite pencil :math:`A z = \\mu B z`, :math:`Z^T B Z = I`.

    LAPACK ``dsygv`` (ascending :math:`\\mu`). The scipy wrapper changed its outputs between
    the two supported stacks: scipy 1.3 (ROS Noetic) returns ``(a, w, info)``, scipy >= 1.5
    ``(w, v, info)``; the eigenvalue array is told apart by its shape. Returns ``(w, Z, info)``
    with ``Z`` None unless ``vectors``; ``info != 0`` means ``B`` is not positive definite
    (the caller raises naming the matrix).
    """
    r0, r1, info = lapack.dsygv(A, B, jobz="V" if vectors else "N")
    w, Z = (r0, r1) if r0.ndim == 1 else (r1, r0)
    return w, (Z if vectors else None), info


_SYGVX_LWORK = {}


def _sygvx_lwork(n):
    """The work size ``scipy.linalg.eigh`` queries for ``dsygvx`` of order ``n`` (cached per ``n``)."""
    lw = _SYGVX_LWORK.get(n)
    if lw is None:
        query, = lapack.get_lapack_funcs(("sygvx_lwork",), (np.zeros((1, 1)),))   # as eigh gets it
        lw = _SYGVX_LWORK[n] = _compute_lwork(query, n, uplo="L")
    return lw


def smallest_generalized_eigenvalue(A, B):
    """:math:`\\mu_{\\min}` of :math:`A z = \\mu B z` (``B`` positive definite).

    ``scipy.linalg.eigh`` selects a subset with ``subset_by_index`` from scipy 1.5 and with
    ``eigvals`` before (scipy 1.3 on ROS Noetic); both call LAPACK ``dsygvx`` for one value.
    From scipy 1.5 on, ``dsygvx`` is called here directly with the arguments ``eigh`` passes
    (lower triangle, ``range='I'``, ``il = iu = 1``, its queried work size), so the value is
    the same to the bit, without ``eigh``'s argument handling (~60 us per call).
    """
    if _EIGH_SUBSET and _compute_lwork is not None:
        w, _, _, _, info = lapack.dsygvx(A, B, itype=1, jobz="N", range="I", uplo="L", il=1, iu=1,
                                         lwork=_sygvx_lwork(A.shape[0]))
        if info:
            raise np.linalg.LinAlgError("dsygvx failed (info %d): B not positive definite or no convergence" % info)
        return float(w[0])
    if _EIGH_SUBSET:  # pragma: no cover - no _compute_lwork
        w = scipy.linalg.eigh(A, B, eigvals_only=True, check_finite=False, subset_by_index=[0, 0])
    else:  # pragma: no cover - scipy < 1.5
        w = scipy.linalg.eigh(A, B, eigvals_only=True, check_finite=False, eigvals=(0, 0))
    return float(w[0])


def eye(n):
    """A cached, read-only identity of size ``n``."""
    e = _EYE.get(n)
    if e is None:
        e = np.eye(n)
        e.setflags(write=False)
        _EYE[n] = e
    return e


def as_vector(x, n, what):
    """``x`` as a finite float vector of length ``n``; raises naming ``what``."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 0 and n == 1:
        a = a.reshape(1)
    if a.shape != (n,):
        raise ShapeError(what, (n,), a.shape)
    if not np.isfinite(a).all():
        raise NonFiniteError(what)
    return a


def as_matrix(A, shape, what):
    """``A`` as a finite float matrix of the given shape."""
    a = np.asarray(A, dtype=float)
    if a.ndim == 0 and shape == (1, 1):
        a = a.reshape(1, 1)
    if a.shape != tuple(shape):
        raise ShapeError(what, shape, a.shape)
    if not np.isfinite(a).all():
        raise NonFiniteError(what)
    return a


def asymmetry(A):
    """:math:`\\max|A - A^T|` (0 for an empty matrix)."""
    return float(np.abs(A - A.T).max()) if A.size else 0.0


def is_symmetric(A):
    """Symmetric up to round-off: :math:`\\max|A-A^T| \\le` SYMMETRY_RTOL :math:`\\max(1, \\max|A|)`."""
    return A.size == 0 or np.abs(A - A.T).max() <= SYMMETRY_RTOL * max(1.0, np.abs(A).max())


def is_psd_spectrum(w):
    """Eigenvalues ``w`` of a positive *semi*-definite matrix up to round-off:
    :math:`\\min w \\ge -` PSD_RTOL :math:`\\max(1, \\max|w|)`."""
    return len(w) == 0 or float(np.min(w)) >= -PSD_RTOL * max(1.0, float(np.abs(w).max()))


def check_symmetric(A, what):
    """Raise :class:`NotSymmetricError` if ``A`` is not symmetric up to round-off."""
    if not is_symmetric(A):
        raise NotSymmetricError(what, asymmetry(A))


def as_symmetric(A, n, what):
    """A finite, symmetric ``n x n`` float matrix (validated, not repaired)."""
    a = as_matrix(A, (n, n), what)
    check_symmetric(a, what)
    return a


def symmetrize(A):
    """:math:`(A + A^T)/2`, used after Schur complements to remove round-off."""
    return 0.5 * (A + A.T)


def symmetrize_inplace(A):
    """:math:`A \\leftarrow (A + A^T)/2` in place (numpy buffers the overlapping transpose)."""
    A += A.T
    A *= 0.5
    return A


def cholesky(A, what, clean=0, owner=None):
    """Lower Cholesky factor :math:`C`, :math:`A = CC^T` (LAPACK ``dpotrf``).

    The one wrapper of the hot path: :class:`NotPositiveDefiniteError` naming ``what`` (after
    ``owner: `` if given; formatted only on failure) if the factorization fails. ``clean=0``
    leaves garbage above the diagonal (``dpotrs`` and ``dtrtrs`` ignore it); ``clean=1``
    zeroes it (a factor that is cached or multiplied).
    """
    if not A.shape[0]:
        return A
    c, info = potrf(A, 1, clean)   # (a, lower, clean): positional, the cheapest call
    if info:
        raise NotPositiveDefiniteError(what if owner is None else "%s: %s" % (owner, what))
    return c


def is_positive_definite(A):
    """True if a Cholesky factorization of ``A`` succeeds."""
    if A.shape[0] == 0:
        return True
    _, info = lapack.dpotrf(A, lower=1, clean=0)
    return info == 0


def chol_solve(c, B):
    """Solve :math:`A X = B` given the lower Cholesky factor ``c`` of ``A``."""
    if c.shape[0] == 0:
        return np.zeros_like(B)
    x, info = potrs(c, B, 1)
    if info != 0:  # pragma: no cover - only on malformed arguments
        raise ValueError("dpotrs failed with info=%d" % info)
    return x


def spd_inverse(A, what):
    """Inverse of a symmetric positive-definite matrix via Cholesky."""
    n = A.shape[0]
    if n == 0:
        return A.copy()
    c = cholesky(A, what)
    return symmetrize(chol_solve(c, eye(n)))


def check_spd(A, n, what):
    """Validate a covariance-like matrix: shape, finite, symmetric, positive definite."""
    a = as_symmetric(A, n, what)
    cholesky(a, what)
    return a


def check_psd(A, n, what):
    """Validate a symmetric positive *semi*-definite matrix (e.g. a zero process noise)."""
    a = as_symmetric(A, n, what)
    if n and not is_psd_spectrum(np.linalg.eigvalsh(a)):
        raise NotPositiveDefiniteError(what + " (not positive semi-definite)")
    return a
