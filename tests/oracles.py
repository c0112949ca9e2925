"""Independent oracles shared by several test modules (never the code under test)."""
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
