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
protocol ``OnlineShield`` learns through (``shield.protocols.CountStore``: ``record``, ``row``,
``rows``, ``samples``, ``pop_changed``; pass it as ``OnlineShield(..., store=TiedCounts(...))``)
and saves with the shield (``to_json_obj`` / ``restore``; the two functions are code and are
passed again: ``OnlineShield.load(path, store=TiedCounts(outcome_class, outcomes))``). State
and action names are text, as the online shield names them (``str()``).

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
2.0
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterator, Mapping, Sequence
from typing import Any

from ltlshield.errors import FormatError

__all__ = ["FORMAT", "TiedCounts"]

FORMAT = "ltlshield.tied-counts/1"

_AMBIGUOUS = object()

OutcomeClass = Callable[[Any, Any], Hashable | None]
Outcomes = Callable[[Any, Any], Mapping[Any, Any]]


class TiedCounts:
    """Counts pooled per outcome class; see the module docstring.

    Parameters
    ----------
    outcome_class : (s, a) -> class name or None
        Rows of one class share their effect counts; ``None``: the row is learned alone.
    outcomes : (s, a) -> {effect: successor}
        What each effect does in (s, a). Called once per row (the store caches it): a pure
        function of the row.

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
        self._succ: dict[tuple[Any, Any], Mapping[Hashable, Any]] = {}  # outcomes, cached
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

    def samples(self, s: Any, a: Any) -> float:
        """Observations behind ``row(s, a)`` (the class's and the row's own)."""
        key = (s, a)
        cls = self._class(key)
        pooled = sum(self._classes.get(cls, {}).values()) if cls is not None else 0.0
        return float(pooled + sum(self._residual.get(key, {}).values()))

    def rows(
        self, states: Sequence[Any], actions: Sequence[Any]
    ) -> Iterator[tuple[Any, Any, dict[Any, float]]]:
        """Every non-empty row among ``states`` x ``actions``."""
        if not self._classes:  # only residual rows can be non-empty
            for (s, a), row in list(self._residual.items()):
                yield s, a, dict(row)
            return
        for s in states:
            for a in actions:
                row = self.row(s, a)
                if row:
                    yield s, a, row

    def pop_changed(self) -> set[tuple[Any, Any]]:
        """Rows whose estimate changed since the last call: one pooled observation changes
        every row of its class the store has met."""
        out, self._changed = self._changed, set()
        return out

    # ------------------------------------------------------------------ inspection, saving

    def effect_counts(self, cls: Hashable) -> dict[Hashable, float]:
        """Pooled counts per effect of class ``cls`` (empty if never observed)."""
        return dict(self._classes.get(cls, {}))

    def to_json_obj(self) -> dict[str, Any]:
        """JSON-ready: class and effect counts (names as ``str``) and residual rows."""
        return {
            "kind": FORMAT,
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

    def restore(self, obj: Any, source: str = "online.json") -> None:
        """Replace the counts by those ``to_json_obj`` saved (class and effect names were saved
        as text, so ``outcome_class`` and ``outcomes`` should name them by ``str``).

        Raises
        ------
        FormatError
            If ``obj`` is not such a document (the file and JSON path are named).
        """
        if not isinstance(obj, Mapping) or obj.get("kind") != FORMAT:
            raise FormatError(f"{source}: $.store: expected a {FORMAT} count store")
        classes: dict[Hashable, dict[Hashable, float]] = {}
        raw = obj.get("classes", {})
        if not isinstance(raw, Mapping):
            raise FormatError(f"{source}: $.store.classes: expected an object")
        for c, eff in raw.items():
            if not isinstance(eff, Mapping) or not all(_count(n) for n in eff.values()):
                raise FormatError(f"{source}: $.store.classes[{c!r}]: expected effect counts")
            classes[c] = {e: float(n) for e, n in eff.items()}
        residual: dict[tuple[Any, Any], dict[Any, float]] = {}
        for k, item in enumerate(obj.get("residual", [])):
            if not (isinstance(item, list) and len(item) == 4 and _count(item[3])):
                raise FormatError(f"{source}: $.store.residual[{k}]: expected [s, a, s2, count]")
            s, a, s2, n = item
            residual.setdefault((s, a), {})[s2] = float(n)
        self._classes, self._residual = classes, residual
        for key in ("observations", "pooled", "ambiguous"):
            value = obj.get(key, 0)
            if not _count(value):
                raise FormatError(f"{source}: $.store.{key}: expected a count")
            setattr(self, key, int(value))
        self._changed = set(self._class_of) | set(residual)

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
        succ = self._succ.get((s, a))
        if succ is None:
            succ = self.outcomes(s, a)
            if not isinstance(succ, Mapping):
                raise TypeError(f"outcomes({s!r}, {a!r}) must return a mapping effect -> successor")
            self._succ[(s, a)] = succ
        return succ

    def _effect(self, s: Any, a: Any, s2: Any) -> Hashable | None:
        """The one effect of (s, a) leading to s2, None if none does, _AMBIGUOUS if several."""
        found = [e for e, t in self._outcomes(s, a).items() if t == s2]
        if len(found) > 1:
            return _AMBIGUOUS
        return found[0] if found else None


def _count(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and value >= 0
