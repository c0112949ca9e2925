"""Tiny helpers to validate nested YAML data with errors that name the key path."""
import difflib

import numpy as np

from ..engine.errors import FgddfError
from ..engine.linalg import is_psd_spectrum, is_symmetric


class ScenarioError(FgddfError, ValueError):
    """A scenario file is invalid; ``path`` is the key path (``robots.robot1.sensors[0].R``)."""

    def __init__(self, path, message):
        self.path = path
        super().__init__("%s: %s" % (path or "<root>", message))


def range_problem(v, low=None, high=None, low_open=False):
    """Why the number ``v`` is not finite or outside ``[low, high]`` (``(low, high]`` with
    ``low_open``), or None: the range check of scenario keys and node settings."""
    if not np.isfinite(v):
        return "must be finite, got %r" % (v,)
    if low is not None and (v < low or (low_open and v == low)):
        return "must be %s %r, got %r" % (">" if low_open else ">=", low, v)
    if high is not None and v > high:
        return "must be <= %r, got %r" % (high, v)
    return None


def join(path, key):
    """Key path of ``key`` under ``path`` (``a.b``, ``a[3]``)."""
    if isinstance(key, int):
        return "%s[%d]" % (path, key)
    return "%s.%s" % (path, key) if path else str(key)


class Node:
    """A mapping from the YAML file, read with key-path-aware accessors.

    Every key that is read is remembered; :meth:`done` reports unknown keys, so a
    typo (``sucess_prob``) is an error, not a silently ignored setting.
    """

    def __init__(self, data, path):
        if not isinstance(data, dict):
            raise ScenarioError(path, "expected a mapping, got %s" % type(data).__name__)
        for k in data:
            if not isinstance(k, str):
                raise ScenarioError(path, "keys must be strings, got %r" % (k,))
        self.data = data
        self.path = path
        self.seen = set()

    def has(self, key):
        return key in self.data

    def raw(self, key, default=None, required=False):
        self.seen.add(key)
        if key not in self.data:
            if required:
                unread = sorted(k for k in set(self.data) - self.seen if isinstance(k, str))
                close = difflib.get_close_matches(key, unread, n=1, cutoff=0.6)
                raise ScenarioError(join(self.path, key), "required key is missing" +
                                    (" (is %r a misspelling of it?)" % close[0] if close else ""))
            return default
        return self.data[key]

    def node(self, key, required=True):
        v = self.raw(key, None if not required else None, required)
        if v is None:
            return None if not required else Node({}, join(self.path, key))
        return Node(v, join(self.path, key))

    def string(self, key, default=None, required=False, choices=None):
        v = self.raw(key, default, required)
        if v is None:
            return v
        if not isinstance(v, str):
            raise ScenarioError(join(self.path, key), "expected a string, got %r" % (v,))
        if choices is not None and v not in choices:
            raise ScenarioError(join(self.path, key), "unknown value %r (known: %s)"
                                % (v, ", ".join(sorted(choices))))
        return v

    def number(self, key, default=None, required=False, low=None, high=None, low_open=False,
               integer=False):
        v = self.raw(key, default, required)
        if v is None:
            return v
        p = join(self.path, key)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            hint = ""
            if isinstance(v, str):
                try:
                    float(v)
                    hint = " (YAML 1.1 reads an exponent without a sign as text: write 1.0e+12, not 1.0e12)"
                except ValueError:
                    pass
            raise ScenarioError(p, "expected a number, got %r%s" % (v, hint))
        if integer and int(v) != v:
            raise ScenarioError(p, "expected an integer, got %r" % (v,))
        problem = range_problem(v, low, high, low_open)
        if problem:
            raise ScenarioError(p, problem)
        return int(v) if integer else float(v)

    def boolean(self, key, default=None):
        v = self.raw(key, default)
        if v is not None and not isinstance(v, bool):
            raise ScenarioError(join(self.path, key), "expected true or false, got %r" % (v,))
        return v

    def seq(self, key, required=True, default=None):
        v = self.raw(key, default, required)
        if v is None:
            return v
        if not isinstance(v, list):
            raise ScenarioError(join(self.path, key), "expected a list, got %r" % (v,))
        return v

    def done(self):
        unknown = sorted(set(self.data) - self.seen)
        if unknown:
            raise ScenarioError(join(self.path, unknown[0]), "unknown key (known here: %s)"
                                % ", ".join(sorted(self.seen)))


def vector(value, n, path):
    """A finite float vector of length ``n`` (a scalar is repeated)."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        a = np.full(n, float(value))
    else:
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ScenarioError(path, "expected a list of %d numbers, got %r" % (n, value))
    if a.shape != (n,):
        raise ScenarioError(path, "expected %d numbers, got shape %s" % (n, a.shape))
    if not np.isfinite(a).all():
        raise ScenarioError(path, "values must be finite")
    return a


def matrix(value, n, path, spd=True, psd=False):
    """An ``n x n`` covariance from a scalar (times I), a diagonal list, or a full matrix.

    Validated symmetric and positive definite (``spd``) or semi-definite (``psd``).
    """
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        M = float(value) * np.eye(n)
    else:
        try:
            a = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ScenarioError(path, "expected a number, a list of %d or a %dx%d matrix" % (n, n, n))
        if a.shape == (n,):
            M = np.diag(a)
        elif a.shape == (n, n):
            M = a
        else:
            raise ScenarioError(path, "expected a number, %d diagonal entries or a %dx%d matrix, "
                                "got shape %s (wrong block width?)" % (n, n, n, a.shape))
    if not np.isfinite(M).all():
        raise ScenarioError(path, "values must be finite")
    if not is_symmetric(M):
        raise ScenarioError(path, "matrix is not symmetric")
    w = np.linalg.eigvalsh(M)
    if spd and not psd and w.min() <= 0:
        raise ScenarioError(path, "matrix is not positive definite (smallest eigenvalue %.3g)" % w.min())
    if psd and not is_psd_spectrum(w):
        raise ScenarioError(path, "matrix is not positive semi-definite (smallest eigenvalue %.3g)"
                            % w.min())
    return M
