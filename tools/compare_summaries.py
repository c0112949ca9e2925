#!/usr/bin/env python3
"""Compare two ``summary.json`` (or ``losssweep.json``) files: every number equal to a relative
tolerance, everything else (keys, strings, booleans, integers, None) exactly.

Used to check that an engine optimization changed no result (issue 28: Monte Carlo summaries
equal to 1e-12 relative for the same seeds)::

    tools/compare_summaries.py out/old/summary.json out/new/summary.json [--rtol 1e-12]

Exit status 0 when equal, 1 with the first differences listed otherwise.
"""
import argparse
import json
import math
import sys


def differences(a, b, rtol, path=""):
    """The paths where ``a`` and ``b`` differ: numbers beyond ``rtol`` relative, anything else at all.

    Parameters
    ----------
    a, b : object
        Parsed JSON values.
    rtol : float
        Relative tolerance of floats: ``|a - b| <= rtol * max(|a|, |b|)``; NaNs equal each other.
    path : str
        Where ``a`` and ``b`` sit (for the messages).

    Yields
    ------
    str
        One line per difference.
    """
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                yield "%s/%s: only in %s" % (path, k, "the first" if k in a else "the second")
            else:
                yield from differences(a[k], b[k], rtol, "%s/%s" % (path, k))
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            yield "%s: lengths %d and %d" % (path, len(a), len(b))
        for i, (x, y) in enumerate(zip(a, b)):
            yield from differences(x, y, rtol, "%s[%d]" % (path, i))
    elif isinstance(a, float) or isinstance(b, float):
        if isinstance(a, bool) or isinstance(b, bool) or not isinstance(a, (int, float)) \
                or not isinstance(b, (int, float)):
            yield "%s: %r and %r" % (path, a, b)
        elif math.isnan(a) or math.isnan(b):
            if not (math.isnan(a) and math.isnan(b)):
                yield "%s: %r and %r" % (path, a, b)
        elif abs(a - b) > rtol * max(abs(a), abs(b)):
            yield "%s: %r and %r (relative %.3g)" % (path, a, b, abs(a - b) / max(abs(a), abs(b)))
    elif type(a) is not type(b) or a != b:
        yield "%s: %r and %r" % (path, a, b)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("first")
    p.add_argument("second")
    p.add_argument("--rtol", type=float, default=1e-12, help="relative tolerance of numbers (default %(default)g)")
    a = p.parse_args(argv)
    with open(a.first) as f:
        x = json.load(f)
    with open(a.second) as f:
        y = json.load(f)
    diffs = list(differences(x, y, a.rtol))
    for d in diffs[:20]:
        print(d)
    if diffs:
        print("%d differences beyond rtol %g (%d shown)" % (len(diffs), a.rtol, min(20, len(diffs))))
        return 1
    print("equal to rtol %g: %s and %s" % (a.rtol, a.first, a.second))
    return 0


if __name__ == "__main__":
    sys.exit(main())
