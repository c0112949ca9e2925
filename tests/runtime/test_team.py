"""The team driver (fgddf_ros.runtime.team) and its delivery policies (fgddf_ros.runtime.delivery).

Oracles: the call order of the loop written out for recording members; the seeded pattern drawn
here from numpy's generators with the seeds the policy documents; a team of agents driven by
hand; the fusion node's own protocol (RobotRuntime) drawing with the same seed."""
import os

import numpy as np
import pytest

from fgddf_ros.engine import FusionMessage
from fgddf_ros.runtime.delivery import LostMessages, RecordedDelivery, SeededDelivery
from fgddf_ros.runtime.protocol import ACK_STREAM
from fgddf_ros.runtime.robot import RobotRuntime
from fgddf_ros.runtime.team import AgentMember, TeamDriver, TeamMember
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.sim.recording import simulate
from fgddf_ros.sim.team import run_team

from conftest import CONFIG

CHAIN = os.path.join(CONFIG, "hardware_4r7t.yaml")


class Logged(TeamMember):
    """A member that sends one message to each neighbour per step and logs every call."""

    def __init__(self, name, neighbours, log):
        self.name, self.neighbours, self.log = name, neighbours, log

    def step(self, k):
        self.log.append(("step", self.name, k))
        return [FusionMessage(self.name, nb, k, "hs_ci", [], np.zeros(0), np.zeros((0, 0)), seq=k + 1)
                for nb in self.neighbours]

    def receive(self, msg, k):
        self.log.append(("receive", self.name, msg.sender, k))
        return "reply of %s" % self.name

    def acknowledge(self, msg, arrived, reply, k):
        self.log.append(("ack", self.name, msg.recipient, arrived, reply, k))

    def finish(self, k):
        self.log.append(("finish", self.name, k))

    def record(self, k):
        self.log.append(("record", self.name, k))


def test_one_step_is_send_then_deliver_in_send_order_then_finish():
    log = []
    members = [Logged("a", ["b"], log), Logged("b", ["a", "c"], log)]   # c is not in the team
    lost = LostMessages(lost=[(("b", "a"), 0)], lost_acks=[(("a", "b"), 0)])
    drv = TeamDriver(members, lost, 2, before_delivery=lambda k: log.append(("hook", k)))
    drv.step(0)
    assert log == [("step", "a", 0), ("step", "b", 0), ("hook", 0),
                   ("receive", "b", "a", 0),                              # a -> b arrives, its ack is lost
                   ("ack", "b", "a", False, None, 0),                     # b -> a lost: told, no reply
                   ("ack", "b", "c", True, None, 0),                      # b -> c: arrived, nobody to answer
                   ("finish", "a", 0), ("record", "a", 0), ("finish", "b", 0), ("record", "b", 0)]
    assert {link: p.tolist() for link, p in drv.delivered.items()} == \
        {("a", "b"): [True, False], ("b", "a"): [False, False], ("b", "c"): [True, False]}
    del log[:]
    drv.step(1)
    assert ("ack", "a", "b", True, "reply of b", 1) in log and ("receive", "a", "b", 1) in log
    assert drv.delivered[("b", "a")].tolist() == [False, True]
    assert set(drv.step_time) == {"a", "b"} and all(t.shape == (2,) and (t >= 0).all() for t in drv.step_time.values())


def test_step_time_is_charged_to_the_member_that_works():
    ticks = iter(range(1000))

    class Slow(Logged):
        def receive(self, msg, k):
            for _ in range(10):
                next(ticks)   # 10 extra clock ticks in the recipient
            return None

    members = [Slow("a", ["b"], []), Slow("b", ["a"], [])]
    drv = TeamDriver(members, LostMessages(), 1, clock=lambda: next(ticks))
    drv.step(0)
    # per member: step 1 tick, receive 1 + 10, ack 1, finish 1
    assert drv.step_time["a"].tolist() == drv.step_time["b"].tolist() == [14.0]


def _seeded_oracle(sc, seed, p, steps, ack_loss=0.0):
    """The drop pattern (and lost acks) drawn with the seeds the policy documents, in send order:
    link sender -> recipient uses [seed, index(sender), index(recipient)]; its ack
    [seed, ACK_STREAM, index(sender), index(recipient)]."""
    order = list(sc.robots)
    links = [(r, nb) for r in order for nb in sc.neighbours(r)]
    out, acks = {}, {}
    for s, r in links:
        g = np.random.default_rng([seed, order.index(s), order.index(r)])
        out[(s, r)] = g.random(steps) < p
        h = np.random.default_rng([seed, ACK_STREAM, order.index(s), order.index(r)])
        acks[(s, r)] = h.random(steps) < ack_loss
    return out, acks


@pytest.mark.parametrize("p", [0.3, 0.5, 1.0])
def test_the_seeded_policy_draws_the_documented_streams(p):
    sc = load_scenario(CHAIN)
    rec = simulate(sc, 4, steps=25)
    res = run_team(sc, rec, rule="hs_ci", success_prob=p, seed=11)
    want, _ = _seeded_oracle(sc, 11, p, rec.steps)
    assert set(res.delivery) == set(want)
    for link in want:
        assert res.delivery[link].tolist() == want[link].tolist(), link
    if p < 1.0:
        assert 0 < sum(d.sum() for d in want.values()) < sum(d.size for d in want.values())


def test_lost_acks_of_the_seeded_policy_reach_the_counters_only():
    """ack_loss: the sender is not told; its link's delivered counter misses exactly those, and the
    estimates are those of the run without ack loss (acks feed counters only)."""
    sc = load_scenario(CHAIN)
    rec = simulate(sc, 2, steps=20)
    plain = run_team(sc, rec, rule="hs_cf", success_prob=0.6, seed=3)
    lossy = run_team(sc, rec, rule="hs_cf", success_prob=0.6, seed=3, ack_loss=0.4)
    drops, acks = _seeded_oracle(sc, 3, 0.6, rec.steps, ack_loss=0.4)
    for (s, r), d in drops.items():
        told = int(np.sum(d & ~acks[(s, r)]))
        assert lossy.diagnostics[s]["links"][r]["delivered"] == told, (s, r)
        assert plain.diagnostics[s]["links"][r]["delivered"] == int(d.sum())
    for r in sc.robots:
        np.testing.assert_array_equal(lossy.joint_cov[r], plain.joint_cov[r])
        np.testing.assert_array_equal(lossy.joint_mean[r], plain.joint_mean[r])


def test_the_seeded_policy_and_the_fusion_nodes_protocol_drop_the_same_messages():
    """One seed, one pattern offline and over ROS: RobotRuntime's protocol draws the same
    messages dropped (acks with reason 'dropped') as SeededDelivery."""
    sc = load_scenario(os.path.join(CONFIG, "hardware_2r5t.yaml"))
    pol = SeededDelivery(sc, sc.robots, 0.5, 9)
    rt = RobotRuntime(sc, "robot2", success_prob=0.5, seed=9)
    rec = simulate(sc, 0, steps=30)
    sender = sc.make_agent("robot1")
    kept = []
    for k in range(1, 31):
        sender.predict()
        sender.update(rec.measurements["robot1"][k - 1])
        msg = sender.outgoing("robot2", stamp=rt.step_time(k))
        rt.tick(rt.step_time(k) + rt.latency)
        ack = rt.on_fusion_message(msg, rt.step_time(k) + rt.latency)
        kept.append(pol.arrives(msg, k))
        assert (ack.reason != "dropped") == kept[-1], k
    assert 5 < sum(kept) < 25


def test_lost_messages_equal_a_team_of_agents_driven_by_hand():
    sc = load_scenario(CHAIN)
    rec = simulate(sc, 5, steps=15)
    lost = {(("robot2", "robot1"), 3), (("robot3", "robot4"), 3), (("robot2", "robot3"), 9), (("robot4", "robot3"), 0)}

    hand = {r: sc.make_agent(r, rule="hs_cf") for r in sc.robots}
    want = {r: [] for r in hand}
    for k in range(rec.steps):
        outbox = []
        for r, a in hand.items():
            a.predict(controls=rec.controls[k])
            a.update(rec.measurements[r][k])
            outbox += a.outgoing_all()
        for msg in outbox:
            if ((msg.sender, msg.recipient), k) not in lost:
                hand[msg.recipient].receive(msg)
        for r, a in hand.items():
            want[r].append(a.information())

    agents = {r: sc.make_agent(r, rule="hs_cf") for r in sc.robots}
    drv = TeamDriver([AgentMember(a, rec) for a in agents.values()], LostMessages(lost), rec.steps)
    for k in range(rec.steps):
        drv.step(k)
        for r, a in agents.items():
            got = a.information()
            np.testing.assert_array_equal(got.Lambda, want[r][k].Lambda, err_msg="%s %d" % (r, k))
            np.testing.assert_array_equal(got.zeta, want[r][k].zeta, err_msg="%s %d" % (r, k))
    for (link, k) in lost:
        assert not drv.delivered[link][k]
    assert sum(d.size - d.sum() for d in drv.delivered.values()) == len(lost)
    # the senders were told: delivered counts = messages sent less those lost
    for (s, r), d in drv.delivered.items():
        assert agents[s].links[r].delivered == int(d.sum())


def test_recorded_delivery_follows_the_runs_of_each_robot():
    """A message (or an ack) reaches a robot only at steps start < k <= end of one of its runs."""
    pol = RecordedDelivery({"robot1": [(0, 10), (14, 20)], "robot2": [(3, 20)]})
    to1 = FusionMessage("robot2", "robot1", 0, "hs_ci", [], np.zeros(0), np.zeros((0, 0)))
    up = [k for k in range(25) if pol.arrives(to1, k)]
    assert up == list(range(1, 11)) + list(range(15, 21))
    assert [k for k in range(25) if pol.ack_arrives(to1, k)] == list(range(4, 21))
    to3 = FusionMessage("robot2", "robot3", 0, "hs_ci", [], np.zeros(0), np.zeros((0, 0)))
    assert not any(pol.arrives(to3, k) for k in range(25))


def test_the_driver_needs_no_more_of_a_member_than_the_interface():
    with pytest.raises(NotImplementedError):
        TeamDriver([TeamMember()], LostMessages(), 1).step(0)


class RuntimeMember(TeamMember):
    """A fusion node's RobotRuntime fed a simulated recording: step k's measurements (row k) stamped
    t_{k+1}, processed at t_{k+1} + latency; its protocol applies the drop draw."""

    def __init__(self, rt, rec):
        self.rt, self.name, self.rec, self.records = rt, rt.robot, rec, []

    def step(self, k):
        rt = self.rt
        for i, m in enumerate(self.rec.measurements[self.name][k]):
            rt.queue_measurement(rt.step_time(k + 1), "sim", 100 * k + i, m)
        return rt.tick(rt.step_time(k + 1) + rt.latency)[0]

    def receive(self, msg, k):
        return self.rt.on_fusion_message(msg, self.rt.step_time(k + 1) + self.rt.latency)

    def acknowledge(self, msg, arrived, reply, k):
        if reply is not None:
            self.rt.on_ack(reply, self.rt.step_time(k + 1) + self.rt.latency)

    def record(self, k):
        self.records += self.rt.take_finished()


@pytest.mark.parametrize("rule", ["hs_cf", "hs_ci"])
def test_the_driver_over_fusion_node_runtimes_equals_the_offline_runner(rule):
    """The same loop over RobotRuntime members (the node's protocol drawing with the seed) and over
    engine agents (run_team, SeededDelivery with the seed): the same estimates, bit for bit, and
    the same messages dropped."""
    sc = load_scenario(CHAIN)   # no control inputs: the runtime predicts without them
    rec = simulate(sc, 6, steps=30)
    res = run_team(sc, rec, rule=rule, success_prob=0.5, seed=6)
    members = [RuntimeMember(RobotRuntime(sc, r, rule=rule, success_prob=0.5, seed=6), rec) for r in sc.robots]
    TeamDriver(members, LostMessages(), rec.steps).run()
    for m in members:
        m.rt.flush()
        m.records += m.rt.take_finished()
        offline = res.records(m.name, sc.dt)
        online = [e for e in m.records if e.step >= 1]
        assert np.shares_memory(offline[3].cov, res.joint_cov[m.name])   # a view of the run's arrays
        assert [e.step for e in online] == [e.step for e in offline] == list(range(1, rec.steps + 1))
        for a, b in zip(online, offline):
            assert a.variables == b.variables
            np.testing.assert_array_equal(a.mean, b.mean, err_msg="%s %d" % (m.name, a.step))
            np.testing.assert_array_equal(a.cov, b.cov, err_msg="%s %d" % (m.name, a.step))
            assert a.deflation == b.deflation
        for nb in m.rt.agent.links:
            assert m.rt.links[nb]["dropped"] == rec.steps - int(res.delivery[(nb, m.name)].sum())


def test_steps_far_from_zero_are_indexed_from_the_first():
    """A bag's steps count on the team's time grid (1.8e10 for an epoch start): the arrays hold only
    the steps driven."""
    log = []
    drv = TeamDriver([Logged("a", ["b"], log), Logged("b", ["a"], log)], LostMessages([(("a", "b"), 18 * 10 ** 9 + 1)]),
                     2, first=18 * 10 ** 9)
    drv.run()
    assert drv.delivered[("a", "b")].tolist() == [True, False] and drv.step_time["a"].shape == (2,)
    assert [e[2] for e in log if e[0] == "step" and e[1] == "a"] == [18 * 10 ** 9, 18 * 10 ** 9 + 1]
    with pytest.raises(IndexError):
        drv.step(18 * 10 ** 9 + 2)
