"""Gaussian in information form over named variable blocks + models."""
import numpy as np
import scipy.linalg as sla


class Info:
    def __init__(self):
        self.keys, self.dims = [], {}
        self.Y = np.zeros((0, 0)); self.y = np.zeros(0)

    def copy(self):
        o = Info(); o.keys = list(self.keys); o.dims = dict(self.dims)
        o.Y = self.Y.copy(); o.y = self.y.copy(); return o

    def sl(self, key):
        o = 0
        for k in self.keys:
            if k == key:
                return np.arange(o, o + self.dims[k])
            o += self.dims[k]
        raise KeyError(key)

    def ix(self, keys):
        return np.concatenate([self.sl(k) for k in keys]) if keys else np.zeros(0, int)

    def add_var(self, key, d):
        assert key not in self.dims
        self.keys.append(key); self.dims[key] = d
        N = self.Y.shape[0]
        Y = np.zeros((N + d, N + d)); Y[:N, :N] = self.Y
        self.Y = Y; self.y = np.concatenate([self.y, np.zeros(d)])

    def add(self, keys, J, h=None):
        I = self.ix(keys)
        self.Y[np.ix_(I, I)] += J
        if h is not None:
            self.y[I] += h

    def marginal(self, keys):
        """(Y, y) of marginal over keys, in the given order."""
        a = self.ix(keys)
        rest = [k for k in self.keys if k not in keys]
        b = self.ix(rest)
        Yaa = self.Y[np.ix_(a, a)]; ya = self.y[a]
        if len(b) == 0:
            return Yaa.copy(), ya.copy()
        Yab = self.Y[np.ix_(a, b)]; Ybb = self.Y[np.ix_(b, b)]
        cf = sla.cho_factor(Ybb)
        return Yaa - Yab @ sla.cho_solve(cf, Yab.T), ya - Yab @ sla.cho_solve(cf, self.y[b])

    def marg_out(self, remove):
        keep = [k for k in self.keys if k not in remove]
        Y, y = self.marginal(keep)
        self.keys = keep; self.dims = {k: self.dims[k] for k in keep}
        self.Y, self.y = Y, y


def compare(Yr, yr, Ye, ye):
    """worst direction (max and min generalized eigenvalue of Yr vs Ye), max |mean diff|"""
    lam = sla.eigh(0.5 * (Yr + Yr.T), 0.5 * (Ye + Ye.T), eigvals_only=True)
    mr = np.linalg.solve(Yr, yr); me = np.linalg.solve(Ye, ye)
    return lam.max(), lam.min(), np.abs(mr - me).max()


class Model:
    """common c (CV 2-D or 1-D RW); local 'bias' (static) or 'pose' (random walk)."""

    def __init__(self, common='cv', local='bias', rng=None, K=60, par=None):
        par = par or {}
        self.common, self.local = common, local
        if common == 'cv':
            dt = 1.0; q = par.get('q', 0.1)
            I2 = np.eye(2)
            self.F = np.block([[I2, dt * I2], [0 * I2, I2]])
            self.Q = q * np.block([[dt**3 / 3 * I2, dt**2 / 2 * I2], [dt**2 / 2 * I2, dt * I2]])
            self.H = np.hstack([I2, 0 * I2]); self.P0 = np.diag([10., 10., 1., 1.])
            self.n, self.m = 4, 2
        else:
            self.F = np.eye(1); self.Q = par.get('q', 0.1) * np.eye(1); self.H = np.eye(1)
            self.P0 = 10 * np.eye(1); self.n, self.m = 1, 1
        m = self.m
        self.R = par.get('R', 0.5) * np.eye(m)          # relative measurement noise
        self.Pl0 = par.get('Pl0', 4.0) * np.eye(m)        # local prior
        self.Ql = par.get('Ql', 0.05) * np.eye(m)        # pose random-walk noise
        self.Rabs = par.get('Rabs', 0.3) * np.eye(m)       # absolute measurement on robot 1's local
        self.abs_every = par.get('abs_every', 5)
        self.K = K
        # simulate truth and measurements for 2 robots (index 0 and 1)
        rng = rng or np.random.default_rng(0)
        c = rng.multivariate_normal(np.zeros(self.n), self.P0)
        l = [rng.multivariate_normal(np.zeros(m), self.Pl0) for _ in range(2)]
        self.z, self.zabs = {}, {}
        for t in range(K + 1):
            if t > 0:
                c = self.F @ c + rng.multivariate_normal(np.zeros(self.n), self.Q)
                if local == 'pose':
                    l = [li + rng.multivariate_normal(np.zeros(m), self.Ql) for li in l]
            for r in range(2):
                sgn = 1.0 if local == 'bias' else -1.0
                self.z[r, t] = self.H @ c + sgn * l[r] + rng.multivariate_normal(np.zeros(m), self.R)
            if t % self.abs_every == 0 and t > 0:
                self.zabs[0, t] = l[0] + rng.multivariate_normal(np.zeros(m), self.Rabs)

    # factor helpers (keys are passed in)
    def f_prior_c(self, g, kc):
        g.add([kc], np.linalg.inv(self.P0))

    def f_prior_l(self, g, kl):
        g.add([kl], np.linalg.inv(self.Pl0))

    def f_dyn_c(self, g, k0, k1):
        A = np.hstack([-self.F, np.eye(self.n)]); Qi = np.linalg.inv(self.Q)
        g.add([k0, k1], A.T @ Qi @ A)

    def f_dyn_l(self, g, k0, k1):
        m = self.m; A = np.hstack([-np.eye(m), np.eye(m)]); Qi = np.linalg.inv(self.Ql)
        g.add([k0, k1], A.T @ Qi @ A)

    def f_meas(self, g, r, t, kc, kl):
        sgn = 1.0 if self.local == 'bias' else -1.0
        A = np.hstack([self.H, sgn * np.eye(self.m)]); Ri = np.linalg.inv(self.R)
        g.add([kc, kl], A.T @ Ri @ A, A.T @ Ri @ self.z[r, t])
        if (r, t) in self.zabs:
            Ri2 = np.linalg.inv(self.Rabs)
            g.add([kl], Ri2, Ri2 @ self.zabs[r, t])
