"""Agent API: message validation and rejection counting, phases, estimates, and the
engine's independence from ROS."""
import os
import subprocess
import sys

import numpy as np
import pytest

from fgddf_ros.engine import FusionMessage, MessageError, PhaseError
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.sim.recording import simulate

from conftest import CONFIG, NO_ROS_PRELUDE, ROOT

HW = os.path.join(CONFIG, "hardware_2r5t.yaml")


@pytest.fixture
def pair():
    sc = load_scenario(HW)
    rec = simulate(sc, 2, steps=5)
    a, b = sc.make_agent("robot1"), sc.make_agent("robot2")
    for ag, r in ((a, "robot1"), (b, "robot2")):
        ag.predict()
        ag.update(rec.measurements[r][0])
    return sc, a, b


def _tampered(msg, **kw):
    f = dict(sender=msg.sender, recipient=msg.recipient, step=msg.step, rule=msg.rule,
             variables=msg.variables, zeta=msg.zeta.copy(), Lambda=msg.Lambda.copy(), seq=msg.seq)
    f.update(kw)
    return FusionMessage(**f)


def _bad_messages(sc, good):
    n = len(good.zeta)
    L_asym = good.Lambda.copy()
    L_asym[0, 1] += 1.0
    L_nan = good.Lambda.copy()
    L_nan[2, 2] = np.nan
    return {
        "unknown_sender": _tampered(good, sender="robot9"),
        "wrong_recipient": _tampered(good, recipient="robot2"),
        "wrong_rule": _tampered(good, rule="hs_ci"),
        "stale": _tampered(good, step=good.step - 1),
        "future": _tampered(good, step=good.step + 1),
        "unknown_variable": _tampered(good, variables=(sc.variable("T1"),)),
        "wrong_dims": _tampered(good, zeta=np.zeros(n + 1)),
        "non_finite": _tampered(good, Lambda=L_nan),
        "not_symmetric": _tampered(good, Lambda=L_asym),
        "not_positive_definite": _tampered(good, Lambda=-1e6 * np.eye(n), zeta=np.zeros(n)),
    }


def test_bad_messages_are_rejected_counted_and_change_nothing(pair):
    sc, a, b = pair
    good = b.outgoing("robot1")
    before = a.information()
    for reason, msg in _bad_messages(sc, good).items():
        with pytest.raises(MessageError) as e:
            a.receive(msg)
        assert e.value.reason == reason
        assert a.information().allclose(before, atol=0, rtol=0)
    d = a.diagnostics()
    counts = d["links"]["robot2"]["rejected"]
    for reason in _bad_messages(sc, good):
        expected = 1
        if reason == "unknown_sender":
            assert d["rejected_unknown_sender"][reason] == 1
            continue
        assert counts[reason] == expected, reason
    a.receive(good)                                   # the genuine message is still accepted
    with pytest.raises(MessageError) as e:
        a.receive(good)                               # ... once
    assert e.value.reason == "duplicate"
    assert a.diagnostics()["links"]["robot2"]["fused"] == 1


def test_phases_are_enforced(pair):
    sc, a, b = pair
    m = a.outgoing("robot2")
    m2 = a.outgoing("robot2", stamp=5.0)               # same message within a step (another stamp:
    assert (m2.step, m2.seq) == (m.step, m.seq) and m2.zeta is m.zeta and m2.Lambda is m.Lambda
    assert m.stamp == 0.0 and m2.stamp == 5.0         # a new object, the first one is unchanged)
    with pytest.raises(PhaseError):
        a.update(simulate(sc, 3, steps=1).measurements["robot1"][0])
    a.confirm(m, True)
    with pytest.raises(PhaseError):
        a.confirm(m, True)
    a.predict()
    with pytest.raises(PhaseError):
        a.confirm(m, False)                           # a message of an earlier step
    with pytest.raises(PhaseError):
        a.predict(to_step=a.step)


def test_hs_cf_message_is_the_senders_marginal_with_its_account(pair):
    """The message carries the sender's common marginal (oracle: Schur complement of its joint)
    and its account of the previous step; an ack changes nothing in the filter."""
    sc, a, b = pair
    T3 = sc.variable("T3")
    info = a.information()
    m = a.outgoing("robot2")
    np.testing.assert_allclose(m.Lambda, info.marginal([T3]).Lambda, rtol=1e-10)
    assert m.header.incarnation == 0 and m.header.prev_mode == 0   # nothing exchanged before
    version = a.filter.version
    a.confirm(m, False)
    assert a.filter.version == version


def test_estimates_by_variable_and_by_exact_name(pair):
    sc, a, b = pair
    mu, cov = a.estimate("T3")
    mu2, cov2 = a.estimate(sc.variable("T3"))
    np.testing.assert_array_equal(mu, mu2)
    assert cov.shape == (4, 4) and np.allclose(cov, cov.T)
    with pytest.raises(Exception, match="'T'"):
        a.estimate("T")
    assert set(a.estimates()) == {"T1", "T2", "T3", "S1"}


def test_predict_several_steps_at_once(pair):
    sc, a, b = pair
    a.predict(to_step=a.step + 3)
    assert a.step == 4


def test_engine_imports_and_runs_without_rospy():
    """Import the engine, scenario and simulation while any import of ROS modules fails."""
    code = NO_ROS_PRELUDE + r"""
import fgddf_ros.engine, fgddf_ros.scenario.loader, fgddf_ros.sim.recording, fgddf_ros.sim.team
from fgddf_ros.scenario.loader import load_scenario
from fgddf_ros.sim.recording import simulate
from fgddf_ros.sim.team import run_team
sc = load_scenario(sys.argv[1])
res = run_team(sc, simulate(sc, 0, steps=5))
assert not [m for m in sys.modules if m.split('.')[0] in ('rospy', 'genpy', 'rosgraph')]
print('ok', len(res.lam))
"""
    out = subprocess.run([sys.executable, "-c", code, HW], capture_output=True, text=True,
                         cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok 2"


def test_a_bad_marginal_after_the_previous_step_is_rejected_counted_and_changes_nothing(pair):
    """``Header.prev_after`` (the sender's marginal after its previous step, hs_cf's union rule) is
    checked as the message's own arrays are: shapes, finiteness, symmetry, bounds."""
    from fgddf_ros.engine.channel import Header
    sc, a, b = pair
    good = b.outgoing("robot1")
    n = len(good.zeta)
    asym = good.Lambda.copy()
    asym[0, 1] += 1.0
    cases = {"wrong_dims": (np.zeros(n + 1), good.Lambda), "non_finite": (good.zeta, good.Lambda * np.nan),
             "not_symmetric": (good.zeta, asym), "out_of_bounds": (good.zeta, good.Lambda * 1e300)}
    before = a.information()
    for reason, after in cases.items():
        msg = FusionMessage(good.sender, good.recipient, good.step, good.rule, good.variables, good.zeta,
                            good.Lambda, seq=good.seq, header=Header(0, False, 0, 0, after))
        with pytest.raises(MessageError) as e:
            a.receive(msg)
        assert e.value.reason == reason and "after the previous step" in str(e.value), (reason, str(e.value))
        assert a.information().allclose(before, atol=0, rtol=0)
        assert a.diagnostics()["links"]["robot2"]["rejected"][reason] == 1
    a.receive(good)
