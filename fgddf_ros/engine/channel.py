"""What both ends of a link know they have in common: the reconciled channel filter of HS-CF.

The channel filter :math:`p_c^{ij}` of a link is the information both robots hold on
their common variables :math:`\\chi_C^{ij}`. HS-CF fuses exactly,

.. math:: \\bar\\Lambda_f = \\bar\\Lambda^i_C + \\bar\\Lambda^j_C - \\Lambda_c^{ij},

only when :math:`\\Lambda_c^{ij}` is the predicted common part of the two ends' last
estimates *and* one end's last estimate was that common part (docs/conservative.md,
"HS-CF under loss": otherwise the prediction of two estimates that both hold
information the other lacks over-counts the process noise they share).

Neither end can see the other's state, so each message carries the sender's account of
the previous step (:class:`Header`): how it fused the recipient's message (not at all,
by the channel filter or by covariance intersection), whether it fused any other link
(``clean``: its common estimate was then exactly the common part), and the incarnations
involved. With its own account (:class:`LinkStep`) the receiver computes the common part
with :func:`common_information`; both ends apply the same function to the same facts, so
they agree without acknowledgements. When it is unknown (a message lost in both
directions, an account lost with its message, a restart) the link falls back to
covariance intersection, which needs no common part, and the next complete exchange
re-forms it.
"""

#: how one end fused the other's message in a step (``Header.prev_mode``, ``LinkStep.mode``)
NOT_FUSED, PRIOR, FUSED_CF, FUSED_CI = 0, 1, 2, 3
MODE_NAMES = {NOT_FUSED: "none", PRIOR: "prior", FUSED_CF: "cf", FUSED_CI: "ci"}

#: why a link fused by covariance intersection instead of the channel filter (diagnostics)
FALLBACK_REASONS = ("no_account", "restart", "not_exchanged", "both_fused_elsewhere", "mixed_rules")


class LinkStep:
    """One end's account of one step of a link (immutable by convention).

    Attributes
    ----------
    step : int
    mode : int
        :data:`NOT_FUSED`, :data:`PRIOR` (the step the robot started from its prior),
        :data:`FUSED_CF` or :data:`FUSED_CI`: how the peer's message was fused.
    own : tuple (zeta, Lambda) or None
        The own common marginal sent in the step (before any fusion), None if nothing was sent.
    peer : tuple (zeta, Lambda) or None
        The peer's common marginal fused in the step.
    peer_incarnation : int
        Incarnation of the peer that sent it (0: none fused).
    channel : tuple (zeta, Lambda) or None
        The predicted channel filter the fusion used (:data:`FUSED_CF`).
    clean : bool
        No other link was fused in the step: the end's common estimate after the step is
        its own marginal combined with this link's fusion only.
    after : tuple (zeta, Lambda) or None
        The end's common marginal after all fusions of the step (:func:`union_parts`; only
        kept when it fused the peer's message and another link's).
    """

    __slots__ = ("step", "mode", "own", "peer", "peer_incarnation", "channel", "clean", "after")

    def __init__(self, step, mode, own=None, peer=None, peer_incarnation=0, channel=None, clean=True,
                 after=None):
        self.step, self.mode, self.own, self.peer = int(step), int(mode), own, peer
        self.peer_incarnation, self.channel, self.clean = int(peer_incarnation), channel, bool(clean)
        self.after = after


class Header:
    """The sender's account of the previous step, carried by every fusion message.

    Attributes
    ----------
    prev_mode : int
        How the sender fused the recipient's message of the previous step (:data:`MODE_NAMES`).
    prev_clean : bool
        The sender fused no other link in the previous step.
    incarnation : int
        Random id the sender chose at start-up (0 offline).
    peer_incarnation : int
        Incarnation of the recipient whose message the sender fused in the previous step.
    prev_after : tuple (zeta, Lambda) or None
        The sender's common marginal after all fusions of the previous step (:attr:`LinkStep.after`),
        None when it did not fuse the recipient's message then, or in older bags.
    """

    __slots__ = ("prev_mode", "prev_clean", "incarnation", "peer_incarnation", "prev_after")

    def __init__(self, prev_mode=NOT_FUSED, prev_clean=False, incarnation=0, peer_incarnation=0, prev_after=None):
        self.prev_mode, self.prev_clean = int(prev_mode), bool(prev_clean)
        self.incarnation, self.peer_incarnation = int(incarnation), int(peer_incarnation)
        self.prev_after = prev_after

    @classmethod
    def of(cls, account, step, incarnation):
        """The header of a step-``step`` message from the sender's account of step ``step - 1``."""
        if account is None or account.step != step - 1:
            return cls(NOT_FUSED, False, incarnation, 0)
        return cls(account.mode, account.clean, incarnation, account.peer_incarnation, account.after)


def common_information(mine, header, me, peer, my_incarnation, peer_incarnation, prior, combine, static=False):
    """The common part of both ends' estimates after step ``mine.step``, or why it is unknown.

    Parameters
    ----------
    mine : LinkStep or None
        This end's account of the step before the received message's step.
    header : Header
        The peer's account of the same step (from its message).
    me, peer : str
        Robot names (fix the order of the sums, so both ends compute the same bits).
    my_incarnation, peer_incarnation : int
        This robot's incarnation and the one of the received message.
    prior : tuple (zeta, Lambda)
        The common prior (both ends started from it at the same step: :data:`PRIOR`).
    combine : callable(first, second) -> (zeta, Lambda, omega)
        The covariance intersection both ends use (:func:`.fusion.ci_combine`).
    static : bool
        All common variables are static: prediction is the identity, sums of information stay
        exact under it, and neither end needs to be clean.

    Returns
    -------
    tuple
        ``((zeta, Lambda), None)`` with the common information at step ``mine.step``, or
        ``(None, reason)`` with one of :data:`FALLBACK_REASONS`.

    Notes
    -----
    With :math:`m^i, m^j` the marginals the ends sent, :math:`c` the channel filter they used
    and the modes :math:`(a_i, a_j)` of how each fused the other's message
    (docs/conservative.md, "HS-CF under loss"):

    ========================  =========================================  ====================
    modes                     common part                                exact if clean
    ========================  =========================================  ====================
    prior, prior              the common prior                           always
    cf, cf                    :math:`m^i + m^j - c`                      :math:`i` or :math:`j`
    ci, ci                    :math:`\\mathrm{CI}(m^i, m^j)` (fixed order) :math:`i` or :math:`j`
    none at i, cf at j        :math:`m^i`                                static links only
    cf at i, none at j        :math:`m^j`                                :math:`j`
    anything else             unknown                                    -
    ========================  =========================================  ====================
    """
    if mine is None:
        return None, "no_account"
    if (mine.peer is not None and mine.peer_incarnation != peer_incarnation) or \
            (header.prev_mode in (FUSED_CF, FUSED_CI) and header.peer_incarnation != my_incarnation):
        return None, "restart"
    a, b = mine.mode, header.prev_mode
    if a == PRIOR and b == PRIOR:
        return prior, None
    if a == b and a in (FUSED_CF, FUSED_CI):
        if not (static or mine.clean or header.prev_clean):
            return None, "both_fused_elsewhere"
        return _exchanged(mine, me, peer, combine), None
    if a == NOT_FUSED and b == FUSED_CF and mine.own is not None:
        # exact for the common marginal, not for this end's joint: the peer's message carries
        # f(m^i + x) - f(m^i) on top of m^i (f: the information-form prediction, concave), an
        # interaction under prediction that this end's conditional information (more than m^i:
        # its local states) over-counts by f(C+y) + f(C+x) - f(C) >= f(C+x+y); exact if static
        return (mine.own, None) if static else (None, "not_exchanged")
    if a == FUSED_CF and b == NOT_FUSED:
        return (mine.peer, None) if (static or header.prev_clean) else (None, "both_fused_elsewhere")
    if a in (FUSED_CF, FUSED_CI) and b in (FUSED_CF, FUSED_CI):
        return None, "mixed_rules"
    return None, "not_exchanged"


def _exchanged(mine, me, peer, combine):
    """The common part of a step in which both ends fused each other's message by the same mode
    (``mine.mode``): :math:`m^i + m^j - c` (channel filter) or the intersection of the two sent
    marginals in the order of the robot names."""
    lo, hi = (mine.own, mine.peer) if me < peer else (mine.peer, mine.own)
    if mine.mode == FUSED_CF:
        c = mine.channel
        return (lo[0] + hi[0]) - c[0], (lo[1] + hi[1]) - c[1]
    z, L, _ = combine(lo, hi)
    return z, L


def union_parts(mine, header, me, peer, combine, peer_after, common=None):
    """The parts of the union rule for a link whose two ends fused each other's message in the
    previous step by the same mode, when the peer fused another link too (it sent its marginal
    after that step, ``header.prev_after``).

    Returns ``(C, M_mine, M_peer)`` (each ``(zeta, Lambda)``), or ``None`` when any of it is
    unknown: the common part :math:`C` of the exchange (as :func:`common_information` computes
    it, without the cleanliness condition; call it where that found the common part or
    ``both_fused_elsewhere``, so the incarnations match) and both ends' common marginals after the
    step, :math:`M = C + ` what the end's other links added. ``M_mine`` is ``C`` itself (the same
    object) when this end fused no other link (it keeps no marginal after). ``peer_after``: the
    peer's ``header.prev_after``, checked and in this end's order. ``common``: the common part if
    :func:`common_information` found it (not computed again; for two intersections that is an
    optimization of the weight).

    The union of both ends' knowledge after the step is :math:`U = M^i + M^j - C`, and HS-CF fuses

    .. math:: m^i + m^j - f(M^i) - f(M^j) + f(U)

    the prediction :math:`f` of :math:`U` plus each end's new information since
    (docs/conservative.md, "A channel filter on inner links"); with one end clean
    (:math:`M = C`) this is :math:`m^i + m^j - f(C)`.
    """
    if mine is None or peer_after is None:
        return None
    if not (mine.mode == header.prev_mode and mine.mode in (FUSED_CF, FUSED_CI)):
        return None
    c = common if common is not None else _exchanged(mine, me, peer, combine)
    return c, (c if mine.clean or mine.after is None else mine.after), peer_after


def resent_union_parts(mine, header, peer_after, missed_end=True):
    """The parts of the union rule for a link whose previous exchange reached one end only, the
    delivered message fused by the channel filter (``cf``), when the message now received carries
    the sender's common marginal after that step (``Header.prev_after``: resent, since the sender
    cannot know whether its own message arrived).

    Returns ``(C, M_mine, M_peer)`` like :func:`union_parts`, or ``None`` when the case does not
    apply (both ends fused, or neither, or one by an intersection) or a part is missing.

    :math:`C` is the marginal that reached the fusing end: this end's sent :math:`m^i` if the peer
    fused it, the peer's :math:`m^j` if this end fused it. Each end's marginal after the step holds
    :math:`C`. The fusing end's adds its own information, :math:`M = m^i + m^j - c` when it fused
    nothing else. The other end's adds what its other links brought, nothing when it is clean
    (``M_mine`` is then ``C`` itself). The union is :math:`U = M^i + M^j - C`, as in
    :func:`union_parts` (docs/conservative.md, "Resending the marginal after a one-sided
    exchange"). Where the end that missed the message is clean, :func:`common_information` already
    finds the common part at the fusing end (:math:`m^j`): only the clean end uses this rule then.
    ``missed_end``: also at the end that missed the message (``resend: both_ends``); otherwise only
    at the end that fused (``fusing_end``). Call it only where :func:`common_information` found no
    restart.
    """
    if mine is None or peer_after is None:
        return None
    a, b = mine.mode, header.prev_mode
    if a == NOT_FUSED and b == FUSED_CF and mine.own is not None and missed_end:   # only my message arrived
        c = mine.own
        if mine.clean:
            return c, c, peer_after
        return (c, mine.after, peer_after) if mine.after is not None else None
    if a == FUSED_CF and b == NOT_FUSED and not header.prev_clean and mine.own is not None:
        # only its message arrived, and the peer fused another link in that step
        if mine.after is not None:   # what this end sent the peer (both_ends): the same bits at both ends
            m_mine = mine.after
        elif mine.clean:   # M^i = m^i + m^j - c, as the channel filter fused it
            c = mine.channel
            m_mine = (mine.own[0] + mine.peer[0]) - c[0], (mine.own[1] + mine.peer[1]) - c[1]
        else:
            return None
        return mine.peer, m_mine, peer_after
    return None
