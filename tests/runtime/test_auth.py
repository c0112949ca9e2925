"""The authentication verdict (fgddf_ros.runtime.auth.Authenticator), against Python's hmac as
the oracle: the publisher check, the team key, and what is built when."""
import hashlib
import hmac

from fgddf_ros.runtime.auth import Authenticator

KEY = b"0123456789abcdef-team"


def test_the_publisher_and_the_key_decide_and_bytes_are_built_only_with_a_key():
    data = b"fusion|robot1|robot2|7"
    tag = hmac.new(KEY, data, hashlib.sha256).digest()
    a = Authenticator(KEY, check_publisher=True, publisher_pattern="/{robot}/fusion")
    assert a.publisher_of("robot1") == "/robot1/fusion"
    assert a.genuine("/robot1/fusion", "robot1", data, tag)
    assert not a.genuine("/robot2/fusion", "robot1", data, tag)        # another robot's node
    assert not a.genuine(None, "robot1", data, tag)                    # no connection header
    assert not a.genuine("/robot1/fusion", "robot1", data + b"x", tag)  # altered content
    assert not a.genuine("/robot1/fusion", "robot1", data, tag[:-1] + bytes([tag[-1] ^ 1]))
    assert a.sign(data) == tag and a.sign(lambda: data) == tag
    # without the publisher check any caller id passes, the key still decides
    b = Authenticator(KEY, check_publisher=False)
    assert b.genuine("/flood", "robot1", data, tag) and not b.genuine("/flood", "robot1", data, b"\0" * 32)
    # without a key nothing is signed or checked, and the canonical bytes are never built
    built = []

    def lazy():
        built.append(1)
        return data
    c = Authenticator(None, check_publisher=True)
    assert c.sign(lazy) == b"" and c.genuine("/robot1/fusion", "robot1", lazy, b"") and built == []
    assert not c.genuine("/robot9/fusion", "robot1", lazy, b"")
