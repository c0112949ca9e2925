"""Shared helpers for the test-suite (pure engine tests need no ROS)."""
import os

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIG = os.path.join(ROOT, "config")


def random_spd(rng, n, scale=1.0, cond=10.0):
    """A random symmetric positive-definite matrix with eigenvalues in [scale, scale*cond]."""
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    w = scale * np.exp(rng.uniform(0.0, np.log(cond), n))
    return (Q * w) @ Q.T


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def psd_gap(L_upper, L_lower):
    """Largest eigenvalue of ``L_lower - L_upper``; <= 0 means ``L_lower <= L_upper`` (PSD order)."""
    return float(np.linalg.eigvalsh(L_lower - L_upper).max())
