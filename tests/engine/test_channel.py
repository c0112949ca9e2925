"""The reconciled channel filter (fgddf_ros.engine.channel): what the two ends of a link agree on.

Oracles: the table of docs/conservative.md evaluated by hand on small arrays, and the centralized
filter (worst direction) for a robot that restarts in the middle of a run.
"""
import numpy as np
import pytest
import scipy.linalg

from fgddf_ros.engine.channel import FUSED_CF, FUSED_CI, NOT_FUSED, Header, LinkStep, common_information
from fgddf_ros.engine.fusion import ci_combine, ci_weight
from fgddf_ros.scenario import load_scenario
from fgddf_ros.sim.recording import simulate
from fgddf_ros.sim.team import run_centralized

from conftest import CONFIG, random_spd

HW = CONFIG + "/hardware_2r5t.yaml"


def _g(rng, n=2):
    L = random_spd(rng, n)
    return rng.standard_normal(n), L


def _resolve(mine, header, me="robot1", peer="robot2", inc=(1, 2), static=False):
    return common_information(mine, header, me, peer, inc[0], inc[1], None, ci_combine, static)


def test_common_part_table(rng):
    mi, mj, c = _g(rng), _g(rng), _g(rng)
    # both fused by the channel filter: m_i + m_j - c at both ends, with either end clean
    got, why = _resolve(LinkStep(4, FUSED_CF, mi, mj, 2, c, clean=False), Header(FUSED_CF, True, 2, 1))
    np.testing.assert_allclose(got[1], mi[1] + mj[1] - c[1])
    other, _ = _resolve(LinkStep(4, FUSED_CF, mj, mi, 1, c, clean=True), Header(FUSED_CF, False, 1, 2),
                        me="robot2", peer="robot1", inc=(2, 1))
    assert np.array_equal(got[1], other[1]) and np.array_equal(got[0], other[0])   # same bits at both ends
    # both fused elsewhere: unknown
    assert _resolve(LinkStep(4, FUSED_CF, mi, mj, 2, c, clean=False), Header(FUSED_CF, False, 2, 1)) == \
        (None, "both_fused_elsewhere")
    # ... unless the common variables are static
    assert _resolve(LinkStep(4, FUSED_CF, mi, mj, 2, c, clean=False), Header(FUSED_CF, False, 2, 1),
                    static=True)[0] is not None
    # both by CI: the intersection in name order (oracle: omega minimizing log det, by hand)
    got, _ = _resolve(LinkStep(4, FUSED_CI, mi, mj, 2, None, clean=True), Header(FUSED_CI, False, 2, 1))
    w = ci_weight(mi[1], mj[1])
    ws = np.linspace(0, 1, 2001)
    best = ws[np.argmin([-np.linalg.slogdet(x * mi[1] + (1 - x) * mj[1])[1] for x in ws])]
    assert abs(w - best) < 1e-3
    np.testing.assert_allclose(got[1], w * mi[1] + (1 - w) * mj[1])
    # one way, at the end that did not fuse: exact for static links only (the peer's message
    # holds f(m_i + x) - f(m_i), which this end's joint over-counts under prediction)
    assert _resolve(LinkStep(4, NOT_FUSED, mi, None, 0, None, clean=True), Header(FUSED_CF, False, 2, 1)) == \
        (None, "not_exchanged")
    got, _ = _resolve(LinkStep(4, NOT_FUSED, mi, None, 0, None, clean=True), Header(FUSED_CF, False, 2, 1),
                      static=True)
    assert got is mi
    assert _resolve(LinkStep(4, NOT_FUSED, mi, None, 0, None, clean=False), Header(FUSED_CF, True, 2, 1))[0] is None
    got, _ = _resolve(LinkStep(4, FUSED_CF, mi, mj, 2, c, clean=False), Header(NOT_FUSED, True, 2, 0))
    assert got is mj
    # lost both ways, mixed rules, no account, a restart
    assert _resolve(LinkStep(4, NOT_FUSED, mi), Header(NOT_FUSED, True, 2, 0)) == (None, "not_exchanged")
    assert _resolve(LinkStep(4, FUSED_CF, mi, mj, 2, c), Header(FUSED_CI, True, 2, 1)) == (None, "mixed_rules")
    assert _resolve(None, Header(FUSED_CF, True, 2, 1)) == (None, "no_account")
    assert _resolve(LinkStep(4, FUSED_CF, mi, mj, 2, c), Header(FUSED_CF, True, 3, 1), inc=(1, 3)) == \
        (None, "restart")
    assert _resolve(LinkStep(4, NOT_FUSED, mi), Header(FUSED_CF, True, 2, 9)) == (None, "restart")


def _worst(agent, cen, k, gv):
    idx = gv.indices(agent.scope)
    S_c = cen.joint_cov["centralized"][k][np.ix_(idx, idx)]
    _, S_a = agent.moments()
    return scipy.linalg.eigh(np.linalg.inv(S_a), np.linalg.inv(S_c), eigvals_only=True).max()


@pytest.mark.parametrize("restart_step", [20, 41])
def test_a_restarted_robot_rejoins_at_once_and_nothing_is_counted_twice(restart_step):
    """robot2 dies after step ``restart_step - 1`` and a new incarnation starts from its prior at
    that grid step. robot1 keeps what the old one told it. Oracle: the centralized filter with
    every measurement (the old robot2's included) bounds both robots in every direction; the
    link fuses again in the first step after the restart (by CI, reason ``restart``) and by the
    channel filter two steps later."""
    sc = load_scenario(HW)
    steps = 70
    rec = simulate(sc, 5, steps=steps)
    cen = run_centralized(sc, rec)
    gv = sc.make_centralized().scope
    a, b = sc.make_agent("robot1", incarnation=11), sc.make_agent("robot2", incarnation=22)
    modes = {}
    for k in range(steps):
        step = k + 1
        if step == restart_step:
            b = sc.make_agent("robot2", incarnation=33, start_step=step - 1)
        for ag, r in ((a, "robot1"), (b, "robot2")):
            ag.predict(controls=rec.controls[k])
            ag.update(rec.measurements[r][k])
        ma, mb = a.outgoing("robot2"), b.outgoing("robot1")
        a.receive(mb)
        b.receive(ma)
        modes[step] = a.links["robot2"].mode
        assert a.step == b.step == step
        if step == restart_step:
            assert modes[step] == FUSED_CI and a.links["robot2"].fallback["restart"] + \
                a.links["robot2"].fallback["not_exchanged"] >= 1
        for ag in (a, b):
            assert _worst(ag, cen, k, gv) <= 1.0 + 1e-9, (step, ag.name)
    assert modes[restart_step + 2] == FUSED_CF and all(modes[s] == FUSED_CF for s in range(restart_step + 2, steps))
