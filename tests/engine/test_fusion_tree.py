"""Fusion rules on a static linear tree network against a centralized estimator.

The network, the assignment of variables (every variable held by a connected
subtree, so the robots' scopes form a junction tree), the priors, the measurement
models and the noise are random (seeded). The oracle is a centralized information
filter over the union of all variables with every measurement, computed here from
the raw factors, not by the engine's agents.
"""
import itertools

import numpy as np
import pytest

from fgddf_ros.engine import (Agent, InfoGaussian, LinearMeasurement, Measurement, Static, Variable,
                              ci_weight, product_of)
from fgddf_ros.engine.fusion import ci_objective

from conftest import psd_gap, random_spd, weight_minimum


def random_tree_problem(seed, n_robots=6):
    rng = np.random.default_rng(seed)
    robots = ["r%d" % i for i in range(n_robots)]
    edges = [(robots[rng.integers(0, i)], robots[i]) for i in range(1, n_robots)]
    adj = {r: set() for r in robots}
    for a, b in edges:
        adj[a].add(b)
        adj[b].add(a)
    holders = {}
    count = itertools.count()

    def new_var(owners, kind="target"):
        v = Variable("x%d" % next(count), int(rng.integers(1, 4)), kind)
        holders[v] = set(owners)

    for a, b in edges:                     # one shared variable per link
        new_var([a, b])
    for r in robots:                       # local variables
        for _ in range(int(rng.integers(1, 3))):
            new_var([r], "bias")
    for _ in range(3):                     # variables held by a path of three robots
        a = robots[rng.integers(0, n_robots)]
        if not adj[a]:
            continue
        b = sorted(adj[a])[rng.integers(0, len(adj[a]))]
        nxt = sorted(adj[b] - {a})
        if nxt:
            new_var([a, b, nxt[rng.integers(0, len(nxt))]])
    variables = list(holders)
    priors = {v: InfoGaussian.from_moments([v], rng.standard_normal(v.dim), random_spd(rng, v.dim, 4.0))
              for v in variables}
    scopes = {r: [v for v in variables if r in holders[v]] for r in robots}
    meas = {}
    for r in robots:
        ms = []
        for _ in range(3):
            k = int(rng.integers(1, min(3, len(scopes[r])) + 1))
            vs = [scopes[r][i] for i in sorted(rng.choice(len(scopes[r]), k, replace=False))]
            m = int(rng.integers(1, 4))
            model = LinearMeasurement([(v, rng.standard_normal((m, v.dim))) for v in vs], random_spd(rng, m))
            ms.append(Measurement(model, rng.standard_normal(m)))
        meas[r] = ms
    return robots, edges, adj, holders, variables, priors, scopes, meas


def diameter(robots, adj):
    def far(s):
        dist = {s: 0}
        todo = [s]
        while todo:
            x = todo.pop(0)
            for y in adj[x]:
                if y not in dist:
                    dist[y] = dist[x] + 1
                    todo.append(y)
        return max(dist.values())
    return max(far(r) for r in robots)


def centralized_oracle(variables, priors, meas):
    """Product of every prior and measurement factor (H^T R^-1 H, H^T R^-1 z), then moments."""
    scope = variables
    facs = [priors[v] for v in variables]
    for ms in meas.values():
        for m in ms:
            H = m.model.H
            Ri = np.linalg.inv(m.model.R)
            facs.append(InfoGaussian(m.model.variables, H.T @ Ri @ m.value, H.T @ Ri @ H))
    return product_of(facs, scope)


def make_team(rule, robots, edges, holders, priors, scopes):
    agents = {}
    for r in robots:
        nbs = {}
        for a, b in edges:
            if r in (a, b):
                o = b if a == r else a
                nbs[o] = [v for v in scopes[r] if o in holders[v]]
        agents[r] = Agent(r, product_of([priors[v] for v in scopes[r]]), {v: Static(v.dim) for v in scopes[r]},
                          nbs, rule=rule, holders=holders)
    return agents


def measured_team(rule, seed):
    """A random tree problem, its centralized oracle, and a team that has its measurements."""
    robots, edges, adj, holders, variables, priors, scopes, meas = random_tree_problem(seed)
    central = centralized_oracle(variables, priors, meas)
    agents = make_team(rule, robots, edges, holders, priors, scopes)
    for r, a in agents.items():
        a.update(meas[r])
    return agents, central, diameter(robots, adj)


def exchange_round(agents):
    for a in agents.values():
        a.predict()                       # static variables: the prediction is the identity
    msgs = [m for a in agents.values() for m in a.outgoing_all()]
    for m in msgs:
        agents[m.sender].confirm(m, True)
        agents[m.recipient].receive(m)


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_hs_cf_reaches_centralized_marginals_after_diameter_rounds(seed):
    agents, central, d = measured_team("hs_cf", seed)
    assert d >= 2
    for _ in range(d):
        exchange_round(agents)
    for r, a in agents.items():
        mine = central.marginal(a.scope)      # the agent orders its joint internally
        got = a.information()
        np.testing.assert_allclose(got.Lambda, mine.Lambda, atol=1e-9, rtol=1e-9)
        np.testing.assert_allclose(got.zeta, mine.zeta, atol=1e-9, rtol=1e-9)
    before = {r: a.information() for r, a in agents.items()}
    for _ in range(2):
        exchange_round(agents)
    for r, a in agents.items():
        assert a.information().allclose(before[r], atol=1e-9)


def test_hs_cf_before_diameter_rounds_is_not_yet_centralized():
    """Guards the test above against a trivially passing setup: fewer rounds differ."""
    agents, central, _ = measured_team("hs_cf", 1)
    exchange_round(agents)
    diffs = [np.abs(a.information().Lambda - central.marginal(a.scope).Lambda).max()
             for r, a in agents.items()]
    assert max(diffs) > 1e-3


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_hs_ci_never_more_confident_than_centralized_on_common_states(seed):
    agents, central, d = measured_team("hs_ci", seed)
    omegas = []
    for _ in range(d + 2):
        exchange_round(agents)
        for r, a in agents.items():
            for nb, link in a.links.items():
                own = a.information().marginal(link.common)
                cen = central.marginal(link.common)
                assert psd_gap(cen.Lambda, own.Lambda) <= 1e-9
                omegas.append(link.omega)
    assert all(0.0 <= w <= 1.0 for w in omegas)


def test_naive_fusion_double_counts():
    agents, central, _ = measured_team("naive", 2)
    for _ in range(3):
        exchange_round(agents)
    gaps = [psd_gap(central.marginal(a.scope).Lambda, a.information().Lambda) for r, a in agents.items()]
    assert max(gaps) > 1e-2   # strictly more information than the centralized estimate: over-confident


def test_ci_weight_is_the_bounded_minimum(rng):
    hits = {0.0: 0, 1.0: 0, "inner": 0}
    for _ in range(200):
        n = int(rng.integers(1, 6))
        La, Lb = random_spd(rng, n, cond=30), random_spd(rng, n, cond=30)
        for crit in ("logdet", "trace"):
            w = ci_weight(La, Lb, crit)
            assert 0.0 <= w <= 1.0
            best = weight_minimum(lambda x: ci_objective(La, Lb, x, crit))
            assert ci_objective(La, Lb, w, crit) <= best + 1e-10
            hits[w if w in (0.0, 1.0) else "inner"] += 1
    assert min(hits.values()) > 0        # endpoints and interior optima both occur
    # 1-D log-det CI always picks the better estimate (an endpoint)
    assert ci_weight(np.array([[2.0]]), np.array([[1.0]])) == 1.0
