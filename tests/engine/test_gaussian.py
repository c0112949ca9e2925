"""Information-form Gaussian: marginal, conditional, product/division, against covariance algebra."""
import numpy as np
import pytest

from fgddf_ros.engine import (InfoGaussian, NonFiniteError, NotPositiveDefiniteError,
                              NotSymmetricError, Scope, ShapeError, UnknownVariableError, Variable)
from fgddf_ros.engine.errors import DuplicateVariableError
from fgddf_ros.engine.variables import Key

from conftest import random_spd

A, B, C, D = Variable("A", 2, "target"), Variable("B", 3, "bias"), Variable("C", 1), Variable("D", 2)


def joint(rng):
    scope = Scope([A, B, C, D])
    S = random_spd(rng, scope.dim, cond=50)
    mu = rng.standard_normal(scope.dim)
    return scope, mu, S


def test_moments_round_trip(rng):
    scope, mu, S = joint(rng)
    g = InfoGaussian.from_moments(scope, mu, S)
    np.testing.assert_allclose(g.Lambda, np.linalg.inv(S), rtol=1e-10, atol=1e-12)
    m2, S2 = g.moments()
    np.testing.assert_allclose(m2, mu, atol=1e-10)
    np.testing.assert_allclose(S2, S, atol=1e-10)


@pytest.mark.parametrize("keep", [[A], [B, D], [D, A], [C, B, A]])
def test_marginal_equals_covariance_slicing(rng, keep):
    scope, mu, S = joint(rng)
    g = InfoGaussian.from_moments(scope, mu, S)
    m = g.marginal(keep)
    idx = scope.indices(keep)
    mean, cov = m.moments()
    np.testing.assert_allclose(cov, S[np.ix_(idx, idx)], atol=1e-10)
    np.testing.assert_allclose(mean, mu[idx], atol=1e-10)
    assert m.scope.variables == tuple(keep)


def test_conditional_matches_covariance_formulas(rng):
    scope, mu, S = joint(rng)
    g = InfoGaussian.from_moments(scope, mu, S)
    given = [B]
    cond = g.conditional(given)
    ic = scope.indices(given)
    il = scope.indices([A, C, D])
    # oracle: Sigma_{L|C} = S_LL - S_LC S_CC^-1 S_CL; mean map mu_L + S_LC S_CC^-1 (x_C - mu_C)
    S_cond = S[np.ix_(il, il)] - S[np.ix_(il, ic)] @ np.linalg.solve(S[np.ix_(ic, ic)], S[np.ix_(ic, il)])
    nc = B.dim
    np.testing.assert_allclose(np.linalg.inv(cond.Lambda[nc:, nc:]), S_cond, atol=1e-9)
    x_c = rng.standard_normal(nc)
    # conditional mean from the factor: Lambda_LL^-1 (zeta_L - Lambda_LC x_C)
    m_fac = np.linalg.solve(cond.Lambda[nc:, nc:], cond.zeta[nc:] - cond.Lambda[nc:, :nc] @ x_c)
    m_ora = mu[il] + S[np.ix_(il, ic)] @ np.linalg.solve(S[np.ix_(ic, ic)], x_c - mu[ic])
    np.testing.assert_allclose(m_fac, m_ora, atol=1e-9)
    # marginal times conditional is the joint
    back = g.marginal(given).product(cond)
    assert back.allclose(g, atol=1e-9)


def test_product_division_round_trip(rng):
    scope, mu, S = joint(rng)
    g = InfoGaussian.from_moments(scope, mu, S)
    f = InfoGaussian(Scope([D, A]), rng.standard_normal(4), random_spd(rng, 4))
    p = g.product(f)
    assert p.scope == scope
    assert p.divide(f).allclose(g, atol=1e-12)
    # product over a union scope keeps both factors' parameters
    h = InfoGaussian(Scope([Variable("E", 1)]), [0.5], [[2.0]])
    u = g.product(h)
    assert u.scope.names == ("A", "B", "C", "D", "E")
    assert u.marginal([A, B, C, D]).allclose(g, atol=1e-12)


def test_alignment_reorders_and_pads(rng):
    f = InfoGaussian(Scope([D, A]), np.arange(4.0), np.diag([1.0, 2, 3, 4]))
    g = f.aligned(Scope([A, B, D]))
    np.testing.assert_allclose(g.zeta, [2, 3, 0, 0, 0, 0, 1])
    np.testing.assert_allclose(np.diag(g.Lambda), [3, 4, 0, 0, 0, 1, 2])
    with pytest.raises(UnknownVariableError, match="'C'"):
        InfoGaussian(Scope([C]), [1.0], [[1.0]]).aligned(Scope([A]))


def test_replace_common_marginal_keeps_conditional(rng):
    """Identity (A4): adding (fused - own) to the CC block keeps p(L | C), checked in covariance form."""
    scope, mu, S = joint(rng)
    g = InfoGaussian.from_moments(scope, mu, S)
    common = [B, C]
    own = g.marginal(common)
    fused = InfoGaussian.from_moments(common, rng.standard_normal(4), random_spd(rng, 4))
    new = g.product(fused.divide(own))
    m_new, S_new = new.moments()
    ic, il = scope.indices(common), scope.indices([A, D])
    K = S[np.ix_(il, ic)] @ np.linalg.inv(S[np.ix_(ic, ic)])
    m_f, S_f = fused.moments()
    np.testing.assert_allclose(S_new[np.ix_(ic, ic)], S_f, atol=1e-9)
    np.testing.assert_allclose(m_new[il], mu[il] + K @ (m_f - mu[ic]), atol=1e-9)
    np.testing.assert_allclose(S_new[np.ix_(il, il)],
                               S[np.ix_(il, il)] - K @ (S[np.ix_(ic, ic)] - S_f) @ K.T, atol=1e-9)
    np.testing.assert_allclose(S_new[np.ix_(il, ic)], K @ S_f, atol=1e-9)


def test_bad_input_raises_typed_errors_naming_variables():
    s = Scope([A, C])
    with pytest.raises(ShapeError, match=r"\(A, C\)"):
        InfoGaussian(s, np.zeros(2), np.eye(3))
    with pytest.raises(NonFiniteError):
        InfoGaussian(s, [0.0, np.nan, 0.0], np.eye(3))
    with pytest.raises(NotSymmetricError):
        InfoGaussian(s, np.zeros(3), [[1, 2, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(NotPositiveDefiniteError, match="A, C"):
        InfoGaussian(s, np.zeros(3), -np.eye(3)).moments()
    with pytest.raises(NotPositiveDefiniteError):
        InfoGaussian.from_moments(s, np.zeros(3), np.diag([1.0, 0.0, 1.0]))
    with pytest.raises(UnknownVariableError, match="'B'"):
        InfoGaussian(s, np.zeros(3), np.eye(3)).marginal([B])
    with pytest.raises(DuplicateVariableError):
        Scope([A, A])


def test_variables_are_data_not_strings():
    t1, t10 = Variable("T1", 4, "target"), Variable("T10", 4, "target")
    s = Scope([t10, t1])
    assert s.by_name("T1") is t1          # exact name, never a substring match
    with pytest.raises(UnknownVariableError):
        s.by_name("T")
    assert Key(t1, 5) == Key(Variable("T1", 4, "target"), 5) and Key(t1, 5) != Key(t1, 6)
    assert Variable("T1", 4, "target") != Variable("T1", 2, "target")
    assert s.block([t1]) == slice(4, 8)
    np.testing.assert_array_equal(s.indices([t1, t10]), [4, 5, 6, 7, 0, 1, 2, 3])
