"""Small protocols of the shield layer: what a wrapper drives, what learns, where counts live.

- ``DrivableShield``: what ``ShieldWrapper`` (and any training loop) needs from a shield:
  ``Shield``, ``ShieldCursor``, ``OnlineShield`` and its cursors all satisfy it.
- ``Learner``: a shield that learns from executed transitions (``record``); the wrapper
  records every executed transition of a learner before stepping it.
- ``CountStore``: where an ``OnlineShield`` keeps its observations. The default is one count
  per (state, action, successor) (``shield.store.CellCounts``); a pooled store (counts shared
  by an outcome class, e.g. "slipped left" anywhere on the map) plugs in through the same
  four methods.

Standard library and numpy only (the runtime may import it).

>>> from ltlshield.shield.store import CellCounts
>>> isinstance(CellCounts(), CountStore)
True
"""

from __future__ import annotations

from collections.abc import Hashable, Iterable, Mapping, Sequence
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["CountStore", "DrivableShield", "Learner"]


@runtime_checkable
class DrivableShield(Protocol):
    """A shield a wrapper can drive: one agent's position in a shield, and how to move it."""

    @property
    def actions(self) -> tuple[str, ...]:
        """Action names, in the shield's order (``mask()`` follows it)."""
        ...

    @property
    def state(self) -> str:
        """The current MDP state's name."""
        ...

    def reset(self, state: Hashable | None = None, q: int | None = None) -> None:
        """Start an episode in ``state``."""
        ...

    def allowed(self) -> list[str]:
        """Actions allowed now, safest first."""
        ...

    def mask(self) -> np.ndarray:
        """bool[n_actions] in ``actions`` order: allowed now."""
        ...

    def choose(self, candidates: Sequence[str]) -> str:
        """The first allowed candidate, else the safest allowed action."""
        ...

    def step(self, action: str, next_state: Hashable) -> object:
        """``action`` was executed and ``next_state`` reached (online shields return whether
        they re-synthesized)."""
        ...

    def cursor(self) -> DrivableShield:
        """A new independent cursor over the same table (and count store): one per
        vectorized sub-environment."""
        ...


@runtime_checkable
class Learner(Protocol):
    """Something that learns from executed transitions (an online shield)."""

    def record(self, s: Hashable, a: str, s2: Hashable) -> None:
        """One observed transition: action ``a`` in state ``s`` reached ``s2``."""
        ...


@runtime_checkable
class CountStore(Protocol):
    """Observations an online shield estimates its model from (names of states and actions).

    ``row(s, a)`` is what the data say about P(s, a, .) as weights (counts, possibly
    fractional for a pooled store); it may name successor states never recorded (a pooled
    store predicts them), which the online shield then adds to its model.
    """

    def record(self, s: str, a: str, s2: str) -> None:
        """Count one observed transition."""
        ...

    def row(self, s: str, a: str) -> Mapping[str, float]:
        """Successor weights of (s, a); empty when nothing is known."""
        ...

    def rows(
        self, states: Sequence[str], actions: Sequence[str]
    ) -> Iterable[tuple[str, str, Mapping[str, float]]]:
        """Every non-empty row among ``states`` x ``actions`` (any order)."""
        ...

    def pop_changed(self) -> set[tuple[str, str]]:
        """The rows whose weights changed since the last call (and forget them). One
        ``record`` may change many rows (a pooled or kernel store)."""
        ...

    def samples(self, s: str, a: str) -> float:
        """How many observations stand behind row (s, a) (cumulative; a pooled store counts
        those of the row's class). The online value check runs after ``min_new_samples``
        new ones."""
        ...
