"""The online shield's cursor (``OnlineCursor``), log entry (``Resynthesis``), ``NotStartedError``.

An ``OnlineCursor`` is one agent's position in an ``OnlineShield`` (shield/online.py): the
stepping API of ``Shield`` over the shared table, with ``record`` and a ``step`` that reports
re-syntheses; it forwards to its owner, the ``CursorOwner`` protocol below (so this module does
not import the online shield). ``Resynthesis`` is one entry of the re-synthesis log.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from ltlshield.errors import RuntimeShieldError
from ltlshield.shield.runtime import Shield, state_name

__all__ = ["CursorOwner", "NotStartedError", "OnlineCursor", "Resynthesis"]


class CursorOwner(Protocol):
    """What a cursor needs of the online shield that made it."""

    _actions: tuple[str, ...]

    def _reset(self, cursor: OnlineCursor, state: Hashable | None, q: int | None) -> None: ...

    def _step(self, cursor: OnlineCursor, action: str, next_state: Hashable) -> bool: ...

    def record(self, s: Hashable, a: str, s2: Hashable) -> None: ...

    def cursor(self) -> OnlineCursor: ...


@dataclass(frozen=True)
class Resynthesis:
    """One entry of the re-synthesis log."""

    step: int  # the OnlineShield's step counter when it happened
    reason: str  # "violation", "value", "new state" or what resynthesize() was given
    state: str  # the MDP state and automaton state where the unsafe state was detected
    q: int
    action: str
    seconds: float  # wall time of estimate + synthesize
    changed: int  # product states whose allowed set changed (or that are newly covered)
    observations: int  # total recorded transitions at that point
    warm: bool = False  # the finite-horizon warm path was used (else a full solve)
    recomputed: int = 0  # product states whose values were recomputed (all of them if not warm)
    kind: str = "full"  # "skipped" (no decision could change), "incremental" or "full"
    decisions: int = 0  # product states whose allowed *set* changed (or that are newly covered)
    not_skipped: str = ""  # why the skip test did not skip ("" if it skipped or was not asked)
    absorbed: bool = False  # a skip committed into the solver state (shield/absorb.py)
    # an incremental re-synthesis that only built the table: the skip test's values,
    # absorbed although decisions change (online.py ``_retable``)
    retabled: bool = False


class NotStartedError(RuntimeShieldError, AttributeError):
    """The online shield knows no state yet (an AttributeError too, so ``hasattr`` and
    protocol checks see "not available yet" rather than a crash)."""


class _NotStarted:
    """Stands in for the shield before any state is known: every use says what to do."""

    def __getattr__(self, name: str) -> Any:
        raise NotStartedError(
            "the online shield knows no state yet: call reset(state) first "
            "(or give a Counts prior or initial_states)"
        )


class OnlineCursor:
    """One agent's position in an ``OnlineShield``: the stepping API of ``Shield`` plus
    ``record``; ``step`` returns whether it re-synthesized. Shares the table, the model and
    the count store with the shield that made it (``OnlineShield.cursor()``)."""

    __slots__ = ("__weakref__", "_owner", "shield")

    def __init__(self, owner: CursorOwner, shield: Shield | _NotStarted) -> None:
        self._owner = owner
        self.shield: Shield = shield  # type: ignore[assignment]

    # ------------------------------------------------------------------ stepping

    def reset(self, state: Hashable | None = None, q: int | None = None) -> None:
        """Start an episode in ``state`` (a state met for the first time is learned)."""
        self._owner._reset(self, state, q)

    def allowed(self) -> list[str]:
        return self.shield.allowed()

    def is_allowed(self, action: str) -> bool:
        return self.shield.is_allowed(action)

    def mask(self) -> np.ndarray:
        return self.shield.mask()

    def choose(self, candidates: Sequence[str]) -> str:
        return self.shield.choose(candidates)

    def value(self, action: str) -> float:
        return self.shield.value(action)

    def values(self) -> dict[str, float]:
        return self.shield.values()

    def allowed_in(self, state: Hashable, q: int) -> list[str]:
        return self.shield.allowed_in(state_name(state), q)

    def values_in(self, state: Hashable, q: int) -> dict[str, float]:
        return self.shield.values_in(state_name(state), q)

    def step(self, action: str, next_state: Hashable) -> bool:
        """Advance like ``Shield.step``; re-synthesize if an unsafe state was reached.

        Returns True when an unsafe state was reached and the shield re-synthesized -- or
        skipped the re-synthesis because no decision could change (``log[-1].kind ==
        "skipped"``). Every cursor continues from its product state in the new table, or from
        the automaton's initial state after a violation.
        """
        return self._owner._step(self, action, next_state)

    def record(self, s: Hashable, a: str, s2: Hashable) -> None:
        """Count one observed transition (shared by every cursor of the shield)."""
        self._owner.record(s, a, s2)

    def cursor(self) -> OnlineCursor:
        """A new cursor over the same online shield."""
        return self._owner.cursor()

    # ------------------------------------------------------------------ inspection

    @property
    def state(self) -> str:
        return self.shield.state

    @property
    def q(self) -> int:
        return self.shield.q

    @property
    def fallback(self) -> bool:
        return self.shield.fallback

    @property
    def known(self) -> bool:
        return self.shield.known

    @property
    def actions(self) -> tuple[str, ...]:
        return self._owner._actions

    @property
    def decisions(self) -> int:
        return self.shield.decisions

    @property
    def interventions(self) -> int:
        return self.shield.interventions

    @property
    def violations(self) -> int:
        return self.shield.violations

    @property
    def unknown_visits(self) -> int:
        return self.shield.unknown_visits

    def counters(self) -> dict[str, int]:
        """decisions, interventions, violations and unknown_visits."""
        return self.shield.counters()

    def reset_counters(self) -> None:
        self.shield.reset_counters()
