"""Team-key authentication of fusion messages and acks (HMAC-SHA256, Python's ``hmac``).

With a team key (a file of at least 16 bytes that only the robots hold; the path is a
parameter, the key itself never appears in a launch file or a bag), every fusion message
and ack carries ``auth = HMAC-SHA256(key, canonical bytes)`` over its header fields and
arrays. A message that fails the check is ``unauthenticated``: counted, never acked, never
fused. What this protects against and what not: docs/ros.md, "Integrity".

The canonical bytes are built from field values only (no ROS serialization), so the
sender and receiver agree whatever client library they use: the kind of message, then
each field as ``len:value`` (strings UTF-8, integers decimal, the stamp in integer
nanoseconds, arrays as little-endian float64).
"""
import hashlib
import hmac
import os

import numpy as np

from ..engine.errors import InputError

#: shortest accepted team key [bytes]
MIN_KEY_BYTES = 16


class TeamKeyError(InputError):
    """The team key file is missing, unreadable or too short; the message names the file."""

    reason = "team_key"


def load_team_key(path):
    """The key bytes of file ``path`` (surrounding whitespace stripped)."""
    if not os.path.isfile(path):
        raise TeamKeyError("team key file %s does not exist" % path)
    try:
        with open(path, "rb") as f:
            key = f.read().strip()
    except OSError as e:
        raise TeamKeyError("team key file %s cannot be read: %s" % (path, e))
    if len(key) < MIN_KEY_BYTES:
        raise TeamKeyError("team key file %s holds %d bytes; at least %d are needed"
                           % (path, len(key), MIN_KEY_BYTES))
    return key


def _field(x):
    if isinstance(x, bytes):
        b = x
    elif isinstance(x, str):
        b = x.encode("utf-8")
    elif isinstance(x, np.ndarray):
        b = np.ascontiguousarray(x, dtype="<f8").tobytes()
    else:
        b = str(int(x)).encode("ascii")
    return str(len(b)).encode("ascii") + b":" + b


def _nanoseconds(stamp):
    return int(round(float(stamp) * 1e9))


def fusion_bytes(sender, recipient, seq, step, rule, names, dims, stamp, zeta, Lambda, account=(0, 0, 0, 0),
                 after_zeta=(), after_Lambda=()):
    """Canonical bytes of a fusion message (``account``: incarnation, prev_mode, prev_clean, peer_incarnation;
    ``after_*``: the sender's marginal after its previous step, covered when present)."""
    parts = [b"fgddf/FusionMessage", sender, recipient, seq, step, rule] + [int(x) for x in account] + \
        [len(names)] + list(names) + \
        [len(dims)] + [int(d) for d in dims] + [_nanoseconds(stamp), np.asarray(zeta, dtype=float),
                                                np.asarray(Lambda, dtype=float)]
    if len(after_zeta) or len(after_Lambda):   # (a message without it signs as before)
        parts += [b"prev_after", np.asarray(after_zeta, dtype=float), np.asarray(after_Lambda, dtype=float)]
    return b"".join(_field(p) for p in parts)


def ack_bytes(sender, recipient, step, seq, fused, reason, stamp):
    """Canonical bytes of an ack."""
    parts = [b"fgddf/FusionAck", sender, recipient, step, seq, int(bool(fused)), reason, _nanoseconds(stamp)]
    return b"".join(_field(p) for p in parts)


def sign(key, data):
    """``HMAC-SHA256(key, data)`` (32 bytes)."""
    return hmac.new(key, data, hashlib.sha256).digest()


def verify(key, data, tag):
    """Whether ``tag`` is the HMAC of ``data`` (constant-time comparison)."""
    return hmac.compare_digest(sign(key, data), bytes(tag))


class Authenticator:
    """A robot's verdict on who sent a fusion message, an ack or settings (no ROS).

    Two checks, each optional:

    * the publisher: with ``check_publisher``, a message claiming sender ``R`` counts only when
      the node that published it (the connection header's caller id) is
      ``publisher_pattern`` with ``R`` filled in (``/{robot}/fusion``: ``/robot1/fusion``);
    * the team key: with ``key``, its HMAC (:func:`verify` of the message's canonical bytes).

    Parameters
    ----------
    key : bytes or None
        The team key (:func:`load_team_key`); None: messages are neither signed nor checked.
    check_publisher : bool
        Whether the publisher's caller id is checked.
    publisher_pattern : str
        The caller id of robot ``{robot}``'s fusion node.
    """

    def __init__(self, key=None, check_publisher=True, publisher_pattern="/{robot}/fusion"):
        self.key = key
        self.check_publisher = bool(check_publisher)
        self.publisher_pattern = str(publisher_pattern)

    def publisher_of(self, robot):
        """The caller id expected of ``robot``'s fusion node."""
        return self.publisher_pattern.format(robot=robot)

    def publisher_ok(self, caller, sender):
        """Whether caller id ``caller`` may speak for ``sender`` (always, without the check)."""
        return not self.check_publisher or caller == self.publisher_of(sender)

    def genuine(self, caller, sender, data, tag):
        """Whether a message of canonical bytes ``data`` and HMAC ``tag``, published by ``caller``,
        is ``sender``'s: the publisher check, then the team key's (``data`` may be a callable that
        builds the bytes: they are built only when a key is set)."""
        if not self.publisher_ok(caller, sender):
            return False
        if self.key is None:
            return True
        return verify(self.key, data() if callable(data) else data, tag)

    def sign(self, data):
        """The ``auth`` field of a message of canonical bytes ``data`` (empty without a key; ``data``
        may be a callable, called only when a key is set)."""
        if self.key is None:
            return b""
        return sign(self.key, data() if callable(data) else data)
