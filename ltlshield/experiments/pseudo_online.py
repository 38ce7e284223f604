"""An ``OnlineShield`` whose observations come from a pseudo-count store.

The store (``mdp.pseudocounts.KernelPseudoCounts``) receives every recorded transition and
answers each row with float pseudo-counts; they replace the plain observation counts in the
estimate (Eq. 7: prior + pseudo-counts) used by re-synthesis and by the value check. Rows the
store reports as changed (a whole kernel neighbourhood per observation) count as new data.
It plugs into ``OnlineShield(..., store=...)`` through ``shield.protocols.CountStore``; the
value check counts the observations of the row itself (``samples``).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from ltlshield.mdp.counts import Counts
from ltlshield.shield.online import OnlineShield

if TYPE_CHECKING:
    from ltlshield.mdp.pseudocounts import KernelPseudoCounts
    from ltlshield.shield.inputs import SpecLike


class KernelStore:
    """``CountStore`` over a kernel pseudo-count store (``record``, ``row``, ``rows()`` of
    keys, ``take_changed``); ``samples`` counts the observations recorded for the row."""

    def __init__(self, store: KernelPseudoCounts) -> None:
        self.store = store
        self._samples: dict[tuple[str, str], int] = {}

    def record(self, s: str, a: str, s2: str) -> None:
        self.store.record(s, a, s2)
        self._samples[(s, a)] = self._samples.get((s, a), 0) + 1

    def row(self, s: str, a: str) -> Mapping[str, float]:
        return self.store.row(s, a)

    def rows(
        self, states: Sequence[str], actions: Sequence[str]
    ) -> Iterator[tuple[str, str, Mapping[str, float]]]:
        for s, a in list(self.store.rows()):
            yield s, a, self.store.row(s, a)

    def pop_changed(self) -> set[tuple[str, str]]:
        changed: set[tuple[str, str]] = self.store.take_changed()
        return changed

    def samples(self, s: str, a: str) -> float:
        return self._samples.get((s, a), 0)


def pseudo_count_shield(
    spec: SpecLike, prior: Counts, store: KernelPseudoCounts, **kw: Any
) -> OnlineShield:
    """An online shield learning from ``store``'s pseudo-counts (``OnlineShield``'s keywords)."""
    return OnlineShield(spec, prior, store=KernelStore(store), **kw)
