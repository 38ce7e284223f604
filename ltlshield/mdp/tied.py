"""Tied parameters: transition counts pooled per *outcome class*, so shared noise is learned once.

A per-cell count store learns P(s, a, .) separately for every state-action row: a 10 % action
noise that is the same in every cell is paid for again in every cell. ``TiedCounts`` lets the
user say what is shared:

- ``outcome_class(s, a)`` names the class of a row (e.g. ``"forward"`` for every forward move,
  or ``"move"`` for every move of a slippery lake), or returns ``None`` for a row learned alone;
- ``outcomes(s, a)`` names the *effects* a transition from (s, a) can have and the successor
  each one leads to there (e.g. ``{"intended": s_front, "slip left": s_left, "stayed": s}``).

An observed transition (s, a) -> s2 is attributed to the effect whose successor is s2 and
counted once for the class, so every row of the class sees it. ``row(s, a)`` rebuilds the
row from the class counts: ``{outcomes(s, a)[e]: n_e}``, effects reaching the same successor
added up. A transition that no effect explains (the user's effects miss something) is counted
for its own row only (``residual``), so a surprise is never lost. One that several effects
explain at once (in a corner, a slip into the border is the same "stayed" as the intended move
into it) cannot be attributed without bias and tells nothing the class does not: it is counted
in ``ambiguous`` and otherwise ignored.

The store is plain Python over dictionaries (no shield imports): it implements the count-store
protocol ``OnlineShield`` learns through (``record``, ``row``, ``samples``, ``take_changed``)
and saves as JSON (``to_dict`` / ``from_dict``; the two functions are code and are passed
again when loading).

Examples
--------
A line of cells where every move slips (stays) with some probability: two observations in
cell 0 are enough to estimate the move in cell 5 too.

>>> def outcomes(s, a):
...     return {"moved": s + (1 if a == "right" else -1), "stayed": s}
>>> store = TiedCounts(lambda s, a: "move", outcomes)
>>> store.record(0, "right", 1)
>>> store.record(0, "right", 0)
>>> store.row(5, "left")
{4: 1.0, 5: 1.0}
>>> store.samples(5, "left")
2
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable, Mapping
from typing import Any

__all__ = ["FORMAT", "RowCounts", "TiedCounts"]

FORMAT = "ltlshield.tied-counts/1"

_AMBIGUOUS = object()

OutcomeClass = Callable[[Any, Any], Hashable | None]
Outcomes = Callable[[Any, Any], Mapping[Any, Any]]


class RowCounts:
    """The per-cell store: one count per (s, a, s2), nothing shared (the baseline of
    ``TiedCounts``, same protocol).

    >>> store = RowCounts()
    >>> store.record("a", "go", "b"); store.record("a", "go", "b")
    >>> store.row("a", "go"), store.row("b", "go"), sorted(store.take_changed())
    ({'b': 2.0}, {}, [('a', 'go')])
    """

    def __init__(self) -> None:
        self._rows: dict[tuple[Any, Any], dict[Any, float]] = {}
        self._changed: set[tuple[Any, Any]] = set()
        self.observations = 0

    def record(self, s: Any, a: Any, s2: Any) -> None:
        """Count one observed transition."""
        row = self._rows.setdefault((s, a), {})
        row[s2] = row.get(s2, 0.0) + 1.0
        self._changed.add((s, a))
        self.observations += 1

    def row(self, s: Any, a: Any) -> dict[Any, float]:
        """Observed successors of (s, a) with their counts (empty if never observed)."""
        return dict(self._rows.get((s, a), {}))

    def samples(self, s: Any, a: Any) -> int:
        """Observations behind ``row(s, a)``."""
        return int(sum(self._rows.get((s, a), {}).values()))

    def take_changed(self) -> set[tuple[Any, Any]]:
        """The rows whose estimate changed since the last call (then forgotten)."""
        out, self._changed = self._changed, set()
        return out

    def to_dict(self) -> dict[str, Any]:
        rows = [[s, a, s2, n] for (s, a), row in self._rows.items() for s2, n in row.items()]
        return {"format": "ltlshield.row-counts/1", "rows": rows}


class TiedCounts:
    """Counts pooled per outcome class; see the module docstring.

    Parameters
    ----------
    outcome_class : (s, a) -> class name or None
        Rows of one class share their effect counts; ``None``: the row is learned alone.
    outcomes : (s, a) -> {effect: successor}
        What each effect does in (s, a). Called for every row of a class the store is asked
        about, so it should be cheap (or cached by the caller).

    Raises
    ------
    TypeError
        If ``outcome_class`` or ``outcomes`` is not callable, or ``outcomes`` does not return
        a mapping.
    """

    def __init__(self, outcome_class: OutcomeClass, outcomes: Outcomes) -> None:
        if not callable(outcome_class) or not callable(outcomes):
            raise TypeError("TiedCounts needs two functions: outcome_class(s, a), outcomes(s, a)")
        self.outcome_class = outcome_class
        self.outcomes = outcomes
        self._classes: dict[Hashable, dict[Hashable, float]] = {}  # class -> effect -> count
        self._residual: dict[tuple[Any, Any], dict[Any, float]] = {}
        self._members: dict[Hashable, set[tuple[Any, Any]]] = {}  # rows seen, per class
        self._class_of: dict[tuple[Any, Any], Hashable | None] = {}
        self._changed: set[tuple[Any, Any]] = set()
        self.observations = 0
        self.pooled = 0  # observations attributed to a class
        self.ambiguous = 0  # observations several effects explain (ignored)

    # ------------------------------------------------------------------ protocol

    def record(self, s: Any, a: Any, s2: Any) -> None:
        """Count one observed transition: for its class if one effect explains it, else for
        its own row only."""
        key = (s, a)
        cls = self._class(key)
        self.observations += 1
        effect = None if cls is None else self._effect(s, a, s2)
        if effect is _AMBIGUOUS:
            self.ambiguous += 1
            return
        if effect is None:
            row = self._residual.setdefault(key, {})
            row[s2] = row.get(s2, 0.0) + 1.0
            self._changed.add(key)
            return
        counts = self._classes.setdefault(cls, {})
        counts[effect] = counts.get(effect, 0.0) + 1.0
        self.pooled += 1
        self._changed |= self._members[cls]

    def row(self, s: Any, a: Any) -> dict[Any, float]:
        """The counts behind the estimate of P(s, a, .): the class's effects mapped to their
        successors in (s, a), plus the row's own residual observations."""
        key = (s, a)
        cls = self._class(key)
        out = dict(self._residual.get(key, {}))
        if cls is not None and cls in self._classes:
            succ = self._outcomes(s, a)
            for effect, n in self._classes[cls].items():
                if effect in succ:
                    s2 = succ[effect]
                    out[s2] = out.get(s2, 0.0) + n
        return out

    def samples(self, s: Any, a: Any) -> int:
        """Observations behind ``row(s, a)`` (the class's and the row's own)."""
        key = (s, a)
        cls = self._class(key)
        pooled = sum(self._classes.get(cls, {}).values()) if cls is not None else 0.0
        return int(pooled + sum(self._residual.get(key, {}).values()))

    def take_changed(self) -> set[tuple[Any, Any]]:
        """Rows whose estimate changed since the last call: one pooled observation changes
        every row of its class the store has met."""
        out, self._changed = self._changed, set()
        return out

    # ------------------------------------------------------------------ inspection, saving

    def effect_counts(self, cls: Hashable) -> dict[Hashable, float]:
        """Pooled counts per effect of class ``cls`` (empty if never observed)."""
        return dict(self._classes.get(cls, {}))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: class and effect counts (names as ``str``) and residual rows."""
        return {
            "format": FORMAT,
            "classes": {
                str(c): {str(e): n for e, n in eff.items()} for c, eff in self._classes.items()
            },
            "residual": [
                [s, a, s2, n] for (s, a), row in self._residual.items() for s2, n in row.items()
            ],
            "observations": self.observations,
            "pooled": self.pooled,
            "ambiguous": self.ambiguous,
        }

    @classmethod
    def from_dict(
        cls, doc: Mapping[str, Any], outcome_class: OutcomeClass, outcomes: Outcomes
    ) -> TiedCounts:
        """Rebuild a store saved by ``to_dict`` (class and effect names were saved as text,
        so ``outcome_class`` and ``outcomes`` should name them by ``str``).

        Raises
        ------
        ValueError
            If ``doc`` is not a tied-counts document.
        """
        if not isinstance(doc, Mapping) or doc.get("format") != FORMAT:
            raise ValueError(f"expected a {FORMAT} document")
        store = cls(outcome_class, outcomes)
        for c, eff in dict(doc.get("classes", {})).items():
            store._classes[c] = {e: float(n) for e, n in dict(eff).items()}
        for item in doc.get("residual", []):
            s, a, s2, n = _residual_item(item)
            store._residual.setdefault((s, a), {})[s2] = float(n)
        store.observations = int(doc.get("observations", 0))
        store.pooled = int(doc.get("pooled", 0))
        store.ambiguous = int(doc.get("ambiguous", 0))
        return store

    # ------------------------------------------------------------------ helpers

    def _class(self, key: tuple[Any, Any]) -> Hashable | None:
        try:
            return self._class_of[key]
        except KeyError:
            cls = self.outcome_class(*key)
            self._class_of[key] = cls
            if cls is not None:
                self._members.setdefault(cls, set()).add(key)
            return cls

    def _outcomes(self, s: Any, a: Any) -> Mapping[Hashable, Any]:
        succ = self.outcomes(s, a)
        if not isinstance(succ, Mapping):
            raise TypeError(f"outcomes({s!r}, {a!r}) must return a mapping effect -> successor")
        return succ

    def _effect(self, s: Any, a: Any, s2: Any) -> Hashable | None:
        """The one effect of (s, a) leading to s2, None if none does, _AMBIGUOUS if several."""
        found = [e for e, t in self._outcomes(s, a).items() if t == s2]
        if len(found) > 1:
            return _AMBIGUOUS
        return found[0] if found else None


def _residual_item(item: Iterable[Any]) -> tuple[Any, Any, Any, float]:
    parts = list(item)
    if len(parts) != 4:
        raise ValueError(f"residual entries are [s, a, s2, count], got {parts!r}")
    s, a, s2, n = parts
    return (
        (tuple(s) if isinstance(s, list) else s),
        a,
        (tuple(s2) if isinstance(s2, list) else s2),
        float(n),
    )
