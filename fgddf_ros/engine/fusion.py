"""Heterogeneous fusion rules behind one interface, chosen by name.

For a link :math:`ij` with common variables :math:`\\chi_C^{ij}`, robot :math:`i`
sends information over :math:`\\chi_C^{ij}` only, and the receiver adds a fusion
factor on its common block. By identity (A4) of docs/theory.md §3, adding
:math:`(\\bar\\zeta_C^f-\\bar\\zeta_C, \\bar\\Lambda_C^f-\\bar\\Lambda_C)` to the common
block replaces the common marginal by the fused one and keeps the conditional
:math:`p^i(\\chi^{i\\setminus j}\\mid\\chi_C^{ij})` exactly: the heterogeneous rule
(paper, eq. 1).

``hs_cf``  channel filter per link (Grime & Durrant-Whyte 1994; paper eq. 3):
           fused :math:`\\bar\\Lambda_f = \\bar\\Lambda^i_C + \\bar\\Lambda^j_C - \\Lambda_c^{ij}`
           when both ends know the common part :math:`\\Lambda_c^{ij}` exactly, else
           inverse covariance intersection (or CI) on that link (:mod:`.channel`: the message carries the
           sender's marginal and its account of the previous step; no acknowledgement needed).
``hs_ci``  covariance intersection on the common states only (paper eqs. 4-5):
           :math:`\\bar\\Lambda_f = \\omega\\bar\\Lambda^i_C + (1-\\omega)\\bar\\Lambda^j_C`, with
           :math:`\\omega\\in[0,1]` minimizing log det or trace of the fused covariance.
``hs_ici`` inverse covariance intersection on the common states (Noack et al. 2017):
           :math:`\\bar\\Lambda_f = \\bar\\Lambda^i_C + \\bar\\Lambda^j_C - (\\omega\\bar\\Lambda_C^{j\\,-1} + (1-\\omega)\\bar\\Lambda_C^{i\\,-1})^{-1}`,
           never less informative than CI with the same weight (docs/tighter_ci.md).
``naive``  adds the peer's marginal without removing common information (a
           counter-example: it double counts).
``isolated`` no fusion.
"""
import numpy as np

from .channel import Header, common_information, resent_union_parts, union_parts
from .errors import InputError, NotPositiveDefiniteError
from .linalg import generalized_eigh


class FusionMessage:
    """What robot ``sender`` tells ``recipient`` about their common variables at ``step``.

    Attributes
    ----------
    sender, recipient : str
    step : int
        Filter step the information is valid at.
    rule : str
        Name of the fusion rule that produced it.
    variables : tuple of Variable
        The common variables, in the order of the arrays.
    zeta : ndarray (n,)
        Information vector of the sender's marginal over the common variables (before any
        fusion of the step).
    Lambda : ndarray (n, n)
        Information matrix, same convention.
    seq : int
        Sender-side sequence number (per link).
    stamp : float
        Time of validity in seconds (ROS time), 0 if unknown.
    header : channel.Header or None
        The sender's account of the previous step and its incarnation (``hs_cf``; None: an
        empty account, incarnation 0).
    """

    __slots__ = ("sender", "recipient", "step", "rule", "variables", "zeta", "Lambda", "seq", "stamp", "header")

    def __init__(self, sender, recipient, step, rule, variables, zeta, Lambda, seq=0, stamp=0.0, header=None):
        self.sender = sender
        self.recipient = recipient
        self.step = int(step)
        self.rule = rule
        self.variables = tuple(variables)
        self.zeta = zeta
        self.Lambda = Lambda
        self.seq = int(seq)
        self.stamp = float(stamp)
        self.header = header

    @property
    def incarnation(self):
        """The sender's incarnation (0 without a header)."""
        return 0 if self.header is None else self.header.incarnation

    def with_stamp(self, stamp):
        """The same message (arrays shared, not copied) with another :attr:`stamp`."""
        m = FusionMessage.__new__(FusionMessage)   # fields are already validated: no conversions
        m.sender, m.recipient, m.step, m.rule = self.sender, self.recipient, self.step, self.rule
        m.variables, m.zeta, m.Lambda, m.seq = self.variables, self.zeta, self.Lambda, self.seq
        m.stamp, m.header = float(stamp), self.header
        return m

    def __repr__(self):
        return ("FusionMessage(%s->%s, step=%d, rule=%s, vars=%s)"
                % (self.sender, self.recipient, self.step, self.rule,
                   ",".join(v.name for v in self.variables)))

    @property
    def floats(self):
        """Numbers on the wire using the symmetry of :math:`\\Lambda`: :math:`n(n+3)/2`, twice when the
        message carries the sender's marginal after its previous step (``header.prev_after``)."""
        n = message_floats(len(self.zeta))
        return 2 * n if self.header is not None and self.header.prev_after is not None else n


# ---------------------------------------------------------------------------
# Covariance intersection weight
# ---------------------------------------------------------------------------
#: stopping rule of the CI weight: a Newton step or bracket this small is at the resolution of
#: doubles on [0, 1] (4 eps), so omega is solved to machine precision; see :func:`ci_weight`
CI_WEIGHT_TOL = 4.0 * np.finfo(float).eps
#: the criteria of the CI-type weights (``fusion.ci_criterion``)
CI_CRITERIA = ("logdet", "trace")


def ci_weight(La, Lb, criterion="logdet", tol=CI_WEIGHT_TOL):
    """The CI weight :math:`\\omega^* = \\arg\\min_{\\omega\\in[0,1]} J(\\omega)`.

    .. math:: J(\\omega) = \\log\\det\\big((\\omega\\Lambda_a+(1-\\omega)\\Lambda_b)^{-1}\\big)
              \\ \\text{or}\\ \\operatorname{tr}\\big((\\omega\\Lambda_a+(1-\\omega)\\Lambda_b)^{-1}\\big)

    Both criteria are convex in :math:`\\omega` (docs/theory.md, "Covariance intersection").
    With the generalized eigenpairs :math:`\\Lambda_a z_i = \\mu_i \\Lambda_b z_i`,
    :math:`Z^T\\Lambda_b Z = I` (LAPACK ``dsygv``) and :math:`a_i = \\mu_i - 1`,

    .. math:: J_{\\log\\det}(\\omega) = -\\log\\det\\Lambda_b - \\sum_i\\log(1+\\omega a_i),\\qquad
              J_{tr}(\\omega) = \\sum_i \\frac{\\|z_i\\|^2}{1+\\omega a_i}

    so the bounded scalar problem is solved exactly on these n scalars: an endpoint
    when the derivative does not change sign on [0, 1] (endpoints are allowed), else
    Newton's method on :math:`J'(\\omega)=0` safeguarded by bisection, started from the
    improved fast-CI weight (Franken & Hupper 2005).

    Precision. The iteration stops when a Newton step or the bracket is below ``tol``
    (default :data:`CI_WEIGHT_TOL` = 4 eps), i.e. at the resolution of doubles on [0, 1].
    What is left is the rounding of :math:`J'` itself: with :math:`t_i = a_i/(1+\\omega a_i)`,
    :math:`|\\delta\\omega| \\lesssim n\\,\\varepsilon\\,\\sum_i|t_i| / \\sum_i t_i^2`, the conditioning
    of the root, so two machines whose BLAS round differently agree on :math:`\\omega` to
    that, not to an arbitrary solver tolerance (a 1e-8 stopping rule made recorded HS-CI
    messages irreproducible at the 5e-9 level).

    Parameters
    ----------
    La, Lb : ndarray
        Information matrices of the two estimates (positive definite).
    criterion : {"logdet", "trace"}
    tol : float
        Stopping threshold on the Newton step and the bracket width.

    Returns
    -------
    float
        :math:`\\omega^*`, the weight of ``La``.
    """
    if criterion not in CI_CRITERIA:
        raise InputError("unknown CI criterion %r (known: %s)" % (criterion, ", ".join(CI_CRITERIA)))
    w, Z, info = generalized_eigh(La, Lb, vectors=criterion == "trace")
    if info != 0:
        raise NotPositiveDefiniteError("CI: information of the received estimate")
    a = [x - 1.0 for x in w.tolist()]
    if criterion == "logdet":
        def derivs(x):   # -J'(x) = sum a/(1+xa),  J''(x) = sum (a/(1+xa))^2
            g = h = 0.0
            for ai in a:
                t = ai / (1.0 + x * ai)
                g += t
                h += t * t
            return g, h
    else:
        c = (Z * Z).sum(axis=0).tolist()

        def derivs(x):   # -J'(x) = sum c a/(1+xa)^2,  J''(x) = 2 sum c a^2/(1+xa)^3
            g = h = 0.0
            for ci, ai in zip(c, a):
                d = 1.0 / (1.0 + x * ai)
                t = ci * ai * d * d
                g += t
                h += 2.0 * t * ai * d
            return g, h

    # start from the "improved fast CI" weight in eigenvalue form:
    # (det(La + Lb) - det Lb + det La) / (2 det(La + Lb))
    p1 = pm = 1.0
    for ai in a:
        p1 *= 2.0 + ai
        pm *= 1.0 + ai
    return _minimize_convex(derivs, (p1 - 1.0 + pm) / (2.0 * p1), tol)


def _minimize_convex(derivs, x, tol):
    """Minimizer on [0, 1] of a convex :math:`J` given ``derivs(x) = (-J'(x), J''(x))``.

    An endpoint when :math:`J'` does not change sign on [0, 1]; else Newton's method on
    :math:`J'=0` from ``x``, safeguarded by bisection, stopped when a step or the bracket is
    below ``tol`` (:func:`ci_weight` discusses the precision).
    """
    if derivs(0.0)[0] <= 0.0:      # J non-decreasing at 0: the minimum is at omega = 0
        return 0.0
    if derivs(1.0)[0] >= 0.0:      # J non-increasing at 1: the minimum is at omega = 1
        return 1.0
    lo, hi = 0.0, 1.0
    if not 0.0 < x < 1.0:
        x = 0.5
    for _ in range(200):           # Newton converges in ~5 steps; bisection alone needs < 60
        g, h = derivs(x)
        if g == 0.0:
            return x
        if g > 0.0:
            lo = x
        else:
            hi = x
        nx = x + g / h
        if not lo < nx < hi:
            nx = 0.5 * (lo + hi)
        if abs(nx - x) <= tol or hi - lo <= tol:
            return nx
        x = nx
    return x


def ci_combine(first, second):
    """Covariance intersection of two marginals in a fixed order (both ends get the same bits).

    .. math:: \\omega = \\arg\\min_\\omega \\log\\det(\\omega\\Lambda_1 + (1-\\omega)\\Lambda_2)^{-1},\\qquad
              (\\zeta_f, \\Lambda_f) = \\omega(\\zeta_1, \\Lambda_1) + (1-\\omega)(\\zeta_2, \\Lambda_2)

    ``first`` is the marginal of the robot whose name sorts first.
    """
    w = ci_weight(first[1], second[1])
    return w * first[0] + (1.0 - w) * second[0], w * first[1] + (1.0 - w) * second[1], w


def ci_factor(marg_z, marg_L, z_in, L_in, w):
    """The fusion factor of covariance intersection with weight ``w`` on the own marginal:
    fused minus own, :math:`(1-\\omega)\\,(\\zeta_{in}-\\zeta, \\Lambda_{in}-\\Lambda)`."""
    return (1.0 - w) * (z_in - marg_z), (1.0 - w) * (L_in - marg_L)


def ici_weight(La, Lb, criterion="logdet", tol=CI_WEIGHT_TOL):
    """The inverse covariance intersection (ICI) weight and the pencil it was solved in.

    ICI (Noack, Sijs, Reinhardt & Hanebeck, Automatica 2017) removes from the sum of the two
    informations a bound on the common information they may share,

    .. math:: \\Lambda_f(\\omega) = \\Lambda_a + \\Lambda_b - \\Gamma(\\omega),\\qquad
              \\Gamma(\\omega) = \\big(\\omega\\Lambda_b^{-1} + (1-\\omega)\\Lambda_a^{-1}\\big)^{-1}

    (:math:`\\omega` is the weight of the own estimate ``a``, as in :func:`ci_weight`:
    :math:`\\omega = 1` keeps ``a``, :math:`\\omega = 0` takes ``b``). Every common information
    :math:`\\Gamma_0 \\preceq \\Lambda_a, \\Lambda_b` satisfies
    :math:`\\Gamma_0 \\preceq \\Gamma(\\omega)` for all :math:`\\omega`, by the operator convexity of
    the inverse. In the generalized eigenbasis of :math:`\\Lambda_a z_i = \\mu_i\\Lambda_b z_i`,
    :math:`Z^T\\Lambda_b Z = I`, all three matrices are diagonal: with :math:`a_i = \\mu_i - 1`,

    .. math:: Z^T\\Lambda_f Z = \\mathrm{diag}\\,f_i(\\omega),\\qquad
              f_i(\\omega) = 1 + \\mu_i - \\frac{\\mu_i}{1+\\omega a_i}

    :math:`f_i` is concave in :math:`\\omega`, so :math:`-\\sum_i\\log f_i` (log det of the fused
    covariance) and :math:`\\sum_i\\|z_i\\|^2/f_i` (its trace) are convex and the weight is
    solved exactly as in :func:`ci_weight`, with

    .. math:: f_i' = \\frac{\\mu_i a_i}{(1+\\omega a_i)^2},\\qquad
              f_i'' = -\\frac{2\\mu_i a_i^2}{(1+\\omega a_i)^3}

    Returns
    -------
    omega : float
    mu : ndarray (n,)
        Generalized eigenvalues :math:`\\mu_i`.
    Z : ndarray (n, n)
        Eigenvectors, :math:`Z^T\\Lambda_b Z = I`.
    """
    if criterion not in CI_CRITERIA:
        raise InputError("unknown ICI criterion %r (known: %s)" % (criterion, ", ".join(CI_CRITERIA)))
    mu, Z, info = generalized_eigh(La, Lb, vectors=True)
    if info != 0:
        raise NotPositiveDefiniteError("ICI: information of the received estimate")
    terms = [(m, m - 1.0) for m in mu.tolist()]
    q = (Z * Z).sum(axis=0).tolist() if criterion == "trace" else None

    def derivs(x):
        g = h = 0.0
        for i, (m, a) in enumerate(terms):
            c = 1.0 / (1.0 + x * a)
            f = 1.0 + m - m * c
            d1 = m * a * c * c            # f'
            d2 = -2.0 * d1 * a * c        # f''
            if q is None:                 # J = -sum log f
                g += d1 / f
                h += (d1 * d1 - f * d2) / (f * f)
            else:                         # J = sum q / f
                g += q[i] * d1 / (f * f)
                h += q[i] * (2.0 * d1 * d1 / f - d2) / (f * f)
        return g, h

    return _minimize_convex(derivs, 0.5, tol), mu, Z


def ici_factor(marg_z, marg_L, z_in, L_in, w, mu, Z):
    """The fusion factor of ICI with weight ``w`` on the own marginal: fused minus own.

    .. math:: \\delta\\Lambda = \\Lambda_b - \\Gamma,\\qquad
              \\delta\\zeta = \\zeta_b - \\Gamma\\big(\\omega\\hat x_b + (1-\\omega)\\hat x_a\\big)

    The common estimate has information :math:`\\Gamma` and mean the same weighted mean of
    the two (Noack et al. 2017, eq. for the gains :math:`K, L`); in the eigenbasis of
    :func:`ici_weight`, with :math:`Z^{-T} = \\Lambda_b Z` and :math:`c_i = 1+\\omega a_i`,

    .. math:: \\Gamma = \\Lambda_b Z\\,\\mathrm{diag}(\\mu_i/c_i)\\,Z^T\\Lambda_b,\\qquad
              \\Gamma\\hat x_c = \\Lambda_b Z\\big(\\mathrm{diag}(\\omega\\mu_i/c_i)Z^T\\zeta_b
              + \\mathrm{diag}((1-\\omega)/c_i)Z^T\\zeta_a\\big)
    """
    c = 1.0 / (1.0 + w * (mu - 1.0))
    W = L_in @ Z                                  # Z^-T
    Gamma = (W * (mu * c)) @ W.T
    gz = W @ (w * mu * c * (Z.T @ z_in) + (1.0 - w) * c * (Z.T @ marg_z))
    return z_in - gz, L_in - 0.5 * (Gamma + Gamma.T)


def ici_combine(first, second):
    """Inverse covariance intersection of two marginals in a fixed order (both ends get the same bits).

    .. math:: \\Lambda_f = \\Lambda_1 + \\Lambda_2 - \\big(\\omega\\Lambda_2^{-1}+(1-\\omega)\\Lambda_1^{-1}\\big)^{-1}

    with :math:`\\omega` of :func:`ici_weight` (log det); ``first`` is the marginal of the robot
    whose name sorts first.
    """
    w, mu, Z = ici_weight(first[1], second[1])
    dz, dL = ici_factor(first[0], first[1], second[0], second[1], w, mu, Z)
    return first[0] + dz, first[1] + dL, w


class Intersection:
    """A fusion that needs no knowledge of the correlation: CI or ICI, by name.

    ``combine(first, second) -> (zeta, Lambda, omega)`` fuses two marginals in a fixed order;
    ``factor(own_z, own_L, z_in, L_in) -> (dz, dL, omega)`` is the fusion factor on the own one.
    """

    def __init__(self, name, combine, factor):
        self.name, self.combine, self.factor = name, combine, factor


def _ci_own(marg_z, marg_L, z_in, L_in):
    w = ci_weight(marg_L, L_in)
    return ci_factor(marg_z, marg_L, z_in, L_in, w) + (w,)


def _ici_own(marg_z, marg_L, z_in, L_in, criterion="logdet"):
    w, mu, Z = ici_weight(marg_L, L_in, criterion)
    return ici_factor(marg_z, marg_L, z_in, L_in, w, mu, Z) + (w,)


#: the intersections HS-CF may fall back to when the common part of a link is unknown
INTERSECTIONS = {"ci": Intersection("ci", ci_combine, _ci_own), "ici": Intersection("ici", ici_combine, _ici_own)}


def ci_objective(La, Lb, w, criterion="logdet"):
    """:math:`J(\\omega)` evaluated directly (for tests and diagnostics)."""
    L = w * La + (1.0 - w) * Lb
    if criterion == "logdet":
        return -np.linalg.slogdet(L)[1]
    return float(np.trace(np.linalg.inv(L)))


# ---------------------------------------------------------------------------
# Rules
# ---------------------------------------------------------------------------
class FusionRule:
    """Interface of a fusion rule.

    A rule turns the robot's marginal over a link's common variables into an
    outgoing payload, and a received payload into the fusion factor
    :math:`(\\delta\\zeta, \\delta\\Lambda)` to add to the common block.
    """

    name = "abstract"
    #: whether the rule keeps a channel filter on each link
    uses_channel_filter = False
    #: whether the rule exchanges messages at all
    communicates = True
    #: whether :meth:`fuse` needs the receiver's own common marginal
    needs_own_marginal = False
    #: where a one-sided exchange is fused by the union rule with a resent marginal (:data:`RESEND`;
    #: only :class:`HsCf` resends)
    resend = "none"
    #: whether :meth:`fuse` may be given ``marg_z = marg_L = None`` when the marginal is not at hand:
    #: it then returns None if it needs it after all, and is called again with it
    own_marginal_on_demand = False

    def outgoing(self, link, marg_z, marg_L):
        """Payload ``(zeta, Lambda)`` to send on ``link`` given the own common marginal."""
        raise NotImplementedError

    def fuse(self, link, marg_z, marg_L, z_in, L_in, msg=None):
        """Fusion factor ``(dz, dL, info)`` from a received payload; ``info`` holds e.g. omega."""
        raise NotImplementedError


#: values of :class:`HsCf`'s ``resend`` (``fusion.cf_resend``): where the union rule of a one-sided
#: exchange applies (not ``off``: YAML reads it as false)
RESEND = ("fusing_end", "both_ends", "none")


class HsCf(FusionRule):
    """Heterogeneous-state channel filter (HS-CF), reconciled at both ends of each link.

    The message is the sender's common marginal; the receiver subtracts the common part
    that :func:`.channel.common_information` finds from both ends' accounts of the previous
    step, and fuses by an intersection that needs no knowledge of the correlation when that part
    is unknown (docs/conservative.md, "HS-CF under loss"). ``info`` of :meth:`fuse` holds ``mode``
    (``cf``, or ``ci`` for the intersection), ``omega`` for ``ci`` and the fallback ``reason``.

    Parameters
    ----------
    fallback : {"ici", "ci"}
        The intersection (:data:`INTERSECTIONS`): inverse covariance intersection (default; tighter
        and, in the loss sweeps, never less conservative, docs/tighter_ci.md) or covariance
        intersection (the paper's).
    resend : {"fusing_end", "both_ends", "none"}
        After an exchange that reached one end only, the messages carry their sender's common
        marginal after that step where the peer may need it, and the union rule fuses
        (:func:`.channel.resent_union_parts`; docs/conservative.md, "Resending the marginal after a
        one-sided exchange"): ``fusing_end`` (default) at the end that fused, when the end that
        missed the message fused another link; ``both_ends`` also at the end that missed (more
        accurate under loss, but more over-confident where it was already, after long gaps on
        ``sim_5r6t``); ``none`` never (older bags).
    """

    name = "hs_cf"
    uses_channel_filter = True
    needs_own_marginal = True
    own_marginal_on_demand = True   # only the intersection fallback reads it

    def __init__(self, fallback="ici", resend="fusing_end"):
        if fallback not in INTERSECTIONS:
            raise InputError("hs_cf: unknown fallback %r (known: %s)" % (fallback, ", ".join(sorted(INTERSECTIONS))))
        if resend not in RESEND:
            raise InputError("hs_cf: unknown resend %r (known: %s)" % (resend, ", ".join(RESEND)))
        self.fallback = INTERSECTIONS[fallback]
        self.resend = resend

    def outgoing(self, link, marg_z, marg_L):
        return marg_z, marg_L

    def fuse(self, link, marg_z, marg_L, z_in, L_in, msg=None):
        header = msg.header if msg is not None and msg.header is not None else Header()
        common, reason = common_information(link.previous, header, link.owner, link.neighbour,
                                            link.incarnation, header.incarnation, link.prior,
                                            self.fallback.combine, link.static)
        if not link.static and link.peer_after is not None:
            if not header.prev_clean and (common is not None or reason == "both_fused_elsewhere"):
                out = self._union(link, z_in, L_in, union_parts(link.previous, header, link.owner, link.neighbour,
                                                                  self.fallback.combine, link.peer_after, common))
                if out is not None:
                    return out
            if self.resend != "none" and reason in ("not_exchanged", "both_fused_elsewhere"):
                out = self._union(link, z_in, L_in, resent_union_parts(link.previous, header, link.peer_after,
                                                                       self.resend == "both_ends"))
                if out is not None:
                    return out
        if common is not None:
            cz, cL = link.predict_common(common)
            return z_in - cz, L_in - cL, {"mode": "cf", "channel": (cz, cL)}
        if marg_z is None:   # the intersection needs the own marginal (own_marginal_on_demand)
            return None
        dz, dL, w = link.intersect(marg_z, marg_L, z_in, L_in, self.fallback)
        return dz, dL, {"mode": "ci", "omega": w, "reason": reason}

    @staticmethod
    def _union(link, z_in, L_in, parts):
        """The factor of the union rule (:func:`.channel.union_parts`), or ``None`` to fuse as
        without it (unknown parts, a union that is not positive definite, or a clean end that
        cannot replay).

        Where the agent can replay its previous prediction (``link.can_replay``) the factor is the
        peer's new information, :math:`m^j - f(M^j)`, with ``info["replay"]`` the peer's extra
        common information of the previous step, :math:`M^j - C`: the agent adds that to its joint
        after the previous step and predicts again, so that its conditional of the local states
        given the common ones is predicted from the union :math:`U`, not from its own :math:`M^i`
        (docs/conservative.md, "Replaying the prediction"). Otherwise the factor is
        :math:`m^j - f(M^i) - f(M^j) + f(U)` (inner links), or the clean end's plain channel filter.
        ``info["channel"]`` is :math:`f(M^i) + f(M^j) - f(U)` either way (:math:`f(C)` at a clean
        end, as the peer computes it), so both ends keep the same account.
        """
        if parts is None:
            return None
        c, m_mine, m_peer = parts
        clean = m_mine is c
        if clean and not link.can_replay:
            return None
        try:   # f of each (new arrays: link.predict_common keeps none of them)
            if clean:    # U = M^j
                f_peer = link.predict_common(m_peer)
                channel = link.predict_common(c)
            else:
                m_lo, m_hi = (m_mine, m_peer) if link.owner < link.neighbour else (m_peer, m_mine)
                u = ((m_lo[0] + m_hi[0]) - c[0], (m_lo[1] + m_hi[1]) - c[1])   # M^i + M^j - C
                f_lo, f_hi, f_u = (link.predict_common(g) for g in (m_lo, m_hi, u))
                channel = ((f_lo[0] + f_hi[0]) - f_u[0], (f_lo[1] + f_hi[1]) - f_u[1])
                f_peer = f_hi if link.owner < link.neighbour else f_lo
        except NotPositiveDefiniteError:
            return None
        if link.can_replay:
            return (z_in - f_peer[0], L_in - f_peer[1],
                    {"mode": "cf", "channel": channel, "replay": (m_peer[0] - c[0], m_peer[1] - c[1]),
                     "union_factor": (z_in - channel[0], L_in - channel[1])})
        return z_in - channel[0], L_in - channel[1], {"mode": "cf", "channel": channel}


class HsCi(FusionRule):
    """Heterogeneous-state covariance intersection (HS-CI) on the common states only.

    Parameters
    ----------
    criterion : {"logdet", "trace"}
        What :math:`\\omega` minimizes (default log det, as the paper).
    """

    name = "hs_ci"
    needs_own_marginal = True

    def __init__(self, criterion="logdet"):
        if criterion not in ("logdet", "trace"):
            raise InputError("hs_ci: unknown criterion %r (known: logdet, trace)" % (criterion,))
        self.criterion = criterion

    def outgoing(self, link, marg_z, marg_L):
        return marg_z, marg_L

    def fuse(self, link, marg_z, marg_L, z_in, L_in, msg=None):
        w = ci_weight(marg_L, L_in, self.criterion)
        return ci_factor(marg_z, marg_L, z_in, L_in, w) + ({"omega": w},)


class HsIci(HsCi):
    """Heterogeneous-state inverse covariance intersection (HS-ICI) on the common states.

    The common marginals are fused by :func:`ici_weight` / :func:`ici_factor`: the sum of both
    informations less the largest common information they can share, instead of CI's convex
    combination. It is never less informative than CI with the same weight
    (docs/tighter_ci.md), and needs no channel filter, so it also runs on cycles (how conservative
    it stays under loss is measured there, not assumed).

    Parameters
    ----------
    criterion : {"logdet", "trace"}
        What :math:`\\omega` minimizes (default log det).
    """

    name = "hs_ici"

    def fuse(self, link, marg_z, marg_L, z_in, L_in, msg=None):
        dz, dL, w = _ici_own(marg_z, marg_L, z_in, L_in, self.criterion)
        return dz, dL, {"omega": w}


class Naive(FusionRule):
    """Adds the peer's marginal, ignoring common information (double counts)."""

    name = "naive"

    def outgoing(self, link, marg_z, marg_L):
        return marg_z, marg_L

    def fuse(self, link, marg_z, marg_L, z_in, L_in, msg=None):
        return z_in, L_in, {}


class Isolated(FusionRule):
    """No fusion: the robot never sends nor fuses."""

    name = "isolated"
    communicates = False

    def outgoing(self, link, marg_z, marg_L):  # pragma: no cover - never called
        raise InputError("the isolated rule sends no messages")

    def fuse(self, link, marg_z, marg_L, z_in, L_in, msg=None):  # pragma: no cover
        raise InputError("the isolated rule fuses nothing")


RULES = {r.name: r for r in (HsCf, HsCi, HsIci, Naive, Isolated)}


def make_rule(name, **options):
    """The fusion rule called ``name`` (``hs_cf``, ``hs_ci``, ``hs_ici``, ``naive``, ``isolated``)."""
    if isinstance(name, FusionRule):
        return name
    try:
        cls = RULES[name]
    except KeyError:
        raise InputError("unknown fusion rule %r (known: %s)" % (name, ", ".join(sorted(RULES))))
    return cls(**options)


def message_floats(n):
    """:math:`n(n+3)/2`: numbers of a dense information-form Gaussian over n scalars."""
    return n * (n + 3) // 2
