"""The deterministic safety automaton: the value every later stage consumes.

States are ``0 .. n_states-1``; the rejecting sink is implicit (index ``SINK = -1``): a letter
that no edge of a state accepts leads to the sink. Guards are Boolean functions over the atomic
propositions kept as a disjunction of cubes (sum of products), so the object needs neither BDDs
nor a parser and the runtime can evaluate it with the standard library alone.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

# The guard values and their evaluation live in ``guards`` (with the DNF reader the runtime
# uses); they are part of the automaton's vocabulary, so this module re-exports them.
from ltlshield.automata.guards import (
    Cube,
    Guard,
    Literal,
    cube_holds,
    guard_holds,
    guard_to_text,
    parse_guard,
)

__all__ = [
    "SINK",
    "Cube",
    "Edge",
    "Guard",
    "Literal",
    "SafetyAutomaton",
    "automaton_from_json_obj",
    "cube_holds",
    "guard_holds",
    "guard_to_text",
]

SINK = -1


@dataclass(frozen=True)
class Edge:
    """An edge ``src -> dst`` taken on the letters that satisfy ``guard`` (a DNF)."""

    src: int
    guard: Guard
    dst: int


@dataclass(frozen=True)
class SafetyAutomaton:
    """A complete-by-sink deterministic automaton; a word is accepted iff it never hits the sink.

    ``edges`` never point to the sink; guards leaving one state are pairwise disjoint.
    ``names`` optionally gives each state the formula (obligation) it stands for.

    Raises
    ------
    ValueError
        When an edge points outside ``0 .. n_states-1``.

    Examples
    --------
    >>> from ltlshield.automata.guards import parse_guard
    >>> aut = SafetyAutomaton(("wall",), 1, 0, (Edge(0, parse_guard("!wall", ("wall",)), 0),))
    >>> aut.step(0, {"wall"}), aut.step(0, set())
    (-1, 0)
    >>> aut.transition_table([set(), {"wall"}]).tolist()
    [[0, -1]]
    """

    ap: tuple[str, ...]
    n_states: int
    initial: int
    edges: tuple[Edge, ...]
    names: tuple[str, ...] = ()
    formula: str = ""
    _out: dict[int, list[Edge]] = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.n_states < 1 and self.initial != SINK:
            raise ValueError("an automaton has at least one state unless its initial is the sink")
        out: dict[int, list[Edge]] = {q: [] for q in range(self.n_states)}
        for e in self.edges:
            if not (0 <= e.src < self.n_states and 0 <= e.dst < self.n_states):
                raise ValueError(f"edge {e} out of range for {self.n_states} states")
            out[e.src].append(e)
        object.__setattr__(self, "_out", out)

    def out_edges(self, q: int) -> list[Edge]:
        """The edges leaving ``q`` (none for the sink or a state out of range)."""
        return self._out.get(q, [])

    def step(self, q: int, letter: Iterable[str]) -> int:
        """Successor of ``q`` reading the set of true propositions ``letter`` (SINK if rejected)."""
        if q == SINK:
            return SINK
        letter_set = frozenset(letter)
        for e in self._out[q]:
            if guard_holds(e.guard, letter_set, self.ap):
                return e.dst
        return SINK

    def letters_matrix(self, letters: Sequence[Iterable[str]]) -> np.ndarray:
        """Boolean matrix (len(letters), len(ap)): which automaton propositions each letter sets."""
        index = {p: i for i, p in enumerate(self.ap)}
        mat = np.zeros((len(letters), len(self.ap)), dtype=bool)
        for row, letter in enumerate(letters):
            for p in letter:
                i = index.get(p)
                if i is not None:
                    mat[row, i] = True
        return mat

    def transition_table(self, letters: Sequence[Iterable[str]] | np.ndarray) -> np.ndarray:
        """δ for many letters at once: int32 array (n_states, n_letters), SINK where rejected.

        ``letters`` is a sequence of proposition sets or a boolean matrix from ``letters_matrix``.
        Vectorized over letters; the loop runs over edges and cubes only.
        """
        mat = letters if isinstance(letters, np.ndarray) else self.letters_matrix(letters)
        table = np.full((max(self.n_states, 0), mat.shape[0]), SINK, dtype=np.int32)
        for e in self.edges:
            hit = np.zeros(mat.shape[0], dtype=bool)
            for cube in e.guard:
                m = np.ones(mat.shape[0], dtype=bool)
                for i, pol in cube:
                    m &= mat[:, i] if pol else ~mat[:, i]
                hit |= m
            table[e.src, hit] = e.dst
        return table

    def to_json_obj(self) -> dict[str, object]:
        """The ``automaton`` object of shield.json: guards as Spot-syntax DNF strings."""
        return {
            "ap": list(self.ap),
            "initial": self.initial,
            "states": self.n_states,
            "edges": [[e.src, guard_to_text(e.guard, self.ap), e.dst] for e in self.edges],
            **({"names": list(self.names)} if self.names else {}),
        }


def automaton_from_json_obj(obj: Mapping[str, object]) -> SafetyAutomaton:
    """Inverse of ``SafetyAutomaton.to_json_obj`` (guards parsed with the runtime's DNF reader).

    Raises
    ------
    FormatError
        For a guard that does not parse (a ``ValueError``).

    Examples
    --------
    >>> from ltlshield.automata.translate import translate
    >>> obj = translate("G(a -> X !a)").to_json_obj()
    >>> obj["edges"]
    [[0, '!a', 0], [0, 'a', 1], [1, '!a', 0]]
    >>> automaton_from_json_obj(obj).step(1, {"a"})
    -1
    """
    ap = tuple(str(p) for p in obj["ap"])  # type: ignore[attr-defined]
    edges = tuple(
        Edge(int(src), parse_guard(str(text), ap), int(dst))
        for src, text, dst in obj["edges"]  # type: ignore[attr-defined]
    )
    names_obj = obj.get("names", ())
    names = tuple(str(n) for n in names_obj) if isinstance(names_obj, list) else ()
    return SafetyAutomaton(ap, int(obj["states"]), int(obj["initial"]), edges, names)  # type: ignore[call-overload]
