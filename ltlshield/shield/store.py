"""``CellCounts``: the default count store of an online shield, one count per transition.

N(s, a -> s') kept in a dictionary per (s, a); ``pop_changed`` says which rows changed since
the online shield last re-synthesized (the warm start's hint). It satisfies
``shield.protocols.CountStore``; ``to_json_obj``/``restore`` let ``OnlineShield.save`` and
``OnlineShield.load`` resume it exactly.

>>> store = CellCounts()
>>> store.record("a", "go", "b"); store.record("a", "go", "b")
>>> dict(store.row("a", "go")), store.pop_changed(), store.pop_changed()
({'b': 2}, {('a', 'go')}, set())
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from itertools import repeat, starmap
from typing import Any

from ltlshield.errors import FormatError

__all__ = ["CellCounts"]

_EMPTY: Mapping[str, float] = {}


class CellCounts:
    """Per-cell observation counts (see the module docstring)."""

    __slots__ = ("_changed", "_rows", "_totals", "total")

    def __init__(self) -> None:
        # per row its successors' counts (insertion order: the order observed)
        self._rows: dict[tuple[str, str], dict[str, int]] = {}
        self._totals: dict[tuple[str, str], int] = {}
        self._changed: set[tuple[str, str]] = set()
        self.total = 0

    def record(self, s: str, a: str, s2: str) -> None:
        key = (s, a)
        row = self._rows.get(key)
        if row is None:
            row = self._rows[key] = {}
            self._totals[key] = 0
        row[s2] = row.get(s2, 0) + 1
        self._totals[key] += 1
        self._changed.add(key)
        self.total += 1

    def row(self, s: str, a: str) -> Mapping[str, float]:
        return self._rows.get((s, a), _EMPTY)

    def samples(self, s: str, a: str) -> float:
        return self._totals.get((s, a), 0)

    def rows_of(self, keys: Iterable[tuple[str, str]]) -> list[Mapping[str, float]]:
        """``[row(s, a) for s, a in keys]`` by one ``map`` (the online model re-reads the
        rows with new data this way; not part of ``CountStore``: it falls back on ``row``
        for stores without it). A subclass's own ``row`` is honoured."""
        if type(self).row is not CellCounts.row:
            return list(starmap(self.row, keys))
        return list(map(self._rows.get, keys, repeat(_EMPTY)))

    def rows(
        self, states: Sequence[str], actions: Sequence[str]
    ) -> Iterator[tuple[str, str, Mapping[str, float]]]:
        for (s, a), row in self._rows.items():
            yield s, a, row

    def pop_changed(self) -> set[tuple[str, str]]:
        changed, self._changed = self._changed, set()
        return changed

    # ------------------------------------------------------------------ persistence

    def to_json_obj(self) -> dict[str, Any]:
        """``{"kind": "cells", "counts": {s: {a: {s2: n}}}}``."""
        out: dict[str, dict[str, dict[str, int]]] = {}
        for (s, a), row in self._rows.items():
            out.setdefault(s, {})[a] = dict(row)
        return {"kind": "cells", "counts": out}

    def restore(self, obj: Any, source: str = "online.json") -> None:
        """Replace the counts by those of ``to_json_obj`` (validated: FormatError)."""
        if not isinstance(obj, dict) or obj.get("kind") != "cells":
            raise FormatError(f"{source}: $.store: expected a cell count store")
        counts = obj.get("counts")
        if not isinstance(counts, dict):
            raise FormatError(f"{source}: $.store.counts: expected an object")
        rows: dict[tuple[str, str], dict[str, int]] = {}
        total = 0
        for s, by_action in counts.items():
            if not isinstance(by_action, dict):
                raise FormatError(f"{source}: $.store.counts[{s!r}]: expected an object")
            for a, row in by_action.items():
                path = f"$.store.counts[{s!r}][{a!r}]"
                if not isinstance(row, dict):
                    raise FormatError(f"{source}: {path}: expected an object")
                for s2, n in row.items():
                    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
                        raise FormatError(
                            f"{source}: {path}[{s2!r}]: expected a positive integer, got {n!r}"
                        )
                    total += n
                rows[(s, a)] = dict(row)
        self._rows, self._changed, self.total = rows, set(rows), total
        self._totals = {key: sum(row.values()) for key, row in rows.items()}
