"""Window/channel rule with extra lag L: after an exchange at k both robots keep c_{k-L..k};
common part C = the (identical) fused joint marginal over the kept common states.
L=0 is the hypothesised window rule; L=inf keeps the whole trajectory ('origin').
Also supports one-sided loss: in steps listed in `oneway`, only i->j (robot0 -> robot1) messages arrive."""
import numpy as np
from gi import Info, compare, Model
from schemes import central, Robot, traj_prior, lkey


def ext(M, keys, Y, y, wkeys):
    g = traj_prior(M, keys, (Y, y), keys[-1][1], wkeys[-1][1])
    return g.marginal(wkeys)


def run_lag(M, sync, L, ex=None, oneway=(), naive=False):
    ex = central(M) if ex is None else ex
    R = [Robot(M, 0), Robot(M, 1)]
    C = ([('c', 0)], np.linalg.inv(M.P0), np.zeros(M.n))
    sent0 = {}          # robot0's sent window messages by time (since last sync)
    last0_at1 = None    # time of robot0's latest message fused at robot1
    res = []
    for t in range(M.K + 1):
        for rb in R:
            rb.step(t, keep=True)
        ws = C[0][0][1]
        wkeys = [('c', s) for s in range(ws, t + 1)]
        if t in oneway:     # only 0 -> 1 delivered
            m0 = R[0].cmarg(wkeys); sent0[t] = (wkeys, m0)
            if last0_at1 is None:
                D = ext(M, C[0], C[1], C[2], wkeys)
            else:
                kk, mm = sent0[last0_at1]; D = ext(M, kk, mm[0], mm[1], wkeys)
            R[1].g.add(wkeys, m0[0] - D[0], m0[1] - D[1])
            last0_at1 = t
            Yr, yr = R[1].joint(t); Ye, ye = ex[t][1]
            res.append((t, 'oneway-recv1') + compare(Yr, yr, Ye, ye) + (np.nan,))
            continue
        if t not in sync:
            continue
        m = [rb.cmarg(wkeys) for rb in R]     # both computed before fusion
        Cw = ext(M, C[0], C[1], C[2], wkeys)
        # channel for message 1->0: what 1 had from 0 when composing
        if last0_at1 is None or naive:
            D0 = Cw
        else:
            kk, mm = sent0[last0_at1]; D0 = ext(M, kk, mm[0], mm[1], wkeys)
        D1 = D0 if last0_at1 is not None and not naive else Cw   # 0->1: 1 already holds last0_at1 msg
        R[0].g.add(wkeys, m[1][0] - D0[0], m[1][1] - D0[1])
        R[1].g.add(wkeys, m[0][0] - D1[0], m[0][1] - D1[1])
        sent0 = {}; last0_at1 = None
        keepfrom = max(ws, t - L) if L is not None else ws
        drop = [('c', s) for s in range(ws, keepfrom)]
        for rb in R:
            rb.g.marg_out(drop)
        kept = [('c', s) for s in range(keepfrom, t + 1)]
        Yc, yc = R[0].cmarg(kept); Yc1, _ = R[1].cmarg(kept)
        C = (kept, Yc, yc)
        cons = np.abs(Yc - Yc1).max() / np.abs(Yc).max()
        for r in range(2):
            Yr, yr = R[r].joint(t); Ye, ye = ex[t][r]
            res.append((t, r) + compare(Yr, yr, Ye, ye) + (cons,))
    return res


def coupling(M, t0):
    """exact posterior at t0 on (c_t0, l_0, l_1): normalised l0-l1 information coupling
    (zero <=> l_0 indep l_1 given c_t0, which is what the window rule needs)."""
    g = Info(); n, m = M.n, M.m
    g.add_var(('c', 0), n); M.f_prior_c(g, ('c', 0))
    for r in range(2):
        g.add_var(lkey(M, r, 0), m); M.f_prior_l(g, lkey(M, r, 0))
    for t in range(t0 + 1):
        if t > 0:
            g.add_var(('c', t), n); M.f_dyn_c(g, ('c', t - 1), ('c', t)); g.marg_out([('c', t - 1)])
            if M.local == 'pose':
                for r in range(2):
                    g.add_var(lkey(M, r, t), m); M.f_dyn_l(g, lkey(M, r, t - 1), lkey(M, r, t)); g.marg_out([lkey(M, r, t - 1)])
        for r in range(2):
            M.f_meas(g, r, t, ('c', t), lkey(M, r, t))
    a = g.sl(lkey(M, 0, t0)); b = g.sl(lkey(M, 1, t0))
    Yab = g.Y[np.ix_(a, b)]; Yaa = g.Y[np.ix_(a, a)]; Ybb = g.Y[np.ix_(b, b)]
    Ra = np.linalg.cholesky(np.linalg.inv(Yaa)); Rb = np.linalg.cholesky(np.linalg.inv(Ybb))
    return np.linalg.norm(Ra.T @ Yab @ Rb, 2)
