"""HS-CF's resend (``fusion.cf_resend``, issue 29): after an exchange that reached one end only, the
messages carry their sender's common marginal after that step where the peer may need it, and the
union rule fuses (:func:`fgddf_ros.engine.channel.resent_union_parts`): at the end that fused, when
the end that missed had fused another link (``fusing_end``, the default), or at both ends
(``both_ends``).

The reference is the same team on the same recording with that message delivered: one lost
message then costs what the union rule cannot recover (the local states' measurements, which make
the common marginal's increment depend on the joint), not the channel. Without the resend the
link falls back to the intersection and stays off the reference for steps.
"""
import os

import numpy as np
import pytest

from fgddf_ros.engine.channel import FUSED_CF, FUSED_CI, NOT_FUSED, Header, LinkStep, resent_union_parts
from fgddf_ros.engine.errors import InputError
from fgddf_ros.engine.fusion import HsCf
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.sim.recording import simulate
from fgddf_ros.sim.team import run_team

from conftest import CONFIG

K = 30   # the step whose one message is lost


class DropOne:
    """A delivery policy that loses one message, ``sender`` to ``recipient`` at step ``step``."""

    def __init__(self, sender, recipient, step):
        self.lost = (sender, recipient, step)

    def arrives(self, msg, k):
        return (msg.sender, msg.recipient, k) != self.lost

    def ack_arrives(self, msg, k):
        return True


def _rel(res, ref, robot, k):
    P, Q = res.joint_cov[robot][k], ref.joint_cov[robot][k]
    return float(np.max(np.abs(P - Q)) / np.max(np.abs(Q)))


def _runs(config, sender, recipient):
    sc = load_scenario(os.path.join(CONFIG, config))
    rec = simulate(sc, 3, steps=K + 6)
    ref = run_team(sc, rec, success_prob=1.0)
    return sc, ref, {m: run_team(sc, rec, delivery=DropOne(sender, recipient, K), cf_resend=m)
                     for m in ("both_ends", "fusing_end", "none")}


def test_two_robots_recover_the_lost_message_with_both_ends():
    sc, ref, res = _runs("hardware_2r5t.yaml", "robot1", "robot2")
    assert _rel(res["none"], ref, "robot2", K) > 1e-2   # the loss itself
    # the clean end that missed the message replays with the peer's marginal after step K
    assert _rel(res["both_ends"], ref, "robot2", K + 1) <= 1e-9
    assert _rel(res["none"], ref, "robot2", K + 1) > 1e-2
    for r in sc.robots:
        assert _rel(res["both_ends"], ref, r, K + 3) <= 1e-4, r
        assert _rel(res["none"], ref, r, K + 3) > 1e-2, r
    # the link fused by the channel filter where it fell back to the intersection (at K + 1 and K + 2)
    on, off = (res[m].diagnostics["robot2"]["links"]["robot1"] for m in ("both_ends", "none"))
    assert on["fused_ci"] == off["fused_ci"] - 2 and on["fused_cf"] == off["fused_cf"] + 2
    # two robots have no end that fused another link: fusing_end fuses as none
    for r in sc.robots:
        assert np.array_equal(res["fusing_end"].joint_cov[r][K + 3], res["none"].joint_cov[r][K + 3])


def test_a_chain_recovers_a_message_lost_to_its_inner_robot():
    sc, ref, res = _runs("hardware_4r7t.yaml", "robot1", "robot2")
    # robot2 fused robot3's message at K: not clean, the union of both ends' marginals after K
    assert _rel(res["both_ends"], ref, "robot2", K + 1) <= 1e-6
    for r in sc.robots:
        assert _rel(res["both_ends"], ref, r, K + 3) <= 1e-4, r
    assert _rel(res["none"], ref, "robot2", K + 1) > 1e-2
    assert _rel(res["none"], ref, "robot1", K + 3) > 1e-2
    # fusing_end: robot1, which fused robot2's message, takes the union with robot2's marginal after
    # K (robot3's information included); robot2 still intersects
    assert _rel(res["fusing_end"], ref, "robot1", K + 1) <= 1e-3
    assert _rel(res["none"], ref, "robot1", K + 1) > 1e-2
    assert _rel(res["fusing_end"], ref, "robot2", K + 1) == _rel(res["none"], ref, "robot2", K + 1)


def test_the_marginal_after_is_sent_only_where_the_peer_may_need_it():
    """A delivered, acknowledged message needs no resend: at p = 1 the messages keep their size."""
    sc = load_scenario(os.path.join(CONFIG, "hardware_2r5t.yaml"))
    rec = simulate(sc, 3, steps=20)
    runs = {m: run_team(sc, rec, success_prob=1.0, cf_resend=m) for m in ("both_ends", "fusing_end", "none")}
    assert runs["both_ends"].floats_sent == runs["fusing_end"].floats_sent == runs["none"].floats_sent
    lossy = run_team(sc, rec, delivery=DropOne("robot1", "robot2", 10), cf_resend="both_ends")
    # robot1 fused robot2's message of step 10 and its own was lost: its step-11 message carries
    # the marginal after step 10 (n(n+3)/2 = 14 more floats for the 4-D target)
    off = runs["none"]
    assert lossy.floats_sent["robot1"] == off.floats_sent["robot1"] + 14
    assert lossy.floats_sent["robot2"] == off.floats_sent["robot2"]
    lossy = run_team(sc, rec, delivery=DropOne("robot1", "robot2", 10), cf_resend="fusing_end")
    assert lossy.floats_sent == run_team(sc, rec, delivery=DropOne("robot1", "robot2", 10),
                                         cf_resend="none").floats_sent   # no end fused another link


def _pair(seed):
    g = np.random.default_rng(seed)
    A = g.standard_normal((2, 2))
    return g.standard_normal(2), A @ A.T + np.eye(2)


def test_the_parts_are_those_of_the_case_table():
    mine_sent, peer_sent, channel, after_mine, after_peer = (_pair(s) for s in range(5))
    # only my message arrived (the peer fused it by cf); I fused nothing else: C = M_mine = m^i
    mine = LinkStep(4, NOT_FUSED, own=mine_sent, clean=True)
    hdr = Header(FUSED_CF, True, 7, 0)
    c, m_mine, m_peer = resent_union_parts(mine, hdr, after_peer)
    assert c is mine_sent and m_mine is c and m_peer is after_peer
    assert resent_union_parts(mine, hdr, after_peer, missed_end=False) is None   # fusing_end
    # ... I fused another link: my marginal after the step
    mine = LinkStep(4, NOT_FUSED, own=mine_sent, clean=False, after=after_mine)
    c, m_mine, m_peer = resent_union_parts(mine, hdr, after_peer)
    assert c is mine_sent and m_mine is after_mine and m_peer is after_peer
    # only its message arrived and the peer fused another link; I was clean: M^i = m^i + m^j - c
    mine = LinkStep(4, FUSED_CF, own=mine_sent, peer=peer_sent, peer_incarnation=7, channel=channel, clean=True)
    c, m_mine, m_peer = resent_union_parts(mine, Header(NOT_FUSED, False, 7, 0), after_peer)
    assert c is peer_sent and m_peer is after_peer
    for a, b in zip(m_mine, (mine_sent[0] + peer_sent[0] - channel[0], mine_sent[1] + peer_sent[1] - channel[1])):
        np.testing.assert_array_equal(a, b)
    # ... a clean peer: the channel filter's own case (common_information), not this one
    assert resent_union_parts(mine, Header(NOT_FUSED, True, 7, 0), after_peer) is None
    # both fused, neither, an intersection, nothing resent: not this rule
    for a, b in ((FUSED_CF, FUSED_CF), (NOT_FUSED, NOT_FUSED), (NOT_FUSED, FUSED_CI), (FUSED_CI, NOT_FUSED)):
        mine = LinkStep(4, a, own=mine_sent, peer=peer_sent if a else None, channel=channel, clean=False,
                        after=after_mine)
        assert resent_union_parts(mine, Header(b, False, 7, 0), after_peer) is None, (a, b)
    assert resent_union_parts(LinkStep(4, NOT_FUSED, own=mine_sent), hdr, None) is None
    assert resent_union_parts(None, hdr, after_peer) is None


def test_an_unknown_resend_is_an_error_naming_it(tmp_path):
    with pytest.raises(InputError, match="resend 'some'"):
        HsCf(resend="some")
    from fgddf_ros.scenario.yaml_nodes import ScenarioError
    for bad in ("some", "off"):   # YAML reads off as false
        cfg = tmp_path / "s.yaml"
        cfg.write_text(open(os.path.join(CONFIG, "hardware_2r5t.yaml")).read().replace(
            "ci_criterion: logdet", "ci_criterion: logdet\n  cf_resend: %s" % bad))
        with pytest.raises(ScenarioError, match="cf_resend"):
            load_scenario(str(cfg))
    assert load_scenario(os.path.join(CONFIG, "hardware_2r5t.yaml")).fusion.cf_resend == "fusing_end"
