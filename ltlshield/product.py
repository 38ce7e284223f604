"""The product of an MDP with a safety automaton, restricted to reachable product states.

Convention (DESIGN.md, "Semantics of the product"): in product state (s, q) taking action a the
automaton reads the letter ``L(s) ∪ props(a)`` and moves to ``q' = δ(q, letter)``; the MDP moves
to s' with P(s, a, s'). If q' is the sink the action violates at once: its product row has no
successors (so every solver gives it value 0), and ``next_q`` is SINK. Unknown MDP rows also
have no successors. The product is built breadth-first, one frontier at a time, by array
operations; product indices are in discovery order (the initial states first).

Examples
--------
>>> from ltlshield.automata.translate import translate
>>> from ltlshield.mdp.generate import edge_pit_mdp
>>> mdp = edge_pit_mdp()
>>> product = build_product(translate("G !pit"), mdp)
>>> product.n_states, product.s_of.tolist(), product.q_of.tolist()
(3, [0, 1, 2], [0, 0, 0])
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ltlshield.automata import letters
from ltlshield.automata.safety import SINK, SafetyAutomaton
from ltlshield.errors import ModelError
from ltlshield.mdp.csr import distinct, entries_of_rows
from ltlshield.mdp.model import MDP

if TYPE_CHECKING:  # networkx is imported only when the graph is asked for
    import networkx as nx


@dataclass(frozen=True, eq=False)
class ProductMDP:
    """Reachable product states ``p`` = (s_of[p], q_of[p]) with CSR rows ``p * n_actions + a``.

    ``next_q[row]`` is the automaton state after the row's letter (SINK when the action violates
    at once: such rows, and unknown MDP rows, have no successors). Build it with
    ``build_product``.

    Examples
    --------
    >>> from ltlshield.automata.translate import translate
    >>> from ltlshield.mdp.estimate import mdp_from_transitions
    >>> mdp = mdp_from_transitions(["s", "t"], ["go", "stay"], "s", {"t": ["bad"]},
    ...                            [("s", "go", "t", 1.0), ("s", "stay", "s", 1.0)])
    >>> p = build_product(translate("G !bad"), mdp)
    >>> p.n_states, p.next_q.tolist()
    (2, [0, 0, -1, -1])
    """

    mdp: MDP
    automaton: SafetyAutomaton
    s_of: np.ndarray  # int32[n]
    q_of: np.ndarray  # int32[n]
    initial: int  # product index of (mdp.initial, automaton.initial) -- or of initial_states[0]
    initial_states: np.ndarray  # int32: product indices of the requested start states
    next_q: np.ndarray  # int32[n * n_actions]: δ(q, L(s) ∪ props(a)), SINK if violating
    known: np.ndarray  # bool[n * n_actions]: the MDP row (s, a) has data
    row_ptr: np.ndarray  # int64[n * n_actions + 1]
    succ: np.ndarray  # int32[nnz]: product indices
    prob: np.ndarray  # float64[nnz]
    sorted_keys: np.ndarray  # int64[n]: s * n_q + q, sorted
    sorted_index: np.ndarray  # int32[n]: product index of sorted_keys[i]

    @property
    def n_states(self) -> int:
        return int(self.s_of.shape[0])

    @property
    def n_actions(self) -> int:
        return self.mdp.n_actions

    @property
    def n_transitions(self) -> int:
        return int(self.succ.shape[0])

    @property
    def enabled(self) -> np.ndarray:
        """bool[n * n_actions]: rows that neither violate at once nor lack data."""
        return np.diff(self.row_ptr) > 0

    @property
    def violating(self) -> np.ndarray:
        """bool[n * n_actions]: rows whose action violates the specification at once."""
        return self.next_q == SINK

    def index_of(self, s: np.ndarray | int, q: np.ndarray | int) -> np.ndarray:
        """Product indices of the pairs (s, q), vectorized; -1 where (s, q) is not reachable."""
        n_q = max(self.automaton.n_states, 1)
        s_arr, q_arr = np.asarray(s, dtype=np.int64), np.asarray(q, dtype=np.int64)
        key = s_arr * n_q + q_arr
        pos = np.searchsorted(self.sorted_keys, key)
        pos_c = np.minimum(pos, max(self.n_states - 1, 0))
        valid = (q_arr >= 0) & (q_arr < n_q) & (s_arr >= 0)
        hit = valid & (pos < self.n_states) & (self.sorted_keys[pos_c] == key)
        return np.where(hit, self.sorted_index[pos_c], -1).astype(np.int64)

    def to_networkx(self) -> nx.MultiDiGraph:
        """A ``networkx.MultiDiGraph`` for inspection only: nodes p with ``s``/``q``, edges per
        (action, successor) with ``prob``; violating actions lead to the node ``"sink"``."""
        import networkx as nx

        g = nx.MultiDiGraph()
        states, actions = self.mdp.states, self.mdp.actions
        for p in range(self.n_states):
            g.add_node(p, s=states[int(self.s_of[p])], q=int(self.q_of[p]))
        g.add_node("sink", s=None, q=SINK)
        n_a = self.n_actions
        for r in range(self.n_states * n_a):
            p, a = divmod(r, n_a)
            if self.next_q[r] == SINK:
                g.add_edge(p, "sink", action=actions[a], prob=1.0)
            for j in range(int(self.row_ptr[r]), int(self.row_ptr[r + 1])):
                g.add_edge(p, int(self.succ[j]), action=actions[a], prob=float(self.prob[j]))
        return g


class KeyIndex:
    """Product index per key s * n_q + q: a dense int32 table when the key space is at most
    2^27 (512 MB), else a sorted key array searched with ``searchsorted`` (large monitors)."""

    DENSE_LIMIT = 2**27

    def __init__(self, n_keys: int) -> None:
        self.dense = np.full(n_keys, -1, dtype=np.int32) if n_keys <= self.DENSE_LIMIT else None
        self.keys = np.zeros(0, dtype=np.int64)
        self.values = np.zeros(0, dtype=np.int32)

    def add(self, keys: np.ndarray, first: int) -> None:
        """Give the new distinct ``keys`` the indices first, first + 1, ..."""
        idx = np.arange(first, first + keys.size, dtype=np.int32)
        if self.dense is not None:
            self.dense[keys] = idx
            return
        all_keys = np.concatenate([self.keys, keys])
        order = np.argsort(all_keys, kind="stable")
        self.keys = all_keys[order]
        self.values = np.concatenate([self.values, idx])[order]

    def get(self, keys: np.ndarray) -> np.ndarray:
        """int32 indices of ``keys`` (-1 where unknown)."""
        if self.dense is not None:
            return self.dense[keys]
        if not self.keys.size:
            return np.full(keys.shape, -1, dtype=np.int32)
        pos = np.minimum(np.searchsorted(self.keys, keys), self.keys.size - 1)
        return np.where(self.keys[pos] == keys, self.values[pos], -1).astype(np.int32)


def letter_table(
    automaton: SafetyAutomaton, mdp: MDP, action_props: Mapping[str, frozenset[str]] | None
) -> np.ndarray:
    """δ for every (q, label class, action): int32 (n_q, n_labels * n_actions).

    The MDP's view of ``automata.letters.letter_table`` (the one definition of the letters).
    """
    return letters.letter_table(automaton, mdp.label_sets, mdp.actions, action_props)


def build_product(
    automaton: SafetyAutomaton,
    mdp: MDP,
    *,
    action_props: Mapping[str, frozenset[str]] | None = None,
    initial_states: Sequence[int | str] | None = None,
    restarts: bool = False,
) -> ProductMDP:
    """The reachable product from (s, q_initial) for s in ``initial_states`` (default: initial;
    MDP state names, as ``synthesize`` takes them, or indices). ``restarts=True`` also covers
    (s', q_initial) for every successor s' of a row that violates at once (the runtime
    restarts its monitor there after a violation; synthesis asks for it).

    ``action_props[a]`` are the propositions true when a is taken (default ``{a}``).
    Automaton propositions found neither in labels nor in action props stay false. See the
    module docstring for an example.

    Raises
    ------
    ModelError
        (a ``ValueError``) when the specification rejects every behaviour, ``initial_states``
        are not state indices, or ``action_props`` names unknown actions.
    """
    if automaton.initial == SINK or automaton.n_states == 0:
        raise ModelError(
            "the specification rejects every behaviour (its monitor starts in the sink)"
        )
    n_q, n_a, n_s = automaton.n_states, mdp.n_actions, mdp.n_states
    table = letter_table(automaton, mdp, action_props)  # (n_q, n_labels * n_a)
    keys0 = _start_keys(mdp, initial_states, n_q, automaton.initial)
    index = KeyIndex(n_s * n_q)  # key s * n_q + q -> product index
    index.add(keys0, 0)
    key_chunks = [keys0]
    n = int(keys0.size)
    frontier = keys0
    nq_chunks: list[np.ndarray] = []
    known_chunks: list[np.ndarray] = []
    len_chunks: list[np.ndarray] = []
    succ_chunks: list[np.ndarray] = []
    prob_chunks: list[np.ndarray] = []
    label_of = mdp.label_of.astype(np.int64)
    acts = np.arange(n_a, dtype=np.int64)
    while frontier.size:
        s = frontier // n_q
        q = frontier % n_q
        rows = (s[:, None] * n_a + acts).ravel()  # MDP rows, in product-row order
        col = (label_of[s][:, None] * n_a + acts).ravel()
        nq = table[np.repeat(q, n_a), col]
        known = mdp.known[rows]
        live = (nq != SINK) & known
        idx, length = entries_of_rows(mdp.row_ptr, rows[live])
        succ_keys = mdp.succ[idx].astype(np.int64) * n_q + np.repeat(
            nq[live].astype(np.int64), length
        )
        found = index.get(succ_keys)
        fresh = distinct(succ_keys[found < 0])
        if fresh.size:
            index.add(fresh, n)
            found = index.get(succ_keys)
            n += int(fresh.size)
            key_chunks.append(fresh)
        row_len = np.zeros(rows.size, dtype=np.int64)
        row_len[live] = length
        nq_chunks.append(nq.astype(np.int32))
        known_chunks.append(known)
        len_chunks.append(row_len)
        succ_chunks.append(found)
        prob_chunks.append(mdp.prob[idx])
        del succ_keys, idx
        frontier = fresh
        if restarts:  # after a violation the runtime restarts in (s', q0): cover it
            rk = _restart_keys(mdp, rows[(nq == SINK) & known], index, n_q, automaton.initial)
            if rk.size:
                index.add(rk, n)
                n += int(rk.size)
                key_chunks.append(rk)
                frontier = np.concatenate([frontier, rk])
    keys = np.concatenate(key_chunks)
    del index
    row_ptr = np.zeros(n * n_a + 1, dtype=np.int64)
    np.cumsum(np.concatenate(len_chunks), out=row_ptr[1:])
    order_k = np.argsort(keys, kind="stable")
    return ProductMDP(
        mdp=mdp,
        automaton=automaton,
        s_of=(keys // n_q).astype(np.int32),
        q_of=(keys % n_q).astype(np.int32),
        initial=0,
        initial_states=np.arange(keys0.size, dtype=np.int32),
        next_q=np.concatenate(nq_chunks),
        known=np.concatenate(known_chunks),
        row_ptr=row_ptr,
        succ=_concat(succ_chunks, np.int32),
        prob=_concat(prob_chunks, np.float64),
        sorted_keys=keys[order_k],
        sorted_index=order_k.astype(np.int32),
    )


def _start_keys(
    mdp: MDP, initial_states: Sequence[int | str] | None, n_q: int, q0: int
) -> np.ndarray:
    """Keys s * n_q + q0 of the initial product states, in the order given, duplicates removed."""
    n_s = mdp.n_states
    starts = np.asarray(
        [mdp.initial] if initial_states is None else _start_indices(mdp, initial_states), np.int64
    )
    if starts.size == 0 or (starts < 0).any() or (starts >= n_s).any():
        raise ModelError(f"initial_states must be MDP state indices in [0, {n_s - 1}]")
    first = starts * n_q + q0
    _, order = np.unique(first, return_index=True)
    return first[np.sort(order)]


def _restart_keys(mdp: MDP, dead: np.ndarray, index: KeyIndex, n_q: int, q0: int) -> np.ndarray:
    """Keys of (s', q0) not yet indexed, for the successors s' of the violating rows ``dead``."""
    if not dead.size:
        return dead
    pos, _ = entries_of_rows(mdp.row_ptr, dead)
    rk = distinct(mdp.succ[pos].astype(np.int64) * n_q + q0)
    return rk[index.get(rk) < 0]


def _start_indices(mdp: MDP, initial_states: Sequence[int | str]) -> list[int]:
    """MDP state names (as ``synthesize`` takes them) or indices, as indices."""
    if isinstance(initial_states, str):
        raise ModelError(f"initial_states must be a list of MDP states, got {initial_states!r}")
    out: list[int] = []
    index: dict[str, int] | None = None
    for s in initial_states:
        if isinstance(s, str):
            if index is None:
                index = {name: i for i, name in enumerate(mdp.states)}
            if s not in index:
                raise ModelError(f"initial_states: unknown MDP state {s!r}")
            out.append(index[s])
        elif isinstance(s, int | np.integer) and not isinstance(s, bool):
            out.append(int(s))
        else:
            raise ModelError(f"initial_states: expected MDP state names or indices, got {s!r}")
    return out


def _concat(chunks: list[np.ndarray], dtype: type) -> np.ndarray:
    """Concatenate and free the chunks as we go (keeps peak memory near one copy)."""
    total = sum(int(c.shape[0]) for c in chunks)
    out: np.ndarray = np.empty(total, dtype=dtype)
    pos = 0
    while chunks:
        c = chunks.pop(0)
        out[pos : pos + c.shape[0]] = c
        pos += c.shape[0]
    return out
