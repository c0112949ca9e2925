import numpy as np
from gi import Info, compare, Model


def lkey(M, r, t):
    return ('l', r) if M.local == 'bias' else ('l', r, t)


def central(M):
    """exact centralized filter on (c_t, l_0, l_1); returns dict t -> [(Y,y) on (c_t,l_r,t)] for r=0,1"""
    g = Info(); n, m = M.n, M.m
    g.add_var(('c', 0), n); M.f_prior_c(g, ('c', 0))
    for r in range(2):
        g.add_var(lkey(M, r, 0), m); M.f_prior_l(g, lkey(M, r, 0))
    out = {}
    for t in range(M.K + 1):
        if t > 0:
            g.add_var(('c', t), n); M.f_dyn_c(g, ('c', t - 1), ('c', t)); g.marg_out([('c', t - 1)])
            if M.local == 'pose':
                for r in range(2):
                    g.add_var(lkey(M, r, t), m); M.f_dyn_l(g, lkey(M, r, t - 1), lkey(M, r, t))
                    g.marg_out([lkey(M, r, t - 1)])
        for r in range(2):
            M.f_meas(g, r, t, ('c', t), lkey(M, r, t))
        out[t] = [g.marginal([('c', t), lkey(M, r, t)]) for r in range(2)]
    return out


class Robot:
    def __init__(self, M, r):
        self.M, self.r = M, r
        g = Info(); g.add_var(('c', 0), M.n); M.f_prior_c(g, ('c', 0))
        g.add_var(lkey(M, r, 0), M.m); M.f_prior_l(g, lkey(M, r, 0))
        self.g = g

    def step(self, t, keep=False, g=None):
        M, r = self.M, self.r
        g = self.g if g is None else g
        if t > 0:
            g.add_var(('c', t), M.n); M.f_dyn_c(g, ('c', t - 1), ('c', t))
            if not keep:
                g.marg_out([('c', t - 1)])
            if M.local == 'pose':
                g.add_var(lkey(M, r, t), M.m); M.f_dyn_l(g, lkey(M, r, t - 1), lkey(M, r, t))
                g.marg_out([lkey(M, r, t - 1)])
        M.f_meas(g, r, t, ('c', t), lkey(M, r, t))

    def joint(self, t):
        return self.g.marginal([('c', t), lkey(self.M, self.r, t)])

    def cmarg(self, keys):
        return self.g.marginal(keys)


def traj_prior(M, YC, yC, t0, k):
    """information form of p(c_t0..c_k | C) where C=(YC,yC) is on c_t0..  (YC may span several keys
    given in list form: (keys, YC, yC))"""
    keysC, Yc, yc = YC, yC[0], yC[1]
    g = Info()
    for kk in keysC:
        g.add_var(kk, M.n)
    g.add(keysC, Yc, yc)
    for t in range(t0 + 1, k + 1):
        g.add_var(('c', t), M.n); M.f_dyn_c(g, ('c', t - 1), ('c', t))
    return g


def run(M, exch, scheme, ex=None):
    """scheme in 'window' (fixed window from last exchange), 'origin' (keep full trajectory),
    'cur' (current-step channel filter), 'replay' (per-step increment replay).
    Returns list of (k, r, lammax, lammin, dmean)."""
    ex = central(M) if ex is None else ex
    R = [Robot(M, 0), Robot(M, 1)]
    n = M.n
    # common part: keys, Y, y
    C = ([('c', 0)], np.linalg.inv(M.P0), np.zeros(n))
    t0 = 0
    res = []
    snap = None; hist = [[], []]
    if scheme == 'replay':
        snap = [R[0].g.copy(), R[1].g.copy()]  # state after step 0 is recomputed below
    for t in range(M.K + 1):
        keep = scheme in ('window', 'origin')
        if scheme == 'replay' and t == 0:
            # snapshot = prior (before any measurement); sender history starts with the prior marginal
            snap = [(-1, R[0].g.copy()), (-1, R[1].g.copy())]
            hist = [[R[0].cmarg([('c', 0)])], [R[1].cmarg([('c', 0)])]]
        for rb in R:
            rb.step(t, keep=keep)
        if scheme == 'replay':
            for r in range(2):
                hist[r].append(R[r].cmarg([('c', t)]))
        if t not in exch:
            continue
        k = t
        if scheme in ('window', 'origin'):
            ws = C[0][0][1]  # first key time
            wkeys = [('c', s) for s in range(ws, k + 1)]
            msgs = [rb.cmarg(wkeys) for rb in R]
            gp = traj_prior(M, C[0], (C[1], C[2]), C[0][-1][1], k)
            Yp, yp = gp.marginal(wkeys)
            for r in range(2):
                o = 1 - r
                R[r].g.add(wkeys, msgs[o][0] - Yp, msgs[o][1] - yp)
            if scheme == 'window':
                for rb in R:
                    rb.g.marg_out(wkeys[:-1])
                Yc, yc = R[0].cmarg([('c', k)])
                Yc1, yc1 = R[1].cmarg([('c', k)])
                C = ([('c', k)], Yc, yc)
            else:
                Yc, yc = R[0].cmarg(wkeys); Yc1, yc1 = R[1].cmarg(wkeys)
                C = (wkeys, Yc, yc)
            cons = np.abs(Yc - Yc1).max() / np.abs(Yc).max()
        elif scheme == 'cur':
            msgs = [rb.cmarg([('c', k)]) for rb in R]
            gp = traj_prior(M, C[0], (C[1], C[2]), C[0][-1][1], k)
            Yp, yp = gp.marginal([('c', k)])
            for r in range(2):
                o = 1 - r
                R[r].g.add([('c', k)], msgs[o][0] - Yp, msgs[o][1] - yp)
            Yc, yc = R[0].cmarg([('c', k)]); Yc1, yc1 = R[1].cmarg([('c', k)])
            C = ([('c', k)], Yc, yc)
            cons = np.abs(Yc - Yc1).max() / np.abs(Yc).max()
        elif scheme == 'replay':
            newg = []
            for r in range(2):
                o = 1 - r
                ts, g = snap[r]; g = g.copy()
                Ho = hist[o]  # marginals of sender from ts .. k (index 0 -> ts)
                for s in range(ts + 1, k + 1):
                    R[r].step(s, g=g)
                    # increment M_o,s - f(M_o,s-1)
                    Yprev, yprev = Ho[s - ts - 1]
                    if s == 0:
                        Yf, yf = Yprev, yprev
                    else:
                        gp = traj_prior(M, [('c', s - 1)], (Yprev, yprev), s - 1, s)
                        Yf, yf = gp.marginal([('c', s)])
                    Ys, ys = Ho[s - ts]
                    g.add([('c', s)], Ys - Yf, ys - yf)
                newg.append(g)
            for r in range(2):
                R[r].g = newg[r]
            snap = [(k, R[0].g.copy()), (k, R[1].g.copy())]
            hist = [[R[0].cmarg([('c', k)])], [R[1].cmarg([('c', k)])]]
            Yc = hist[0][0][0]; Yc1 = hist[1][0][0]
            cons = np.abs(Yc - Yc1).max() / np.abs(Yc).max()
        for r in range(2):
            Yr, yr = R[r].joint(k)
            Ye, ye = ex[k][r]
            lmx, lmn, dm = compare(Yr, yr, Ye, ye)
            res.append((k, r, lmx, lmn, dm, cons))
    return res
