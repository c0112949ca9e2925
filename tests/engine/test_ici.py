"""Inverse covariance intersection (``hs_ici``) against closed forms in covariance form.

Oracles: ICI written with covariances and explicit inverses (Noack et al. 2017: the fused
information :math:`P_a^{-1}+P_b^{-1}-(\\omega P_b+(1-\\omega)P_a)^{-1}` and the gains
:math:`K, L`), a bounded scalar minimizer for the weight, and the exact error covariance of the
fused estimate when the two estimates share common information.
"""
import numpy as np
import pytest

from fgddf_ros.engine.errors import NotPositiveDefiniteError
from fgddf_ros.engine.fusion import ici_factor, ici_weight, make_rule

from conftest import psd_gap, random_spd, weight_minimum


def _fused_information(La, Lb, w):
    """Covariance-form ICI information with ``w`` the weight of ``a`` (w = 1 keeps a)."""
    Pa, Pb = np.linalg.inv(La), np.linalg.inv(Lb)
    return La + Lb - np.linalg.inv(w * Pb + (1.0 - w) * Pa)


def _objective(La, Lb, w, criterion):
    L = _fused_information(La, Lb, w)
    return -np.linalg.slogdet(L)[1] if criterion == "logdet" else float(np.trace(np.linalg.inv(L)))


def test_ici_weight_is_the_bounded_minimum(rng):
    hits = {0.0: 0, 1.0: 0, "inner": 0}
    for _ in range(150):
        n = int(rng.integers(1, 6))
        La, Lb = random_spd(rng, n, cond=30), random_spd(rng, n, cond=30)
        for crit in ("logdet", "trace"):
            w, mu, Z = ici_weight(La, Lb, crit)
            assert 0.0 <= w <= 1.0
            assert _objective(La, Lb, w, crit) <= weight_minimum(lambda x: _objective(La, Lb, x, crit)) + 1e-10
            np.testing.assert_allclose(Z.T @ Lb @ Z, np.eye(n), atol=1e-9)
            hits[w if w in (0.0, 1.0) else "inner"] += 1
    assert hits["inner"] > 0 and hits[0.0] + hits[1.0] > 0


def test_ici_factor_is_the_covariance_form_fusion(rng):
    for _ in range(50):
        n = int(rng.integers(1, 5))
        La, Lb = random_spd(rng, n, cond=20), random_spd(rng, n, cond=20)
        xa, xb = rng.standard_normal(n), rng.standard_normal(n)
        w, mu, Z = ici_weight(La, Lb)
        dz, dL = ici_factor(La @ xa, La, Lb @ xb, Lb, w, mu, Z)
        Pa, Pb = np.linalg.inv(La), np.linalg.inv(Lb)
        Gamma = np.linalg.inv(w * Pb + (1.0 - w) * Pa)
        P = np.linalg.inv(La + Lb - Gamma)
        K, L = P @ (La - (1.0 - w) * Gamma), P @ (Lb - w * Gamma)   # gains of a and b
        np.testing.assert_allclose(K + L, np.eye(n), atol=1e-9)    # unbiased
        np.testing.assert_allclose(La + dL, np.linalg.inv(P), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(np.linalg.solve(La + dL, La @ xa + dz), K @ xa + L @ xb, atol=1e-8)


def test_ici_is_at_least_as_informative_as_ci_with_the_same_weight(rng):
    """f_i - c_i = w (1 - w) a_i^2 / (1 + w a_i) >= 0 in the common eigenbasis (docs/tighter_ci.md)."""
    for _ in range(100):
        n = int(rng.integers(1, 5))
        La, Lb = random_spd(rng, n, cond=50), random_spd(rng, n, cond=50)
        w = float(rng.uniform())
        assert psd_gap(_fused_information(La, Lb, w), w * La + (1.0 - w) * Lb) <= 1e-9


def test_ici_is_consistent_when_the_estimates_share_common_information(rng):
    """Estimate a = common + own data, b = common + other data (information form), with the common
    information unknown to the fusion. The exact error covariance of the ICI estimate,
    K P_a K^T + L P_b L^T + K P_ab L^T + L P_ba K^T with P_ab = P_a Gamma_0 P_b, is within its claim."""
    worst = -np.inf
    for _ in range(200):
        n = int(rng.integers(1, 5))
        G0 = random_spd(rng, n, scale=rng.uniform(0.01, 3.0), cond=20)      # common information
        Ia, Ib = random_spd(rng, n, cond=30), random_spd(rng, n, cond=30)   # independent parts
        if rng.random() < 0.2:
            Ib = 1e-6 * Ib      # b holds (almost) nothing but the common part
        La, Lb = G0 + Ia, G0 + Ib
        Pa, Pb = np.linalg.inv(La), np.linalg.inv(Lb)
        Pab = Pa @ G0 @ Pb
        for crit in ("logdet", "trace"):
            w, mu, Z = ici_weight(La, Lb, crit)
            Gamma = np.linalg.inv(w * Pb + (1.0 - w) * Pa)
            P = np.linalg.inv(La + Lb - Gamma)
            K, L = P @ (La - (1.0 - w) * Gamma), P @ (Lb - w * Gamma)
            true = K @ Pa @ K.T + L @ Pb @ L.T + K @ Pab @ L.T + L @ Pab.T @ K.T
            worst = max(worst, float(np.linalg.eigvalsh(true - P).max()) / float(np.linalg.eigvalsh(P).max()))
    assert worst <= 1e-9


def test_hs_ici_rule_names_a_non_positive_definite_peer():
    rule = make_rule("hs_ici")
    good = np.eye(2)
    with pytest.raises(NotPositiveDefiniteError, match="ICI"):
        rule.fuse(None, np.zeros(2), good, np.zeros(2), -good)
