"""The information-set bound (fgddf_ros.sim.bound): which data reached each robot, and the
centralized filter on that data alone. Oracles: a pattern worked by hand, the isolated filter
(nothing delivered), a centralized filter re-run from step 0 on the masked data, and HS-CF on a
static homogeneous chain (the channel filter is exact there, so it reaches the bound)."""
import os

import numpy as np
import pytest

from fgddf_ros.analysis.metrics import worst_direction
from fgddf_ros.runtime.delivery import LostMessages
from fgddf_ros.runtime.team import AgentMember, TeamDriver
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.sim.bound import information_sets, run_bound
from fgddf_ros.sim.montecarlo import CENTRAL
from fgddf_ros.sim.recording import simulate
from fgddf_ros.sim.team import run_centralized, run_team

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CONFIG = os.path.join(ROOT, "config")

STATIC_CHAIN = """
scenario: {name: static3, dt: 0.1, steps: 12}
models:
  bias: {type: static, dim: 2}
variables:
  B: {kind: bias, dynamics: bias, prior: {mean: [0.0, 0.0], cov: 10.0}, truth: [1.0, -2.0]}
robots:
  robot1:
    variables: [B]
    sensors: [{type: bias, bias: B, R: [1.0, 4.0]}]
  robot2:
    variables: [B]
    sensors: [{type: bias, bias: B, R: [2.0, 2.0]}]
  robot3:
    variables: [B]
    sensors: [{type: bias, bias: B, R: [5.0, 1.0]}]
network:
  links: [[robot1, robot2], [robot2, robot3]]
fusion: {rule: hs_cf}
"""


def _pattern(links, steps, lost=()):
    d = {link: np.ones(steps, dtype=bool) for link in links}
    for link, k in lost:
        d[link][k] = False
    return d


def _team(agents, rec, lost=(), member=AgentMember):
    """The team driver over ``agents`` on ``rec``: each robot predicts, updates and sends, then every
    message is received but those ``lost`` (``((sender, recipient), step)``; no settling at the end
    of a step: pending replays wait until the joint is read)."""
    return TeamDriver([member(a, rec) for a in agents.values()], LostMessages(lost), rec.steps)


def test_information_sets_on_a_chain_follow_the_delivered_messages():
    """robot1 - robot2 - robot3, worked by hand: a message of step k carries what the sender held
    after step k - 1 plus its own step-k measurements; a lost message delays, the next one catches up."""
    chain = [("robot1", "robot2"), ("robot2", "robot1"), ("robot2", "robot3"), ("robot3", "robot2")]
    robots = ["robot1", "robot2", "robot3"]
    tau = information_sets(_pattern(chain, 6), robots, 6)
    assert tau["robot1"][0].tolist() == [0, 0, -1]
    for k in range(1, 6):
        assert tau["robot1"][k].tolist() == [k, k, k - 1]
        assert tau["robot2"][k].tolist() == [k, k, k]
        assert tau["robot3"][k].tolist() == [k - 1, k, k]
    # robot2's message to robot1 of step 3 is lost: robot1 misses robot2's step 3 and robot3's step 2
    # until step 4's message, which carries both and more
    tau = information_sets(_pattern(chain, 6, lost=[(("robot2", "robot1"), 3)]), robots, 6)
    assert tau["robot1"][3].tolist() == [3, 2, 1]
    assert tau["robot1"][4].tolist() == [4, 4, 3]
    # nothing delivered: each robot its own data only
    none = {link: np.zeros(6, dtype=bool) for link in chain}
    tau = information_sets(none, robots, 6)
    assert tau["robot2"][5].tolist() == [-1, 5, -1]


def test_with_nothing_delivered_the_bound_is_the_isolated_filter():
    """On its own data only, the centralized filter's marginal over a robot's variables is what the
    robot's isolated filter holds (a linear scenario; isolated robots do no conservative filtering)."""
    sc = load_scenario(os.path.join(CONFIG, "hardware_2r5t.yaml"))
    rec = simulate(sc, 3, steps=40)
    none = {(a, b): np.zeros(rec.steps, dtype=bool) for a, b in (("robot1", "robot2"), ("robot2", "robot1"))}
    bnd = run_bound(sc, rec, none)
    iso = run_team(sc, rec, rule="isolated")
    g = bnd.scopes["robot1"]
    for r in sc.robots:
        idx = g.indices(iso.scopes[r])
        np.testing.assert_allclose(bnd.joint_cov[r][:, idx][:, :, idx], iso.joint_cov[r], rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(bnd.joint_mean[r][:, idx], iso.joint_mean[r], rtol=1e-8, atol=1e-9)


def test_the_bound_equals_a_centralized_filter_run_from_step_0_on_the_masked_data():
    """The restarts and one-step advances of run_bound against the plain computation: for a random
    drop pattern, the centralized filter from its prior, fed robot r's step-t measurements only if
    t <= tau_r."""
    sc = load_scenario(os.path.join(CONFIG, "hardware_4r7t.yaml"))
    rec = simulate(sc, 1, steps=30)
    rng = np.random.default_rng(7)
    links = [(a, b) for a in sc.robots for b in sc.neighbours(a)]
    delivery = {link: rng.random(rec.steps) < 0.4 for link in links}
    bnd = run_bound(sc, rec, delivery)
    tau = information_sets(delivery, list(sc.robots), rec.steps)
    order = list(sc.robots)
    for robot, k in (("robot1", 29), ("robot4", 17), ("robot2", 5), ("robot3", 0)):
        c = sc.make_centralized()
        for t in range(k + 1):
            c.predict(controls=rec.controls[t])
            c.update([m for n, r in enumerate(order) if tau[robot][k][n] >= t for m in rec.measurements[r][t]])
        mu, cov = c.moments()
        np.testing.assert_allclose(bnd.joint_cov[robot][k], cov, rtol=1e-8, atol=1e-12)
        np.testing.assert_allclose(bnd.joint_mean[robot][k], mu, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("lost", [(), ((("robot2", "robot1"), 4), (("robot3", "robot2"), 7))])
def test_hs_cf_on_a_static_homogeneous_chain_reaches_the_bound(tmp_path, lost):
    """Three robots estimate one static variable on a chain. The channel filter is exact for static
    common variables, every delivered message included, so each robot holds exactly the
    information of the centralized filter on the data that reached it: the bound's message
    semantics (what a step-k message carries) are the engine's."""
    path = tmp_path / "static3.yaml"
    path.write_text(STATIC_CHAIN)
    sc = load_scenario(str(path))
    rec = simulate(sc, 0)
    agents = {r: sc.make_agent(r, rule="hs_cf") for r in sc.robots}
    links = [(a, b) for a in sc.robots for b in sc.neighbours(a)]
    delivery = _pattern(links, rec.steps, lost)
    info = {r: [] for r in agents}
    team = _team(agents, rec, lost)
    for k in range(rec.steps):
        team.step(k)
        for r, a in agents.items():
            info[r].append(a.moments()[1])
    bnd = run_bound(sc, rec, delivery)
    cen = run_centralized(sc, rec)
    for r in agents:
        for k in range(rec.steps):
            np.testing.assert_allclose(info[r][k], bnd.joint_cov[r][k], rtol=1e-9, atol=1e-14)
    # and the bound is below the centralized filter where data had not arrived yet (robot1, robot3)
    assert worst_direction(cen.joint_cov[CENTRAL][5], bnd.joint_cov["robot1"][5]) > 1.01


def test_hs_cf_on_the_nonlinear_chain_stays_within_the_bound_with_every_message_delivered():
    """sim_5r6t linearized at the truth, p = 1: against the centralized filter every robot is within
    it, but against the information-set bound robot3 (two links) and robot5 (one link, next to a
    robot with two) used to claim more than their data can hold (1.00059 and 1.001369 at seed 0,
    steps 180 and 187): each predicted its conditional of local states from its own common marginal,
    not from the union of both ends' (docs/conservative.md, "Replaying the prediction")."""
    sc = load_scenario(os.path.join(CONFIG, "sim_5r6t.yaml"))
    rec = simulate(sc, 0)
    res = run_team(sc, rec, rule="hs_cf", success_prob=1.0, seed=0, linearize="truth")
    bnd = run_bound(sc, rec, res.delivery, linearize="truth")
    g = bnd.scopes["robot1"]
    fused_cf = 0
    for r in sc.robots:
        gi = np.ix_(g.indices(res.scopes[r]), g.indices(res.scopes[r]))
        worst = max(worst_direction(res.joint_cov[r][k], bnd.joint_cov[r][k][gi]) for k in range(rec.steps))
        assert worst <= 1.0 + 1e-9, (r, worst)
        fused_cf += sum(d["fused_cf"] for d in res.diagnostics[r]["links"].values())
    assert fused_cf >= 0.99 * 8 * rec.steps   # every link end (8) fuses by the channel filter


@pytest.mark.xfail(strict=True, reason="open defect (docs/conservative.md, 'What is left', part 1): after a "
                   "fusion by intersection the robot predicts its conditional of local states from that "
                   "intersection, which holds less than the union of both ends' data")
def test_hs_cf_after_a_first_exchange_by_intersection_stays_within_the_bound():
    """hardware_4r7t, seed 8, p = 0.5: robot1 and robot2 exchange at step 0 (the first exchange of a
    dynamic link is by ICI), and at step 1 robot2 fuses robot1's message by the channel filter with
    that intersection as common part. Its common marginal is then the union of both ends', but its
    conditional of S2 and its private targets was predicted from the intersection: 1.000442 against
    the bound at step 1 (the worst case of the 20-run sweep at p = 0.5), 1.000000 against the
    centralized filter, which holds robot3's and robot4's data too. Strict xfail: when this passes,
    the defect is fixed."""
    sc = load_scenario(os.path.join(CONFIG, "hardware_4r7t.yaml"))
    rec = simulate(sc, 8, steps=3)
    res = run_team(sc, rec, rule="hs_cf", success_prob=0.5, seed=8)
    assert res.diagnostics["robot2"]["links"]["robot1"]["fused_cf"] == 1   # the channel filter at step 1
    bnd = run_bound(sc, rec, res.delivery)
    g = bnd.scopes["robot2"]
    gi = np.ix_(g.indices(res.scopes["robot2"]), g.indices(res.scopes["robot2"]))
    assert worst_direction(res.joint_cov["robot2"][1], bnd.joint_cov["robot2"][1][gi]) <= 1.0 + 1e-9


def test_a_replay_with_no_extra_information_gives_the_state_back():
    """Agent._replayed with a zero pad does the step again from the same previous state: the same
    prediction, measurements and fusion factors, so the same joint (to round-off)."""
    sc = load_scenario(os.path.join(CONFIG, "hardware_4r7t.yaml"))
    rec = simulate(sc, 2, steps=6)
    agents = {r: sc.make_agent(r, rule="hs_cf") for r in sc.robots}
    _team(agents, rec).run()
    a = agents["robot2"]
    link = a.links["robot3"]
    n = link.common.dim
    assert a._record.pending   # replays wait until the joint is read
    a.moments()
    assert not a._record.pending and len(a._record.pads) == 1   # robot1 (clean) sends no after
    z, L, _ = a._replayed(a._record.pads + [(link.block, np.zeros(n), np.zeros((n, n)))])
    np.testing.assert_allclose(L, a.filter.Lambda, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(z, a.filter.zeta, rtol=1e-10, atol=1e-10)
    assert len(a._record.factors) == 2 and a._record.measured is not None


@pytest.mark.parametrize("robot, sender", [("robot1", "robot2"), ("robot2", "robot3"), ("robot3", "robot2")])
@pytest.mark.parametrize("fail", ["not_positive_definite", "out_of_bounds", "everything"])
def test_a_fusion_whose_replay_and_union_rule_both_fail_is_undone_as_a_rejected_message(robot, sender, fail):
    """If neither the replayed joint nor the union rule's is valid (positive definite, mean in
    bounds), the pending fusion is taken out again and counted as a rejection: the robot is then
    where it would be had the message been lost (the oracle: the same team with that message
    dropped), at that step and at the next steps, where both ends reconcile as after a lost
    message. ``everything``: the joint without it is not valid either (forced), so every fusion
    of the step is taken out (the oracle: all the robot's messages of the step lost)."""
    from fgddf_ros.engine.errors import NotPositiveDefiniteError
    sc = load_scenario(os.path.join(CONFIG, "hardware_4r7t.yaml"))
    rec = simulate(sc, 6, steps=8)
    k_bad = 4

    def fail_replay(pads):
        raise NotPositiveDefiniteError("test: replay")

    def run(undo):
        agents = {r: sc.make_agent(r, rule="hs_cf") for r in sc.robots}
        out = {r: [] for r in agents}
        def bad(msg, k):
            return k == k_bad and msg.recipient == robot and (fail == "everything" or msg.sender == sender)

        def sabotage(a, msg, k):   # after the receive of the message under test: both fallbacks fail
            if not (bad(msg, k) and msg.sender == sender):
                return
            pend = a._record.pending
            assert [p[0].neighbour for p in pend] == [sender]   # the case under test: a pending replay
            a._replayed = fail_replay
            link, pad, alt, fac = pend[0]
            n = alt[1].shape[0]
            if fail == "out_of_bounds":   # positive definite, but a mean far out
                alt = (alt[0] + 1e9 * (alt[1] + fac[2]).dot(np.ones(n)), alt[1])
            else:
                alt = (alt[0], alt[1] - 1e6 * np.eye(n))
            pend[0] = (link, pad, alt, fac)
            if fail == "everything":
                real = a._checked
                calls = []

                def checked(z, L, what):
                    calls.append(what)
                    return (None, "not_positive_definite") if len(calls) <= 2 else real(z, L, what)
                a._checked = checked

        class Sabotaged(AgentMember):
            def receive(self, msg, k):
                info = AgentMember.receive(self, msg, k)
                sabotage(self.agent, msg, k)
                return info

        # the oracle loses the messages under test; the other run receives and sabotages them
        lost = [] if undo else [((nb, robot), k_bad) for nb in sc.neighbours(robot)
                                if fail == "everything" or nb == sender]
        team = _team(agents, rec, lost, member=Sabotaged)
        for k in range(rec.steps):
            team.step(k)
            if k == k_bad and undo:
                a = agents[robot]
                fused = sorted(a._fused_now)
                a.information()   # a read settles
                assert a.replays_failed == 1
                reason = "out_of_bounds" if fail == "out_of_bounds" else "not_positive_definite"
                gone = fused if fail == "everything" else [sender]
                assert sorted(nb for nb, _ in a.take_undone()) == gone
                for nb in a.links:
                    assert a.links[nb].rejected[reason] == (nb in gone), nb
                del a._replayed
                a.__dict__.pop("_checked", None)
            for r, a in agents.items():
                out[r].append(a.information())
        return out

    undone, lost = run(True), run(False)
    for r in sc.robots:
        for k in range(rec.steps):
            np.testing.assert_allclose(undone[r][k].Lambda, lost[r][k].Lambda, rtol=1e-9, atol=1e-9,
                                       err_msg="%s step %d" % (r, k))
            np.testing.assert_allclose(undone[r][k].zeta, lost[r][k].zeta, rtol=1e-9, atol=1e-9,
                                       err_msg="%s step %d" % (r, k))


def test_a_replay_that_cannot_be_done_keeps_the_union_rules_fusion(monkeypatch):
    """If the replayed joint is not positive definite, the fusions stay what the union rule (or the
    clean end's plain channel filter) gives: the same joint as a team that never replays, and the
    failure is counted."""
    from fgddf_ros.engine.agent import Agent
    from fgddf_ros.engine.errors import NotPositiveDefiniteError
    sc = load_scenario(os.path.join(CONFIG, "hardware_4r7t.yaml"))
    rec = simulate(sc, 4, steps=12)

    def fail(self, pads):
        raise NotPositiveDefiniteError("test: replay")

    def run(replays):
        agents = {r: sc.make_agent(r, rule="hs_cf") for r in sc.robots}
        if not replays:
            for a in agents.values():
                for link in a.links.values():
                    link.can_replay = False
        out = {r: [] for r in agents}
        team = _team(agents, rec)
        for k in range(rec.steps):
            team.step(k)
            for r, a in agents.items():
                out[r].append(a.information())
        return out, agents

    plain, _ = run(replays=False)
    with monkeypatch.context() as m:
        m.setattr(Agent, "_replayed", fail)
        failed, agents = run(replays=True)
    assert sum(a.replays_failed for a in agents.values()) >= 4 * (rec.steps - 2)
    for r in sc.robots:
        for k in range(rec.steps):
            np.testing.assert_allclose(failed[r][k].Lambda, plain[r][k].Lambda, rtol=1e-9, atol=1e-9)
            np.testing.assert_allclose(failed[r][k].zeta, plain[r][k].zeta, rtol=1e-9, atol=1e-9)
