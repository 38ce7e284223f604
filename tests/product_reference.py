"""The product construction as it was before the block-filled rewrite (commit c3d6cf9): one
BFS frontier at a time, chunks concatenated at the end. Kept verbatim as the oracle that the
optimized ``ltlshield.product.build_product`` must match array for array."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ltlshield.automata import letters
from ltlshield.automata.safety import SINK, SafetyAutomaton
from ltlshield.errors import ModelError
from ltlshield.mdp.csr import distinct, entries_of_rows
from ltlshield.mdp.model import MDP
from ltlshield.product import ProductMDP, _start_indices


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


def reference_product(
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
