"""Independent oracles shared by several test modules (never the code under test)."""
import math

import numpy as np


class OracleKF:
    """Covariance-form Kalman filter over a list of variable names (targets 4, biases 2)."""

    def __init__(self, raw, names):
        self.names = names
        dims = [4 if raw["variables"][n]["kind"] == "target" else 2 for n in names]
        self.off = dict(zip(names, np.cumsum([0] + dims[:-1])))
        self.dim = dict(zip(names, dims))
        n = sum(dims)
        dt = raw["scenario"]["dt"]
        q = raw["models"]["target_ncv"]["Q"]
        self.F, self.Q = np.eye(n), np.zeros((n, n))
        self.x, self.P = np.zeros(n), np.zeros((n, n))
        for name, d in zip(names, dims):
            o = self.off[name]
            pr = raw["variables"][name]["prior"]
            self.x[o:o + d] = pr["mean"]
            self.P[o:o + d, o:o + d] = pr["cov"] * np.eye(d)
            if d == 4:
                self.F[o:o + 4, o:o + 4] = [[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1]]
                self.Q[o:o + 4, o:o + 4] = q * np.eye(4)

    def predict(self):
        self.x = self.F @ self.x
        self.P = self.F @ self.P @ self.F.T + self.Q

    def update(self, sensor, z):
        n = len(self.x)
        H = np.zeros((2, n))
        ob = self.off[sensor["bias"]]
        H[:, ob:ob + 2] = np.eye(2)
        if sensor["type"] == "biased_position":
            ot = self.off[sensor["target"]]
            H[0, ot], H[1, ot + 2] = 1.0, 1.0
        R = np.diag(sensor["R"])
        S = H @ self.P @ H.T + R
        K = self.P @ H.T @ np.linalg.inv(S)
        self.x = self.x + K @ (z - H @ self.x)
        I_KH = np.eye(n) - K @ H
        self.P = I_KH @ self.P @ I_KH.T + K @ R @ K.T

    def get(self, name):
        o, d = self.off[name], self.dim[name]
        return self.x[o:o + d].copy(), self.P[o:o + d, o:o + d].copy()

    def block(self, names):
        """Mean and joint covariance of ``names`` (in that order)."""
        idx = np.concatenate([np.arange(self.off[n], self.off[n] + self.dim[n]) for n in names])
        return self.x[idx].copy(), self.P[np.ix_(idx, idx)].copy()

    def add_prior(self, raw, name):
        """Condition on the prior of ``name`` as an independent observation of its whole block
        (a robot that starts or restarts brings its prior into the team)."""
        o, d = self.off[name], self.dim[name]
        pr = raw["variables"][name]["prior"]
        H = np.zeros((d, len(self.x)))
        H[:, o:o + d] = np.eye(d)
        R = pr["cov"] * np.eye(d)
        S = H @ self.P @ H.T + R
        K = self.P @ H.T @ np.linalg.inv(S)
        self.x = self.x + K @ (np.broadcast_to(pr["mean"], d) - H @ self.x)
        I_KH = np.eye(len(self.x)) - K @ H
        self.P = I_KH @ self.P @ I_KH.T + K @ R @ K.T


def sensor_of(raw, robot, m):
    """The scenario's sensor entry of a recorded measurement, with the recorded R."""
    for s in raw["robots"][robot]["sensors"]:
        names = ([s["target"]] if s["type"] == "biased_position" else []) + [s["bias"]]
        if s["type"] == m.sensor and names == list(m.variables):
            s = dict(s)
            s["R"] = np.diag(np.asarray(m.cov).reshape(2, 2)).tolist()
            return s
    raise KeyError(m.sensor)


class IncompleteRecording(AssertionError):
    """A robot used a measurement that the bag does not hold: no centralized oracle can be built."""


def team_worst_directions(bag, raw, dt):
    """Worst direction of every recorded estimate against a centralized covariance-form Kalman
    filter that knows everything the team knew:

    * the prior of each robot's variables at the step each run of its node started
      (``start_step`` of each recorded settings message: a restart is a new run);
    * at each step, every measurement a robot's node used (the recorded Estimate lists) and, for
      a step a run processed but did not record (before the recorder connected, or the steps
      before it was killed), every measurement stamped in that step (a superset: still a bound).

    Returns ``{robot: [(step, worst direction)]}``; worst direction = largest generalized
    eigenvalue of (recorded information, oracle information) on the robot's variables. Raises
    :class:`IncompleteRecording` when an estimate used a measurement the bag does not hold (the
    recorder connected late, e.g. over a lossy link).
    """
    from scipy.linalg import eigh
    robots = sorted(bag.estimates)
    recs = {r: {} for r in robots}
    for r in robots:
        for e in bag.estimates[r]:
            recs[r].setdefault(e.step, e)   # the shutdown flush repeats the current step
    starts = {r: sorted(st.start_step for st in bag.settings_history[r]) for r in robots}
    # steps each robot processed: from each run's start to the next run's start (or the end)
    last_seen = {r: max(list(recs[r]) + [m.step for (s, _), ms in bag.fusion.items() if s == r for m in ms])
                 for r in robots}
    # a key (source, seq) recurs once per run of its producer (a restarted Vicon node numbers from 1
    # again): an estimate of step k means the latest one stamped at or before t_k
    meas = {r: {} for r in robots}
    for r in robots:
        for m in sorted(bag.measurements.get(r, []), key=lambda m: m.stamp):
            meas[r].setdefault(m.key, []).append(m)

    def used(r, key, t):
        ms = [m for m in meas[r].get(key, []) if m.stamp <= t + 1e-6]
        if not ms:
            raise IncompleteRecording("%s used measurement %s #%d at %.3f, which the bag does not hold"
                                      % (r, key[0], key[1], t))
        return ms[-1]

    by_stamp = {}
    for r in robots:
        t0 = bag.settings[r].start_time
        for m in bag.measurements.get(r, []):
            # step k holds the stamps in (t_{k-1}, t_k] (the intake's rule)
            by_stamp.setdefault((r, int(math.ceil((m.stamp - t0) / dt - 1e-6))), []).append(m)
    cen = OracleKF(raw, list(raw["variables"]))
    first = min(min(v) for v in starts.values())
    last = max(last_seen.values())
    out = {r: [] for r in robots}
    for k in range(first, last + 1):
        if k > first:
            cen.predict()
        for r in robots:
            if k in starts[r] and k > first:   # at the first step the oracle's own prior is theirs
                for name in raw["robots"][r]["variables"]:
                    cen.add_prior(raw, name)
            if k in recs[r]:
                ms = [used(r, key, recs[r][k].stamp) for key in recs[r][k].measurements]
            elif starts[r][0] < k <= last_seen[r]:
                ms = by_stamp.get((r, k), [])
            else:
                ms = []
            for m in ms:
                cen.update(sensor_of(raw, r, m), m.value)
        for r in robots:
            e = recs[r].get(k)
            if e is None:
                continue
            _, Pc = cen.block(list(e.variables))
            w = eigh(np.linalg.inv(e.cov), np.linalg.inv(Pc), eigvals_only=True)
            out[r].append((k, float(w.max())))
    return out


def incomplete_measurement_steps(bag, sc):
    """(robot, step) whose recorded estimate used fewer measurements than the robot has sensors
    (irregular measurement sets: every sensor reports every step only when the machine keeps up),
    between each robot's first and last recorded steps, by step."""
    out = []
    for r in sc.robots:
        recs = {}
        for e in bag.estimates[r]:
            recs.setdefault(e.step, e)   # the shutdown flush repeats the current step
        first, last = min(recs), max(recs)
        out += [(r, k) for k, e in recs.items() if first < k < last and len(e.measurements) < len(sc.robots[r].sensors)]
    return sorted(out, key=lambda x: x[1])


def aggregator_leaves(config, status_name):
    """The analyzer paths of a diagnostic_aggregator ``analyzers:`` config that take a status of
    this name, by the GenericAnalyzer rules (``startswith``, ``contains``, ``name``: any match)."""
    out = []

    def walk(analyzers, prefix):
        for a in analyzers.values():
            path = prefix + "/" + a["path"]
            if a["type"].endswith("AnalyzerGroup"):
                walk(a.get("analyzers", {}), path)
                continue
            if any(status_name.startswith(s) for s in a.get("startswith", [])) or \
                    any(c in status_name for c in a.get("contains", [])) or status_name in a.get("name", []):
                out.append(path)
    walk(config["analyzers"], "")
    return out


def _cov(spec, d):
    c = np.asarray(spec, dtype=float)
    return c * np.eye(d) if c.ndim == 0 else (np.diag(c) if c.ndim == 1 else c)


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def wrapped(a):
    """(-pi, pi] by repeated 2 pi steps (a scalar; independent of the engine's fmod/mod)."""
    while a > math.pi:
        a -= 2 * math.pi
    while a <= -math.pi:
        a += 2 * math.pi
    return a


class OracleEKF:
    """Covariance-form iterated EKF over every variable of a nonlinear scenario (written from the
    scenario's raw YAML): unicycle poses [x, y, theta] driven by given controls [v, omega] with their
    covariance (x+ = x + v cos(th) dt, ..., P+ = F P F^T + G M G^T + Q), constant-velocity targets
    [x, xd, y, yd], range-bearing measurements to known landmarks and to target positions. The update
    relinearizes at the updated mean (Gauss-Newton) up to ``max_iterations`` times while the mean moves
    more than ``tolerance``."""

    def __init__(self, raw):
        self.raw = raw
        self.names = list(raw["variables"])
        self.dt = float(raw["scenario"]["dt"])
        dims, kinds = [], {}
        for n in self.names:
            spec = raw["variables"][n]
            model = raw["models"][spec["dynamics"]] if isinstance(spec["dynamics"], str) else spec["dynamics"]
            kinds[n] = model["type"]
            dims.append({"unicycle": 3, "constant_velocity": 4}[model["type"]])
        self.kind = kinds
        self.off = dict(zip(self.names, np.cumsum([0] + dims[:-1])))
        self.dim = dict(zip(self.names, dims))
        N = sum(dims)
        self.x, self.P, self.Q = np.zeros(N), np.zeros((N, N)), np.zeros((N, N))
        for n in self.names:
            spec = raw["variables"][n]
            model = raw["models"][spec["dynamics"]] if isinstance(spec["dynamics"], str) else spec["dynamics"]
            o, d = self.off[n], self.dim[n]
            m = np.asarray(spec["prior"]["mean"], dtype=float)
            self.x[o:o + d] = m if m.ndim else m * np.ones(d)
            self.P[o:o + d, o:o + d] = _cov(spec["prior"]["cov"], d)
            self.Q[o:o + d, o:o + d] = _cov(model["Q"], d)
        flt = raw.get("filter", {})
        self.max_iter, self.tol = int(flt.get("max_iterations", 1)), float(flt.get("tolerance", 1e-3))

    def s(self, n):
        return slice(self.off[n], self.off[n] + self.dim[n])

    def predict(self, controls):
        """``controls``: {pose name: (u (2,), M (2, 2))}; every unicycle pose needs one."""
        dt, N = self.dt, self.x.size
        F, G = np.eye(N), np.zeros((N, N))
        x = self.x.copy()
        for n in self.names:
            o = self.off[n]
            if self.kind[n] == "unicycle":
                u, M = controls[n]
                th = self.x[o + 2]
                x[o:o + 3] = self.x[o:o + 3] + dt * np.array([u[0] * math.cos(th), u[0] * math.sin(th), u[1]])
                x[o + 2] = _wrap(x[o + 2])
                F[o, o + 2], F[o + 1, o + 2] = -u[0] * math.sin(th) * dt, u[0] * math.cos(th) * dt
                Gu = np.array([[math.cos(th) * dt, 0.0], [math.sin(th) * dt, 0.0], [0.0, dt]])
                G[o:o + 3, o:o + 3] = Gu @ np.asarray(M) @ Gu.T
            else:
                F[o:o + 4, o:o + 4] = [[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1]]
                x[o:o + 4] = F[o:o + 4, o:o + 4] @ self.x[o:o + 4]
        self.x, self.P = x, F @ self.P @ F.T + G + self.Q

    def _h(self, x, meas):
        """Stacked predicted measurements and Jacobian; ``meas``: list of (pose, point name or xy, z, R)."""
        zs, Hs = [], []
        for pose, point, z, R in meas:
            o = self.off[pose]
            px, py, th = x[o], x[o + 1], x[o + 2]
            H = np.zeros((2, x.size))
            if isinstance(point, str):
                t = self.off[point]
                qx, qy = x[t], x[t + 2]
            else:
                qx, qy = point
            dx, dy = qx - px, qy - py
            q = dx * dx + dy * dy
            r = math.sqrt(q)
            zs.append([r, math.atan2(dy, dx) - th])
            H[0, o], H[0, o + 1] = -dx / r, -dy / r
            H[1, o], H[1, o + 1], H[1, o + 2] = dy / q, -dx / q, -1.0
            if isinstance(point, str):
                H[0, t], H[0, t + 2] = dx / r, dy / r
                H[1, t], H[1, t + 2] = -dy / q, dx / q
            Hs.append(H)
        return np.array(zs).ravel(), np.vstack(Hs)

    def update(self, meas):
        if not meas:
            return
        z = np.concatenate([np.asarray(m[2], dtype=float) for m in meas])
        R = np.zeros((z.size, z.size))
        for i, m in enumerate(meas):
            R[2 * i:2 * i + 2, 2 * i:2 * i + 2] = m[3]
        xbar, P = self.x, self.P
        xi = xbar.copy()
        for _ in range(self.max_iter):
            h, H = self._h(xi, meas)
            res = z - h
            res[1::2] = _wrap(res[1::2])
            S = H @ P @ H.T + R
            K = np.linalg.solve(S, H @ P).T
            new = xbar + K @ (res - H @ (xbar - xi))
            moved = np.abs(new - xi).max()
            xi = new
            if moved <= self.tol:
                break
        h, H = self._h(xi, meas)
        S = H @ P @ H.T + R
        K = np.linalg.solve(S, H @ P).T
        self.x = xi
        for n in self.names:
            if self.kind[n] == "unicycle":
                self.x[self.off[n] + 2] = _wrap(self.x[self.off[n] + 2])
        I_KH = np.eye(P.shape[0]) - K @ H
        self.P = I_KH @ P @ I_KH.T + K @ R @ K.T


def _ekf_observe_prior(ekf, name):
    """A covariance-form update of ``ekf`` (OracleEKF) with the prior of ``name`` as an independent
    observation (z = prior mean, H = I on its block, R = prior covariance): a robot that joins late
    brings its prior into the team."""
    spec = ekf.raw["variables"][name]
    d = ekf.dim[name]
    s = ekf.s(name)
    m = np.asarray(spec["prior"]["mean"], dtype=float)
    z = m if m.ndim else m * np.ones(d)
    R = _cov(spec["prior"]["cov"], d)
    H = np.zeros((d, ekf.x.size))
    H[:, s] = np.eye(d)
    S = H @ ekf.P @ H.T + R
    K = np.linalg.solve(S, H @ ekf.P).T
    ekf.x = ekf.x + K @ (z - H @ ekf.x)
    I_KH = np.eye(ekf.x.size) - K @ H
    ekf.P = I_KH @ ekf.P @ I_KH.T + K @ R @ K.T


OracleEKF.observe_prior = _ekf_observe_prior
