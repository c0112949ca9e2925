"""What one column of a Monte Carlo study is: a fusion rule, at a success probability."""
from dataclasses import dataclass
from typing import Optional


@dataclass(frozen=True)
class RunKey:
    """The key of one result of a study (hashable, ordered by its fields).

    Attributes
    ----------
    rule : str
        ``centralized``, ``isolated``, ``hs_cf``, ``hs_ci``, ``hs_ici`` or ``naive``.
    success_prob : float or None
        The message success probability, when the study sweeps it (None for rules that
        exchange nothing, and for a study at one probability).
    """

    rule: str
    success_prob: Optional[float] = None

    @property
    def name(self):
        """``hs_cf@0.5``, or the rule's name without a probability (JSON keys, tables)."""
        return self.rule if self.success_prob is None else "%s@%g" % (self.rule, self.success_prob)

    def __str__(self):
        return self.name

    @property
    def label(self):
        """Legend text: ``HS-CF, 50 %``, or the rule's name."""
        if self.success_prob is None:
            return self.rule
        return "%s, %d %%" % (self.rule.upper().replace("_", "-"), round(100 * self.success_prob))
