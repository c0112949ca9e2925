"""Error statistics: RMSE, NEES and its chi-square acceptance bounds.

NEES of run :math:`i` at step :math:`k` is
:math:`\\epsilon_k^i = \\tilde x^T P^{-1} \\tilde x \\sim \\chi^2_n`; the N-run average
satisfies :math:`N\\bar\\epsilon_k \\sim \\chi^2_{Nn}`, so the two-sided
:math:`(1-\\alpha)` interval is

.. math:: r_{1,2} = F^{-1}_{\\chi^2_{Nn}}(\\alpha/2,\\ 1-\\alpha/2) / N

(Bar-Shalom, Li & Kirubarajan 2001, 5.4; docs/theory.md §10).
"""
import numpy as np
from scipy.stats import chi2


def nees(err, cov):
    """:math:`\\tilde x^T P^{-1}\\tilde x` for stacked errors ``(..., n)`` and covariances ``(..., n, n)``."""
    err = np.asarray(err, dtype=float)
    cov = np.asarray(cov, dtype=float)
    sol = np.linalg.solve(cov, err[..., None])[..., 0]
    return np.einsum("...i,...i->...", err, sol)


def nees_bounds(runs, dim, alpha=0.05):
    """Two-sided acceptance interval ``(r1, r2)`` of the ``runs``-averaged NEES of dimension ``dim``."""
    lo, hi = chi2.ppf([alpha / 2.0, 1.0 - alpha / 2.0], runs * dim)
    return float(lo / runs), float(hi / runs)


def consistency(avg_nees, runs, dim, alpha=0.05):
    """Fractions of steps with averaged NEES inside ``[r1, r2]`` and below ``r2``."""
    r1, r2 = nees_bounds(runs, dim, alpha)
    a = np.asarray(avg_nees)
    return float(np.mean((a >= r1) & (a <= r2))), float(np.mean(a <= r2))


def rmse(sq_err):
    """Root of the mean of squared errors."""
    return float(np.sqrt(np.mean(sq_err)))


def worst_direction(cov_robot, cov_central):
    """Largest generalized eigenvalue of a robot's information against the centralized one.

    .. math:: \\rho = \\lambda_{\\max}\\big(\\Sigma_i^{-1}, (\\Sigma^{cen}_{\\chi^i})^{-1}\\big)
              = \\max_{x\\ne0}\\frac{x^T\\Sigma_i^{-1}x}{x^T(\\Sigma^{cen}_{\\chi^i})^{-1}x}

    with :math:`\\Sigma^{cen}_{\\chi^i}` the centralized filter's marginal over the robot's variables
    :math:`\\chi^i`. Above 1 the robot claims more information in some direction than the optimal
    filter has (docs/conservative.md). Computed as :math:`\\lambda_{\\max}(C^{-1}\\Sigma^{cen}C^{-T})`
    with :math:`\\Sigma_i = CC^T` (equal to the pencil's largest eigenvalue).
    """
    C = np.linalg.cholesky(cov_robot)
    X = np.linalg.solve(C, np.linalg.solve(C, cov_central).T)
    return float(np.linalg.eigvalsh(0.5 * (X + X.T)).max())
