"""The fusion message's wire format: the fields that carry the sender's marginal after its previous
step, and what the HMAC covers."""
import numpy as np
import pytest


def test_the_wire_carries_the_marginal_after_the_previous_step_and_the_hmac_covers_it():
    """``prev_after_information_*`` of ``fgddf_ros/FusionMessage``: decoded into
    ``Header.prev_after`` when present (None in older bags, without the fields), sizes checked;
    the canonical bytes of the HMAC cover it, and a message without it signs as before."""
    from types import SimpleNamespace
    from fgddf_ros.engine import MessageError
    from fgddf_ros.runtime import auth, wire
    stamp = SimpleNamespace(sec=5, nanosec=0)
    base = dict(header=SimpleNamespace(stamp=stamp), sender="robot2", recipient="robot1", seq=3, step=7,
                rule="hs_cf", variables=["T3"], dims=[2], information_vector=[1.0, 2.0],
                information_matrix=[2.0, 0.5, 0.5, 3.0], prev_mode=2, prev_clean=False, incarnation=11,
                peer_incarnation=12)
    old = wire.decode_fusion(SimpleNamespace(**base))
    assert old.header.prev_after is None
    new = wire.decode_fusion(SimpleNamespace(prev_after_information_vector=[0.5, 0.25],
                                             prev_after_information_matrix=[1.0, 0.0, 0.0, 1.5], **base))
    np.testing.assert_array_equal(new.header.prev_after[0], [0.5, 0.25])
    np.testing.assert_array_equal(new.header.prev_after[1], [[1.0, 0.0], [0.0, 1.5]])
    for bad in ({"prev_after_information_vector": [0.5], "prev_after_information_matrix": [1.0, 0, 0, 1]},
                {"prev_after_information_vector": [0.5, 0.2], "prev_after_information_matrix": [1.0]}):
        with pytest.raises(MessageError) as e:
            wire.decode_fusion(SimpleNamespace(**dict(base, **bad)))
        assert e.value.reason == "wrong_dims"
    args = ("robot2", "robot1", 3, 7, "hs_cf", ["T3"], [2], 5.0, np.array([1.0, 2.0]), np.eye(2), (11, 2, 0, 12))
    plain = auth.fusion_bytes(*args)
    assert auth.fusion_bytes(*args, after_zeta=(), after_Lambda=()) == plain
    with_after = auth.fusion_bytes(*args, after_zeta=np.array([0.5, 0.25]), after_Lambda=np.eye(2))
    assert with_after != plain
    assert with_after != auth.fusion_bytes(*args, after_zeta=np.array([0.5, 0.26]), after_Lambda=np.eye(2))
