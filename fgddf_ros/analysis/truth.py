"""Ground truth for evaluating recorded runs: where it comes from and how it is looked up.

A target's truth is a time series of planar positions named either by the target's
variable name (``T3``) or by its motion-capture body (the scenario's ``vicon.bodies``,
e.g. ``target3``); names are matched exactly. Biases are true by definition of the
scenario (``variables.<S>.truth``). Sources:

* the motion-capture topics ``<prefix>/<body>/pose`` inside the evaluated bag (default);
* ``--truth FILE``: a CSV with the header ``time,name,x,y`` (one row per pose), a JSON
  list of ``{"time": t, "name": n, "x": x, "y": y}`` or a JSON object
  ``{name: [[t, x, y], ...]}``, or a second ROS 1 bag with the motion-capture topics.

Times are seconds of ROS time (the estimates' stamps); a truth sample is used for an
estimate when it lies within :data:`MATCH_TOL` of the estimate's stamp.
"""
import csv
import json
import os

import numpy as np

from .bagio import BagError, read_bag

#: largest gap [s] between an estimate's stamp and the truth sample used for it
MATCH_TOL = 1e-3


class TruthError(BagError):
    """A truth file cannot be read; the message names the file and the row or key."""


class Truth:
    """Position series by name: ``series[name] = (stamps (N,), xy (N, 2))``, sorted in time.

    Parameters
    ----------
    series : dict str -> (array, array)
    source : str
        Where the series came from (for messages).
    """

    def __init__(self, series, source):
        self.series = {}
        for name, (t, xy) in series.items():
            t = np.asarray(t, dtype=float)
            xy = np.asarray(xy, dtype=float).reshape(len(t), 2)
            order = np.argsort(t, kind="stable")
            self.series[name] = (t[order], xy[order])
        self.source = source

    def __bool__(self):
        return bool(self.series)

    def names(self):
        return sorted(self.series)

    def lookup(self, sc, v):
        """The series of target ``v``: by variable name, else by its motion-capture body (a robot's
        pose: its robot's ``vicon_body``, the position only); None if neither."""
        if v.name in self.series:
            return self.series[v.name]
        body = sc.vicon.bodies.get(v)
        if body is not None and body in self.series:
            return self.series[body]
        if v.kind.value == "pose":   # a robot's pose: its own body's
            own = next((rb.vicon_body for rb in sc.robots.values() if v in rb.variables and rb.vicon_body), None)
            return self.series.get(own) if own is not None else None
        return None

    def at(self, sc, v, stamps):
        """Positions of ``v`` at ``stamps`` (NaN where no sample is within MATCH_TOL); None if ``v``
        has no truth. Biases: the scenario's true value."""
        stamps = np.asarray(stamps, dtype=float)
        if v.kind.value == "bias":
            tv = sc.specs[v].truth
            return np.tile(tv, (len(stamps), 1)) if tv is not None else None
        s = self.lookup(sc, v)
        if s is None or len(s[0]) == 0:
            return None
        t, xy = s
        if len(t) == 1:
            near = np.zeros(len(stamps), dtype=int)
        else:
            idx = np.clip(np.searchsorted(t, stamps), 1, len(t) - 1)
            near = np.where(np.abs(t[idx - 1] - stamps) < np.abs(t[idx] - stamps), idx - 1, idx)
        out = xy[near].copy()
        out[np.abs(t[near] - stamps) > MATCH_TOL] = np.nan
        return out


def from_bag_data(bag):
    """The truth series recorded in a decoded bag (by body name): the simulator's clean truth
    (``/mocap_truth``) when it injected motion-capture outliers, else the motion capture."""
    if bag.mocap_truth:
        return Truth(bag.mocap_truth, "simulator truth (/mocap_truth) in %s" % os.path.basename(bag.path))
    return Truth(bag.mocap, "motion capture in %s" % os.path.basename(bag.path))


def _rows_to_truth(rows, source):
    acc = {}
    for i, (t, name, x, y) in enumerate(rows):
        try:
            vals = (float(t), float(x), float(y))
        except (TypeError, ValueError):
            raise TruthError("%s: entry %d: time, x and y must be numbers, got %r" % (source, i + 1, (t, x, y)))
        if not np.isfinite(vals).all():
            raise TruthError("%s: entry %d: non-finite value %r" % (source, i + 1, vals))
        if not isinstance(name, str) or not name:
            raise TruthError("%s: entry %d: name must be a non-empty string, got %r" % (source, i + 1, name))
        acc.setdefault(name, []).append(vals)
    if not acc:
        raise TruthError("%s holds no truth samples" % source)
    return Truth({n: (np.array([r[0] for r in v]), np.array([r[1:] for r in v])) for n, v in acc.items()},
                 source)


def _read_csv(path):
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        need = ("time", "name", "x", "y")
        missing = [k for k in need if k not in (reader.fieldnames or [])]
        if missing:
            raise TruthError("%s: CSV header must have columns time,name,x,y; missing %s (header: %s)"
                             % (path, ", ".join(missing), ",".join(reader.fieldnames or [])))
        return _rows_to_truth([(r["time"], r["name"], r["x"], r["y"]) for r in reader], path)


def _read_json(path):
    try:
        with open(path) as f:
            data = json.load(f)
    except ValueError as e:
        raise TruthError("%s: not valid JSON: %s" % (path, e))
    rows = []
    if isinstance(data, list):
        for i, r in enumerate(data):
            if not isinstance(r, dict) or any(k not in r for k in ("time", "name", "x", "y")):
                raise TruthError("%s: entry %d must be an object with time, name, x, y" % (path, i + 1))
            rows.append((r["time"], r["name"], r["x"], r["y"]))
    elif isinstance(data, dict):
        for name, samples in data.items():
            if not isinstance(samples, list):
                raise TruthError("%s: %r must map to a list of [time, x, y]" % (path, name))
            for s in samples:
                if not isinstance(s, (list, tuple)) or len(s) != 3:
                    raise TruthError("%s: %r: each sample must be [time, x, y], got %r" % (path, name, s))
                rows.append((s[0], name, s[1], s[2]))
    else:
        raise TruthError("%s: expected a JSON list of samples or an object of series" % path)
    return _rows_to_truth(rows, path)


def load_truth(path):
    """A :class:`Truth` from a CSV, JSON or bag file (chosen by extension)."""
    if not os.path.exists(path):
        raise TruthError("truth file %s does not exist" % path)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".csv":
        return _read_csv(path)
    if ext == ".json":
        return _read_json(path)
    if ext == ".bag":
        bag = read_bag(path, require_estimates=False, require_fgddf=False)
        t = from_bag_data(bag)
        if not t:
            raise TruthError("truth bag %s has no motion-capture topics <prefix>/<body>/pose "
                             "(geometry_msgs/PoseStamped); topics: %s" % (path, ", ".join(sorted(bag.topics))))
        return t
    raise TruthError("truth file %s: unknown format %r (use .csv, .json or .bag)" % (path, ext))
