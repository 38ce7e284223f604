"""``AuditedOnlineShield``: an ``OnlineShield`` that checks every skipped re-synthesis.

At every skip (``log[-1].kind == "skipped"``) it synthesizes from scratch from the same counts
and compares the allowed set of every product state with the table it kept: ``checked``
counts the skips checked, ``lost`` those where a full synthesis would have changed a
decision (the skip test promises none). The check runs after the log entry is written, so
its time is not in the log. The tests (tests/test_online_skip.py) and the benchmark
(benchmarks/bench_incremental.py) share it; it is a measuring aid, not for production use
(each skip costs a full synthesis).
"""

from __future__ import annotations

from ltlshield.shield.online import OnlineShield
from ltlshield.shield.runtime import ShieldTable

__all__ = ["AuditedOnlineShield", "allowed_sets"]


def allowed_sets(table: ShieldTable) -> dict[tuple[int, str], frozenset[str]]:
    """``{(q, MDP state): allowed set}`` over every product state of ``table``."""
    return {(q, s): entry[1] for q, row in enumerate(table.entries) for s, entry in row.items()}


class AuditedOnlineShield(OnlineShield):
    """An OnlineShield that, at every skipped re-synthesis, synthesizes from scratch and
    compares the allowed sets with the table it kept (``checked``, ``lost``)."""

    checked = 0
    lost = 0

    def _resynthesize(self, reason: str, s: str, q: int, action: str) -> bool:
        done = super()._resynthesize(reason, s, q, action)
        if self.log[-1].kind == "skipped":
            from ltlshield.shield.synthesis import Synthesizer

            full = Synthesizer(self._parts, self._synth.rule, warn_unlabelled=False)
            full.initial_states = tuple(self._starts)
            assert self.table is not None
            fresh = full.run(self.counts(), warm=False)
            self.lost += allowed_sets(fresh) != allowed_sets(self.table)
            self.checked += 1
        return done
