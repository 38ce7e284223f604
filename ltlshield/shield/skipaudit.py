"""``AuditedOnlineShield``: an ``OnlineShield`` that checks every skip and every re-synthesis.

At every skip (``log[-1].kind == "skipped"``) it synthesizes from scratch from the same counts
and compares the allowed set of every product state with the table it kept: ``checked``
counts the skips checked, ``lost`` those where a full synthesis would have changed a
decision (the skip test promises none). Skips are absorbed into the solver state the next
re-synthesis starts from (shield/absorb.py), so a wrong absorption would show in a later
table: with ``audit_resyntheses`` every table a re-synthesis installs is compared with a
full synthesis's too (``resyntheses_checked``, ``resyntheses_lost``). A re-synthesis that
only built the table from a failed skip test's absorbed values (``Resynthesis.retabled``) is
always compared, allowed sets and values (``same_values``; counted in ``retabled_checked``,
``retabled_lost`` and in the re-synthesis counters). The checks run after
the log entry is written, so their time is not in the log. The tests
(tests/test_online_skip.py, tests/test_skip_unbounded.py) and the benchmarks share it; it is
a measuring aid, not for production use (each check costs a full synthesis).
"""

from __future__ import annotations

from typing import Any

from ltlshield.shield.online import OnlineShield
from ltlshield.shield.runtime import ShieldTable

__all__ = ["AuditedOnlineShield", "allowed_sets", "same_values"]


def allowed_sets(table: ShieldTable) -> dict[tuple[int, str], frozenset[str]]:
    """``{(q, MDP state): allowed set}`` over every product state of ``table``."""
    return {(q, s): entry[1] for q, row in enumerate(table.entries) for s, entry in row.items()}


def same_values(a: ShieldTable, b: ShieldTable, tol: float = 1e-9) -> bool:
    """Whether both tables cover the same product states with the same values (per action,
    within ``tol``: each is rounded to ``table.DECIMALS`` from floats equal up to rounding)."""
    ta, tb = a.data.arrays, b.data.arrays
    if ta is None or tb is None:
        return False

    def by_pair(t: Any) -> dict[tuple[str, int], Any]:
        names = t.state_names
        pairs = zip(t.s_of.tolist(), t.q_of.tolist(), strict=True)
        return {(names[s], q): row for (s, q), row in zip(pairs, t.values, strict=True)}

    va, vb = by_pair(ta), by_pair(tb)
    return va.keys() == vb.keys() and all(abs(va[k] - vb[k]).max() <= tol for k in va)


class AuditedOnlineShield(OnlineShield):
    """An OnlineShield that, at every skipped re-synthesis (and, with ``audit_resyntheses``,
    every re-synthesis), synthesizes from scratch and compares the allowed sets with its
    table (``checked``/``lost`` for skips, ``resyntheses_checked``/``resyntheses_lost``)."""

    checked = 0
    lost = 0
    resyntheses_checked = 0
    resyntheses_lost = 0
    retabled_checked = 0
    retabled_lost = 0

    def __init__(self, *args: Any, audit_resyntheses: bool = False, **kwargs: Any) -> None:
        self.audit_resyntheses = audit_resyntheses
        super().__init__(*args, **kwargs)

    def _resynthesize(self, reason: str, s: str, q: int, action: str) -> bool:
        done = super()._resynthesize(reason, s, q, action)
        skipped = self.log[-1].kind == "skipped"
        retabled = done and self.log[-1].retabled
        if skipped or retabled or (done and self.audit_resyntheses):
            from ltlshield.shield.synthesis import Synthesizer

            full = Synthesizer(self._parts, self._synth.rule, warn_unlabelled=False)
            full.initial_states = tuple(self._starts)
            assert self.table is not None
            fresh = full.run(self.counts(), warm=False)
            differs = allowed_sets(fresh) != allowed_sets(self.table)
            if skipped:
                self.lost += differs
                self.checked += 1
            else:
                self.resyntheses_lost += differs
                self.resyntheses_checked += 1
            if retabled:
                self.retabled_lost += differs or not same_values(fresh, self.table)
                self.retabled_checked += 1
        return done
