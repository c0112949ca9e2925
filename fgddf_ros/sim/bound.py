"""The information-set bound: the best any robot can know, given which messages arrived.

A robot's estimate after step :math:`k` can depend only on the data that reached it: its own
measurements and, through every chain of delivered messages, other robots' measurements up to
the step each chain started from. Call that set :math:`\\mathcal I_i(k)`. For a linear-Gaussian
system the centralized filter run on :math:`\\mathcal I_i(k)` alone is the optimal estimate
given it, under the scenario's models: no fusion rule, whatever it sends, can be more accurate
on average when the truth follows the models, and no conservative one may claim more information
(Anderson & Moore, *Optimal Filtering*, 1979: the Kalman filter is the minimum-variance
estimator given the data it uses).

So the bound is a stricter reference than the centralized filter on all data: under loss, a
robot that scores 1.0 against the centralized filter can still claim more than its data can
hold. With :math:`\\Lambda^b_i(k)` the bound's marginal information over robot :math:`i`'s
variables, a worst direction :math:`\\lambda_{\\max}(\\Lambda_i(k), \\Lambda^b_i(k)) > 1` is
over-confidence, certain.

Information sets are prefixes. A message of robot :math:`j` at step :math:`k` is formed after
its own update of step :math:`k` and before its fusions of step :math:`k` (what
:meth:`~fgddf_ros.engine.Agent.outgoing` sends), so it carries :math:`\\mathcal I_j(k-1)` plus
:math:`j`'s step-:math:`k` measurements. With :math:`\\tau_{i,r}(k)` the last step of robot
:math:`r`'s measurements in :math:`\\mathcal I_i(k)` (-1: none),

.. math:: \\tau^-_j(k) = \\tau_j(k-1),\\ \\tau^-_{j,j}(k) = k,\\qquad
          \\tau_i(k) = \\max\\bigl(\\tau^-_i(k),\\ \\max_{j \\to i \\text{ delivered at } k} \\tau^-_j(k)\\bigr)

componentwise, since a union of prefixes is a prefix. The bound of :math:`(i, k)` restarts the
centralized filter from its state after step :math:`t_0 = \\min_r \\tau_{i,r}(k)` (all data up
to :math:`t_0` is in the set) and runs it to :math:`k` with robot :math:`r`'s measurements of
step :math:`t` only if :math:`t \\le \\tau_{i,r}(k)`. When :math:`\\mathcal I_i(k)` holds the
same data up to step :math:`k - 1` as :math:`\\mathcal I_i(k-1)` (no new message brought older
data), the bound of :math:`(i, k - 1)` is advanced by one step instead.

It is an evaluation tool (offline; it needs the delivery pattern,
:attr:`~fgddf_ros.sim.team.RunResult.delivery`). A rejected message still counts as delivered,
which only loosens the bound.
"""
import numpy as np

from ..runtime.team import linearizes_at_truth, predict_step
from .team import RunResult


def information_sets(delivery, robots, steps):
    """:math:`\\tau_i(k)` for every robot: dict robot -> int array ``(steps, len(robots))``.

    ``delivery``: dict ``(sender, recipient)`` -> bool array ``(steps,)``, True where the
    message of that step arrived. Column ``n`` is robot ``robots[n]``; -1 means none of its
    measurements.
    """
    robots = list(robots)
    col = {r: n for n, r in enumerate(robots)}
    incoming = {i: [(s, d) for (s, r), d in delivery.items() if r == i and s in col] for i in robots}
    post = {i: np.full(len(robots), -1, dtype=int) for i in robots}
    tau = {i: np.empty((steps, len(robots)), dtype=int) for i in robots}
    for k in range(steps):
        pre = {}
        for i in robots:
            t = post[i].copy()
            t[col[i]] = k          # its own measurements of step k (before the step's fusions)
            pre[i] = t
        for i in robots:
            t = pre[i].copy()
            for s, d in incoming[i]:
                if d[k]:
                    np.maximum(t, pre[s], out=t)
            post[i] = t
            tau[i][k] = t
    return tau


def run_bound(sc, rec, delivery, linearize="mean", robots=None):
    """The information-set bound of every robot: a :class:`~.team.RunResult` whose entry for
    robot ``i`` holds, in row ``k``, the centralized filter's joint over the global state given
    :math:`\\mathcal I_i(k)` only (module docstring). ``linearize`` as for
    :func:`~.team.run_centralized`."""
    names = list(robots or sc.robots)
    order = list(sc.robots)
    at_truth = linearizes_at_truth(linearize)
    steps = rec.steps
    tau = information_sets(delivery, order, steps)

    def advance(c, k, keep):
        predict_step(c, rec, k, at_truth)
        c.update([m for n, r in enumerate(order) if keep[n] for m in rec.measurements[r][k]])

    # the centralized filter on all data, its information after every step kept for restarts
    c = sc.make_centralized()
    everything = np.ones(len(order), dtype=bool)
    saved = []
    for k in range(steps):
        advance(c, k, everything)
        saved.append((c.filter.zeta.copy(), c.filter.Lambda.copy(), c.moments(copy=True)))
    res = RunResult("bound")
    for i in names:
        res.allocate(i, c.scope, steps)
        b, prev = None, None
        for k in range(steps):
            t = tau[i][k]
            t0 = int(t.min())
            if t0 == k:                      # every robot's data up to k: the centralized filter
                b, mu, cov = None, saved[k][2][0], saved[k][2][1]
            else:
                # the same data up to step k - 1 as the bound of (i, k - 1): one more step of it;
                # otherwise a restart from the centralized filter after step t0
                if b is None or not np.array_equal(np.minimum(t, k - 1), prev):
                    b = sc.make_centralized()
                    if t0 >= 0:   # (at the step after loop t0: the team starts at 0)
                        b.filter.rewind(saved[t0][0].copy(), saved[t0][1].copy(), t0 + 1)
                    first = t0 + 1
                else:
                    first = k
                for s in range(first, k + 1):
                    advance(b, s, t >= s)
                mu, cov = b.moments(copy=True)
            prev = t
            res.joint_mean[i][k] = mu
            res.joint_cov[i][k] = cov
    return res
