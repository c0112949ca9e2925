"""The unicycle (skid-steer) model (docs/theory.md §11.3) against numerical derivatives and a
closed form, and a scenario of unicycle robots loaded, simulated and filtered."""
import math
import os

import numpy as np
import pytest

from fgddf_ros.engine import Bicycle, Unicycle
from fgddf_ros.engine.errors import ModelError

from conftest import CONFIG


def numeric_jacobian(f, x, eps=1e-6):
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(len(x)):
        d = np.zeros_like(x)
        d[i] = eps
        cols.append((f(x + d) - f(x - d)) / (2 * eps))
    return np.array(cols).T


@pytest.mark.parametrize("x,u", [([1.0, -2.0, 0.3], [0.8, 0.4]), ([0.0, 0.0, -2.9], [1.5, -1.2]),
                                 ([3.0, 1.0, 1.57], [0.0, 0.7])])
def test_jacobians_are_the_numerical_derivatives(x, u):
    m = Unicycle(0.1, np.eye(3) * 1e-3)
    fx, F = m.propagate(np.array(x), np.array(u))
    # (angles away from the wrap: the numerical derivative of the wrapped heading is the plain one)
    assert np.allclose(F, numeric_jacobian(lambda y: m.propagate(y, np.array(u))[0], x), atol=1e-8)
    G = m.control_jacobian(np.array(x), np.array(u))
    assert np.allclose(G, numeric_jacobian(lambda w: m.propagate(np.array(x), w)[0], u), atol=1e-8)


def test_a_constant_turn_closes_a_circle_and_the_bicycle_is_a_unicycle_with_its_yaw_rate():
    # v = 1 m/s, omega = 2 pi / 10 rad/s: one circle of radius 10 / (2 pi) in 10 s; Euler's error is O(dt)
    dt, n = 0.001, 10000
    m = Unicycle(dt, np.zeros((3, 3)))
    x = np.array([0.0, 0.0, 0.0])
    far = 0.0
    for _ in range(n):
        x, _ = m.propagate(x, np.array([1.0, 2 * math.pi / 10]))
        far = max(far, math.hypot(x[0], x[1]))
    assert math.hypot(x[0], x[1]) < 0.01 and abs(x[2]) < 1e-6
    assert far == pytest.approx(2 * 10 / (2 * math.pi), rel=1e-3)   # the diameter
    # the heading change of the bicycle, v tan(phi) / L, as a yaw rate: the same step
    L, v, phi = 0.5, 1.2, 0.3
    b, u = Bicycle(0.1, L, np.zeros((3, 3))), Unicycle(0.1, np.zeros((3, 3)))
    x0 = np.array([0.4, -0.2, 1.0])
    fb, Fb = b.propagate(x0, np.array([v, phi]))
    fu, Fu = u.propagate(x0, np.array([v, v * math.tan(phi) / L]))
    assert np.allclose(fb, fu, atol=1e-15) and np.allclose(Fb, Fu, atol=0)


def test_a_unicycle_needs_its_control_and_a_positive_dt():
    with pytest.raises(ModelError, match="needs a control input"):
        Unicycle(0.1, np.eye(3)).propagate(np.zeros(3))
    with pytest.raises(ModelError, match="dt must be positive"):
        Unicycle(0.0, np.eye(3))


def test_a_scenario_of_unicycle_robots_loads_simulates_and_tracks(tmp_path):
    import yaml
    from fgddf_ros.scenario.loader import load_scenario
    from fgddf_ros.sim.recording import simulate
    from fgddf_ros.sim.team import run_team
    with open(os.path.join(CONFIG, "sim_5r6t.yaml")) as f:
        raw = yaml.safe_load(f)
    bicycles = [k for k, m in raw["models"].items() if m.get("type") == "bicycle"]
    assert bicycles, "sim_5r6t has bicycle robots"
    for k in bicycles:
        raw["models"][k] = {"type": "unicycle", "Q": raw["models"][k]["Q"]}
    raw.setdefault("truth", {}).setdefault("robots", {})["turn_rate_amplitude"] = 0.3
    p = tmp_path / "uni.yaml"
    p.write_text(yaml.safe_dump(raw))
    sc = load_scenario(str(p))
    robots = [v for v in sc.specs if sc.specs[v].dynamics_type == "unicycle"]
    assert robots and all(isinstance(sc.specs[v].dynamics, Unicycle) for v in robots)
    rec = simulate(sc, 3, steps=100)
    # the simulated truth follows the model with the recorded controls: each step's residual
    # against an Euler step written here is N(0, Q), so its mean squared Mahalanobis norm is ~3
    d2, turns = [], []
    for v in robots:
        X, Qi = rec.truth[v], np.linalg.inv(sc.specs[v].dynamics.Q)
        for k in range(rec.steps):
            sp, w = rec.controls[k][v]
            turns.append(w)
            th = X[k, 2]
            pred = np.array([X[k, 0] + sp * math.cos(th) * sc.dt, X[k, 1] + sp * math.sin(th) * sc.dt,
                             th + w * sc.dt])
            r = X[k + 1] - pred
            r[2] = (r[2] + math.pi) % (2 * math.pi) - math.pi
            d2.append(r.dot(Qi).dot(r))
    n = len(d2)
    assert abs(np.mean(d2) - 3.0) < 4 * math.sqrt(6.0 / n), (np.mean(d2), n)
    assert 0.1 < max(np.abs(turns)) <= 0.3   # the yaw rate's amplitude
    # each robot alone (isolated) localises its unicycle from range and bearing: after 100 steps each
    # robot's position error is far below its prior's 5 m standard deviation
    res = run_team(sc, rec, rule="isolated")
    for r in sc.robots:
        for v in res.means[r]:
            if v in robots:
                err = np.linalg.norm(res.means[r][v][-1, :2] - rec.truth[v][-1, :2])
                assert err < 1.0, (r, v.name, err)


def test_a_noisy_control_adds_its_noise_through_the_control_jacobian():
    """Prediction with a Control(u, M) against a covariance-form EKF step written here:
    P+ = F P F^T + Q + G M G^T with F, G numerical derivatives of the Euler step."""
    from fgddf_ros.engine import Control, InfoGaussian, InformationFilter, Kind, Static
    from fgddf_ros.engine.errors import ModelError
    from fgddf_ros.engine.variables import Scope, Variable
    dt = 0.1
    r, b = Variable("r1", 3, Kind.POSE), Variable("S1", 2, Kind.BIAS)
    Q = np.diag([0.01, 0.02, 0.001])
    m = Unicycle(dt, Q)
    rng = np.random.default_rng(4)
    A = rng.normal(size=(5, 5))
    P0 = A.dot(A.T) + np.eye(5)
    mu0 = np.array([1.0, 2.0, 0.4, 0.3, -0.2])
    L0 = np.linalg.inv(P0)
    sc = Scope([r, b])

    def make():
        return InformationFilter(InfoGaussian(sc, L0.dot(mu0), L0), {r: m, b: Static(2)}, label="robot1")
    u = np.array([0.9, -0.3])
    M = np.array([[0.04, 0.01], [0.01, 0.09]])

    def step(x, uu):
        th = x[2]
        return np.array([x[0] + uu[0] * math.cos(th) * dt, x[1] + uu[0] * math.sin(th) * dt, th + uu[1] * dt])
    F = numeric_jacobian(lambda x: step(x, u), mu0[:3])
    G = numeric_jacobian(lambda w: step(mu0[:3], w), u)
    P = P0.copy()
    Fj = np.eye(5)
    Fj[:3, :3] = F
    P = Fj.dot(P0).dot(Fj.T)
    P[:3, :3] += Q + G.dot(M).dot(G.T)
    f = make()
    p = f.propagate({r: Control(u, M)})
    assert np.allclose(p.cov, P, rtol=1e-7, atol=1e-9)
    assert np.allclose(p.mean[:3], step(mu0[:3], u), atol=1e-12)
    # a zero noise is the exact control, bit for bit
    assert np.array_equal(make().propagate({r: Control(u, np.zeros((2, 2)))}).cov, make().propagate({r: u}).cov)
    # a noise that is not a covariance is an error naming the variable; the filter is unchanged
    for bad in (np.array([[0.04, 0.02], [0.01, 0.09]]), np.diag([0.04, -0.01]), np.full((2, 2), np.nan),
                np.eye(3)):
        g = make()
        before = (g.zeta.copy(), g.Lambda.copy())
        with pytest.raises(ModelError, match="control noise of r1"):
            g.predict({r: Control(u, bad)})   # predict = propagate, then commit: nothing committed
        assert np.array_equal(g.zeta, before[0]) and np.array_equal(g.Lambda, before[1])
