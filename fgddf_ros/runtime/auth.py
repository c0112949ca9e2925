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
