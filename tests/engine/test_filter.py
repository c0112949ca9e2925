"""The information filter against independent covariance-form filters, and model Jacobians
against central differences."""
import numpy as np
import pytest

from fgddf_ros.engine import (Bicycle, InfoGaussian, InformationFilter, LinearMeasurement, Measurement,
                              ModelError, RangeBearing, Scope, Static, Variable, constant_velocity,
                              controlled_position, product_of, wrap_angle)

from conftest import random_spd

T = Variable("T", 4, "target")
S = Variable("S", 2, "bias")
R = Variable("r", 3, "pose")
P = Variable("P", 2, "target")


def central_diff(f, x, eps=1e-6):
    """Numerical Jacobian of f at x (oracle for analytic Jacobians)."""
    fx = np.asarray(f(x))
    J = np.zeros((fx.size, x.size))
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = eps
        J[:, i] = (np.asarray(f(x + d)) - np.asarray(f(x - d))) / (2 * eps)
    return J


def test_linear_information_filter_equals_covariance_kalman_filter(rng):
    dt = 0.1
    cv = constant_velocity(dt, random_spd(rng, 4, scale=0.05))
    dyn = {T: cv, S: Static(2)}
    mu0 = rng.standard_normal(6)
    P0 = random_spd(rng, 6, scale=1.0, cond=20)
    f = InformationFilter(InfoGaussian.from_moments([T, S], mu0, P0), dyn)
    Ht = np.array([[1, 0, 0, 0], [0, 0, 1, 0.0]])
    m1 = LinearMeasurement([(T, Ht), (S, np.eye(2))], random_spd(rng, 2))
    m2 = LinearMeasurement([(S, np.eye(2))], random_spd(rng, 2))
    # oracle: covariance-form KF on x = [T; S]
    F = np.eye(6)
    F[:4, :4] = cv.F
    Q = np.zeros((6, 6))
    Q[:4, :4] = cv.Q
    H1 = np.hstack([Ht, np.eye(2)])
    H2 = np.hstack([np.zeros((2, 4)), np.eye(2)])
    x, Pk = mu0.copy(), P0.copy()
    for k in range(30):
        x, Pk = F @ x, F @ Pk @ F.T + Q
        f.predict()
        zs = [rng.standard_normal(2), rng.standard_normal(2)]
        for H, m, z in ((H1, m1, zs[0]), (H2, m2, zs[1])):
            Sk = H @ Pk @ H.T + m.R
            K = Pk @ H.T @ np.linalg.inv(Sk)
            x = x + K @ (z - H @ x)
            Pk = (np.eye(6) - K @ H) @ Pk @ (np.eye(6) - K @ H).T + K @ m.R @ K.T
        f.update([Measurement(m1, zs[0]), Measurement(m2, zs[1])])
        mu, cov = f.moments()
        np.testing.assert_allclose(mu, x, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(cov, Pk, rtol=1e-9, atol=1e-10)


def test_prediction_equals_factor_augmentation_and_schur_marginalization(rng):
    """Closed-form prediction = add f(x_{k+1}, x_k) and eliminate x_k (factor-graph semantics)."""
    cv = constant_velocity(0.1, random_spd(rng, 4, scale=0.1))
    prior = InfoGaussian.from_moments([T], rng.standard_normal(4), random_spd(rng, 4))
    G = np.eye(4)[:, :2]
    lin = __import__("fgddf_ros.engine.models", fromlist=["LinearDynamics"]).LinearDynamics(cv.F, cv.Q, G)
    u = np.array([0.3, -0.2])
    f = InformationFilter(prior, {T: lin})
    f.predict({T: u})
    # explicit: scope (T_{k+1}, T_k) with the prediction factor of docs/theory.md §4
    Tn = Variable("T_next", 4, "target")  # a separate node for x_{k+1}
    Qi = np.linalg.inv(cv.Q)
    Fm = cv.F
    c = G @ u
    L = np.block([[Qi, -Qi @ Fm], [-Fm.T @ Qi, Fm.T @ Qi @ Fm]])
    z = np.concatenate([Qi @ c, -Fm.T @ Qi @ c])
    pred = InfoGaussian(Scope([Tn, T]), z, L)
    aug = InfoGaussian(Scope([T]), prior.zeta, prior.Lambda).product(pred)
    marg = aug.marginal([Tn])
    np.testing.assert_allclose(f.Lambda, marg.Lambda, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(f.zeta, marg.zeta, rtol=1e-9, atol=1e-9)


def test_bicycle_jacobians_match_central_differences(rng):
    b = Bicycle(0.1, 0.6, np.eye(3) * 0.01)
    for _ in range(20):
        x = rng.standard_normal(3) * [5, 5, 2]
        u = np.array([rng.uniform(0.2, 2.0), rng.uniform(-0.4, 0.4)])
        _, F = b.propagate(x, u)
        np.testing.assert_allclose(F, central_diff(lambda xx: b.propagate(xx, u)[0], x), atol=1e-6)
        np.testing.assert_allclose(b.control_jacobian(x, u), central_diff(lambda uu: b.propagate(x, uu)[0], u),
                                   atol=1e-6)


def test_range_bearing_jacobians_match_central_differences(rng):
    lm = RangeBearing(R, np.eye(2), landmark=[30.0, -20.0])
    tg = RangeBearing(R, np.eye(2), target=T, target_xy=(0, 2))
    for _ in range(20):
        r = np.array([rng.uniform(-10, 10), rng.uniform(-10, 10), rng.uniform(-3, 3)])
        t = rng.standard_normal(4) * 10

        def h_wrapped(f):
            # differentiate h(x) - h(x0) wrapped, so the bearing's branch cut does not matter
            h0 = f(r)

            def g(x):
                d = f(x) - h0
                d[1] = wrap_angle(d[1])
                return d
            return g
        h, (Hp,) = lm.linearize([r])
        np.testing.assert_allclose(Hp, central_diff(h_wrapped(lambda x: lm.linearize([x])[0]), r), atol=1e-6)
        h, (Hp, Ht) = tg.linearize([r, t])
        np.testing.assert_allclose(Hp, central_diff(h_wrapped(lambda x: tg.linearize([x, t])[0]), r), atol=1e-6)
        ft = lambda tt: tg.linearize([r, tt])[0]  # noqa: E731
        h0 = ft(t)
        np.testing.assert_allclose(Ht, central_diff(lambda tt: np.array([ft(tt)[0] - h0[0],
                                                                        wrap_angle(ft(tt)[1] - h0[1])]), t),
                                   atol=1e-6)


def test_bearing_residual_is_wrapped():
    m = RangeBearing(R, np.eye(2), landmark=[-10.0, 0.01])
    h, _ = m.linearize([np.zeros(3)])   # bearing close to +pi
    r = m.residual(np.array([h[0], -np.pi + 0.005]), h)
    assert abs(r[1]) < 0.02


def test_range_bearing_too_close_is_an_error_not_a_clamp():
    m = RangeBearing(R, np.eye(2), landmark=[0.0, 0.0])
    with pytest.raises(ModelError, match="min_range"):
        m.linearize([np.zeros(3)])


def _bicycle_and_target(dt=0.1):
    """A robot pose (bicycle) and a controlled target: ``(bike, mu0, P0, Q, make, landmark
    range-bearing, target range-bearing)``, ``make(mean, **options)`` the filter from that prior."""
    bike = Bicycle(dt, 0.6, np.diag([0.02, 0.02, 0.005]))
    tgt = controlled_position(np.eye(2) * 0.05)
    mu0 = np.array([1.0, 2.0, 0.3, 10.0, -4.0])
    P0 = np.diag([1.0, 1.0, 0.1, 4.0, 4.0])
    Q = np.zeros((5, 5))
    Q[:3, :3] = bike.Q
    Q[3:, 3:] = tgt.Q

    def make(m0, **options):
        return InformationFilter(product_of([InfoGaussian.from_moments([R], m0[:3], P0[:3, :3]),
                                             InfoGaussian.from_moments([P], m0[3:], P0[3:, 3:])]),
                                 {R: bike, P: tgt}, **options)
    return (bike, mu0, P0, Q, make, RangeBearing(R, np.diag([0.5, 0.01]), landmark=[40.0, 35.0]),
            RangeBearing(R, np.diag([0.3, 0.02]), target=P))


def test_extended_information_filter_equals_covariance_ekf(rng):
    """EIF prediction (bicycle) and update (range-bearing to a landmark and to a target)."""
    bike, mu0, P0, Q, make, mlm, mtg = _bicycle_and_target()
    f = make(mu0)
    x, Pk = mu0.copy(), P0.copy()
    for k in range(25):
        u = np.array([1.0, 0.2 * np.sin(k / 5.0)])
        ut = np.array([0.05, 0.02])
        # oracle EKF predict
        fx, Fr = bike.propagate(x[:3], u)
        Fm = np.eye(5)
        Fm[:3, :3] = Fr
        x = np.concatenate([fx, x[3:] + ut])
        Pk = Fm @ Pk @ Fm.T + Q
        f.predict({R: u, P: ut})
        zs = [np.array([50.0, 0.7]) + rng.standard_normal(2) * 0.1, np.array([12.0, -0.5])]
        # oracle EKF update, both linearized at the predicted mean
        xb = x.copy()
        hs, Hs, Rs = [], [], []
        h1, (Hp,) = mlm.linearize([xb[:3]])
        hs.append(h1)
        Hs.append(np.hstack([Hp, np.zeros((2, 2))]))
        Rs.append(mlm.R)
        h2, (Hp2, Ht2) = mtg.linearize([xb[:3], xb[3:]])
        hs.append(h2)
        Hs.append(np.hstack([Hp2, Ht2]))
        Rs.append(mtg.R)
        H = np.vstack(Hs)
        Rr = np.zeros((4, 4))
        Rr[:2, :2], Rr[2:, 2:] = Rs
        innov = np.concatenate([zs[0] - hs[0], zs[1] - hs[1]])
        innov[[1, 3]] = wrap_angle(innov[[1, 3]])
        Sk = H @ Pk @ H.T + Rr
        K = Pk @ H.T @ np.linalg.inv(Sk)
        x = xb + K @ innov
        Pk = (np.eye(5) - K @ H) @ Pk
        f.update([Measurement(mlm, zs[0]), Measurement(mtg, zs[1])])
        mu, cov = f.moments()
        np.testing.assert_allclose(cov, Pk, rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(mu, x, rtol=1e-7, atol=1e-8)
        x[2] = wrap_angle(x[2])


def test_update_is_atomic_on_bad_measurement(rng):
    f = InformationFilter(InfoGaussian.from_moments([R], [0, 0, 0.0], np.eye(3)), {R: Static(3)})
    before = f.Lambda.copy()
    good = Measurement(RangeBearing(R, np.eye(2), landmark=[5.0, 5.0]), [7.0, 0.7])
    bad = Measurement(RangeBearing(R, np.eye(2), landmark=[0.0, 0.0]), [0.1, 0.0])
    with pytest.raises(ModelError):
        f.update([good, bad])
    np.testing.assert_array_equal(f.Lambda, before)
    with pytest.raises(Exception, match="shape"):
        Measurement(good.model, [1.0, 2.0, 3.0])


def test_filter_linearized_at_a_given_trajectory_equals_the_linearized_kalman_filter(rng):
    """``linearize_at``: the filter about a fixed trajectory (as the evaluation about the truth)
    against a covariance-form linearized KF whose Jacobians are central differences at the point:
    x+ = f(p) + F_p (x - p), z - h(p) + H_p p = H_p x (Bar-Shalom et al. 2001, 10.3.1). Its
    information does not depend on its mean: two filters with other prior means agree."""
    bike, mu0, P0, Q, make, mlm, mtg = _bicycle_and_target()
    f, g = (make(m, max_iterations=3) for m in (mu0, mu0 + np.array([0.8, -0.5, 0.2, 1.5, 1.0])))
    x, Pk = mu0.copy(), P0.copy()
    path = mu0 + rng.normal(0, 0.3, 5)          # the point: not the filter's mean
    for k in range(20):
        u, ut = np.array([1.0, 0.2 * np.sin(k / 5.0)]), np.array([0.05, 0.02])
        point = {R: path[:3], P: path[3:]}
        f.linearize_at(point)
        g.linearize_at(point)
        step = lambda y: np.concatenate([bike.propagate(y[:3], u)[0], y[3:] + ut])
        F = central_diff(step, path)
        x = step(path) + F @ (x - path)
        x[2] = wrap_angle(x[2])
        Pk = F @ Pk @ F.T + Q
        f.predict({R: u, P: ut})
        g.predict({R: u, P: ut})
        path = step(path) + rng.normal(0, 0.1, 5)
        point = {R: path[:3], P: path[3:]}
        f.linearize_at(point)
        g.linearize_at(point)
        h = lambda y: np.concatenate([mlm.linearize([y[:3]])[0], mtg.linearize([y[:3], y[3:]])[0]])
        H = central_diff(h, path)
        zs = [np.array([50.0, 0.7]) + rng.standard_normal(2) * 0.1, np.array([12.0, -0.5])]
        z = np.concatenate(zs)
        innov = z - h(path) + H @ path - H @ x
        innov[[1, 3]] = wrap_angle(innov[[1, 3]])
        Rr = np.zeros((4, 4))
        Rr[:2, :2], Rr[2:, 2:] = mlm.R, mtg.R
        K = Pk @ H.T @ np.linalg.inv(H @ Pk @ H.T + Rr)
        x = x + K @ innov
        Pk = (np.eye(5) - K @ H) @ Pk
        f.update([Measurement(mlm, zs[0]), Measurement(mtg, zs[1])])
        g.update([Measurement(mlm, zs[0]), Measurement(mtg, zs[1])])
        mu, cov = f.moments()
        np.testing.assert_allclose(cov, Pk, rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(mu, x, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(g.Lambda, f.Lambda, rtol=1e-9, atol=1e-9)
    f.linearize_at(None)                          # back to the mean: the extended filter again
    mu = f.mean()
    f.predict({R: np.array([1.0, 0.1]), P: np.zeros(2)})
    np.testing.assert_allclose(f.mean()[:3], bike.propagate(mu[:3], np.array([1.0, 0.1]))[0], atol=1e-9)
    with pytest.raises(ModelError, match="no value for variable 'P'"):
        f.linearize_at({R: path[:3]})
