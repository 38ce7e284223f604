"""The state space that counts and MDPs share: named states and actions, the initial state and
the state labels, plus the one validator of name-based transitions ``(s, a, s', value)``.

``Counts`` (observations) and ``MDP`` (probabilities) are both a ``StateSpace`` with arrays
over the state-action rows ``r = s * n_actions + a``; everything about names lives here, so the
two cannot drift apart. Labels are stored once per distinct set: ``label_sets[label_of[s]]``.

Examples
--------
>>> space, s_index, a_index = build_space(["s0", "s1"], ["go"], "s0", {"s1": ["bomb"]})
>>> space.n_states, space.n_actions, space.states[space.initial]
(2, 1, 's0')
>>> sorted(space.label(1)), space.labels_dict()
(['bomb'], {'s1': ['bomb']})
>>> rows, succ, vals = index_transitions(
...     [("s0", "go", "s1", 3)], s_index, a_index, where="counts")
>>> rows.tolist(), succ.tolist(), vals
([0], [1], [3])
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

from ltlshield.errors import ModelError

__all__ = [
    "StateSpace",
    "build_space",
    "index_transitions",
    "note_extends",
    "states_extend",
    "unique_names",
]

V = TypeVar("V")


@dataclass(frozen=True, eq=False)
class StateSpace:
    """Named states and actions, the initial state index and the labels of the states.

    ``label_of`` is int32[n_states], an index into ``label_sets`` (the distinct labels, the
    empty set first when some state is unlabelled). Arrays are read-only by convention.
    """

    states: tuple[str, ...]
    actions: tuple[str, ...]
    initial: int
    label_sets: tuple[frozenset[str], ...]
    label_of: np.ndarray  # int32[n_states]

    @property
    def n_states(self) -> int:
        return len(self.states)

    @property
    def n_actions(self) -> int:
        return len(self.actions)

    @property
    def space(self) -> StateSpace:
        """The plain state space (without a subclass's arrays)."""
        if type(self) is StateSpace:
            return self
        return StateSpace(self.states, self.actions, self.initial, self.label_sets, self.label_of)

    def label(self, s: int) -> frozenset[str]:
        """The propositions true in state ``s`` (an index)."""
        return self.label_sets[int(self.label_of[s])]

    def labels_dict(self) -> dict[str, list[str]]:
        """Non-empty labels by state name (the ``labels`` object of counts.json)."""
        return {
            name: sorted(self.label_sets[int(k)])
            for name, k in zip(self.states, self.label_of.tolist(), strict=True)
            if self.label_sets[int(k)]
        }

    def state_index(self, name: str) -> int:
        """Index of a state by name (a dict built on first use).

        Raises
        ------
        KeyError
            If no state has that name.
        """
        index: dict[str, int] | None = self.__dict__.get("_state_index")
        if index is None:
            index = {n: i for i, n in enumerate(self.states)}
            object.__setattr__(self, "_state_index", index)
        return index[name]


# The last few answers of ``states_extend`` (the tuples are held, so their ids stay theirs).
_EXTENDS: list[tuple[tuple[str, ...], tuple[str, ...], bool]] = []


def states_extend(new: Sequence[str], old: Sequence[str]) -> bool:
    """Whether ``new`` starts with the states of ``old`` (states found online are appended).

    An incremental re-synthesis asks this of the same two state tuples in several stages
    (the estimate, the warm solve); the comparison of 10^5 names costs ~1 ms, so the last
    answers are kept (by identity of the tuples, which are immutable)."""
    if new is old:
        return True
    if len(new) < len(old):
        return False
    if not (isinstance(new, tuple) and isinstance(old, tuple)):
        return list(new[: len(old)]) == list(old)
    for a, b, same in _EXTENDS:
        if a is new and b is old:
            return same
    same = new[: len(old)] == old
    _EXTENDS.insert(0, (new, old, same))
    del _EXTENDS[2:]
    return same


def note_extends(new: Sequence[str], old: Sequence[str]) -> None:
    """Record that the tuple ``new`` starts with the states of ``old``, known by construction
    (an incremental estimate from recorded counts, mdp/estimate_rows.py): the next
    ``states_extend(new, old)`` answers without comparing. Other sequences are not kept."""
    if new is old or not (isinstance(new, tuple) and isinstance(old, tuple)):
        return
    if not any(a is new and b is old for a, b, _ in _EXTENDS):
        _EXTENDS.insert(0, (new, old, True))
        del _EXTENDS[2:]


def unique_names(names: Sequence[str], what: str, source: str) -> dict[str, int]:
    """``{name: index}``; a repeated name is a ``ModelError`` naming ``source: what[i]``."""
    index: dict[str, int] = {}
    for i, n in enumerate(names):
        if n in index:
            raise ModelError(f"{source}: {what}[{i}]: duplicate name {n!r}")
        index[n] = i
    return index


def build_space(
    states: Sequence[str],
    actions: Sequence[str],
    initial: str,
    labels: Mapping[str, Iterable[str]],
    source: str = "model",
) -> tuple[StateSpace, dict[str, int], dict[str, int]]:
    """A validated ``StateSpace`` from names, with the state and action indices.

    Raises
    ------
    ModelError
        On a duplicate state or action name, an unknown initial state or a label of an
        unknown state (the message starts with ``source``).
    """
    s_index = unique_names(states, "states", source)
    a_index = unique_names(actions, "actions", source)
    if initial not in s_index:
        raise ModelError(f"{source}: initial: unknown state {initial!r}")
    sets: dict[frozenset[str], int] = {frozenset(): 0}
    label_of = np.zeros(len(states), dtype=np.int32)
    for name, props in labels.items():
        if name not in s_index:
            raise ModelError(f"{source}: labels: unknown state {name!r}")
        label_of[s_index[name]] = sets.setdefault(frozenset(props), len(sets))
    space = StateSpace(tuple(states), tuple(actions), s_index[initial], tuple(sets), label_of)
    return space, s_index, a_index


def index_transitions(
    items: Iterable[tuple[str, str, str, V]],
    s_index: Mapping[str, int],
    a_index: Mapping[str, int],
    *,
    where: str | Callable[[int, str], str],
    check: Callable[[V], str | None] | None = None,
    successor: str = "state",
    error: Callable[[str], Exception] = ModelError,
) -> tuple[np.ndarray, np.ndarray, list[V]]:
    """Name-based transitions ``(s, a, s', value)`` as rows ``s * n_actions + a``, successor
    indices and the values (in input order; canonicalize with ``csr.canonical_coo``).

    ``where`` names the k-th item in messages: a prefix (``"counts"`` gives ``counts[3]``) or
    ``where(k, part)`` with ``part`` one of ``"state"``, ``"action"``, ``"successor"``,
    ``"value"`` (counts.json gives JSON paths). ``check(value)`` returns why a value is bad,
    or None. ``successor`` is the word for s' in messages.

    Raises
    ------
    ModelError
        (or ``error(message)``) on the first unknown name or bad value.
    """

    def locate(k: int, part: str) -> str:
        return where(k, part) if callable(where) else f"{where}[{k}]"

    n_a = len(a_index)
    rows: list[int] = []
    succs: list[int] = []
    vals: list[V] = []
    for k, (s, a, s2, v) in enumerate(items):
        i = s_index.get(s)
        if i is None:
            raise error(f"{locate(k, 'state')}: unknown state {s!r}")
        j = a_index.get(a)
        if j is None:
            raise error(f"{locate(k, 'action')}: unknown action {a!r}")
        i2 = s_index.get(s2)
        if i2 is None:
            raise error(f"{locate(k, 'successor')}: unknown {successor} {s2!r}")
        problem = check(v) if check is not None else None
        if problem:
            raise error(f"{locate(k, 'value')}: {problem}")
        rows.append(i * n_a + j)
        succs.append(i2)
        vals.append(v)
    return np.array(rows, dtype=np.int64), np.array(succs, dtype=np.int64), vals
