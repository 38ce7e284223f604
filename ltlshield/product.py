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
from functools import partial
from typing import TYPE_CHECKING, Any

import numpy as np

from ltlshield.automata import letters
from ltlshield.automata.safety import SINK, SafetyAutomaton
from ltlshield.errors import ModelError
from ltlshield.mdp.csr import distinct, entries_of_rows
from ltlshield.mdp.model import MDP
from ltlshield.mdp.sparsetools import kernel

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
        valid = (q_arr >= 0) & (q_arr < n_q) & (s_arr >= 0)
        return np.where(valid, self.index_of_keys(s_arr * n_q + q_arr), -1)

    def index_of_keys(self, key: np.ndarray) -> np.ndarray:
        """Product indices of the keys s * n_q + q of valid pairs (s >= 0, 0 <= q < n_q),
        -1 where not a state: one search of the sorted keys."""
        n = self.n_states
        if not n:
            return np.full(np.shape(key), -1, dtype=np.int64)
        pos = np.minimum(np.searchsorted(self.sorted_keys, key), n - 1)
        return np.where(self.sorted_keys[pos] == key, self.sorted_index[pos], -1).astype(np.int64)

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


USE_SCIPY_GATHER = True  # tests switch it off to check the numpy path gives the same arrays
# Below this many MDP transitions the numpy path is as fast, and a small synthesis does not
# import scipy (cold start, issue 14).
SCIPY_GATHER_MIN_TRANSITIONS = 1 << 16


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

    def sorted(self) -> tuple[np.ndarray, np.ndarray]:
        """The indexed keys, sorted (int64), and their product indices (int32)."""
        if self.dense is not None:
            keys = np.flatnonzero(self.dense >= 0)
            return keys, self.dense[keys]
        return self.keys.astype(np.int64), self.values.astype(np.int32)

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
    kernel: Any = None,
) -> ProductMDP:
    """The reachable product from (s, q_initial) for s in ``initial_states`` (default: initial;
    MDP state names, as ``synthesize`` takes them, or indices). ``restarts=True`` also covers
    (s', q_initial) for every successor s' of a row that violates at once (the runtime
    restarts its monitor there after a violation; synthesis asks for it).

    ``action_props[a]`` are the propositions true when a is taken (default ``{a}``).
    Automaton propositions found neither in labels nor in action props stay false. See the
    module docstring for an example. ``kernel``: the compiled kernel module
    (``solve.native.kernels()``; this layer does not import solve.*) -- its ``product_rows``
    runs the whole search in one call, the same arrays as the numpy path's frontiers.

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
    n_q = automaton.n_states
    table = letter_table(automaton, mdp, action_props)  # (n_q, n_labels * n_a)
    table2 = np.ascontiguousarray(table, dtype=np.int32).reshape(-1, mdp.n_actions)
    keys0 = _start_keys(mdp, initial_states, n_q, automaton.initial)
    if kernel is not None and 0 < mdp.n_states * n_q <= KeyIndex.DENSE_LIMIT and mdp.n_actions:
        return _Compiled(kernel, mdp, n_q, keys0, automaton).run(table2, restarts)
    out = _Rows(mdp, n_q, keys0)
    frontier = out.keys_dtype(keys0)
    while frontier.size:
        fresh, dead = out.expand(frontier, table2)
        frontier = fresh
        if restarts and dead.size:  # after a violation the runtime restarts in (s', q0)
            rk = out.restart_keys(dead, automaton.initial)
            if rk.size:
                out.index.add(rk, out.n)
                out.n += int(rk.size)
                frontier = np.concatenate([fresh, rk])
    return out.finish(automaton, int(keys0.size))


class _Compiled:
    """The product by ``kernel.product_rows``: the whole breadth-first search in one call into
    arrays sized like the numpy path's (1.5x the MDP, address space only), grown in place and
    the call resumed when a level does not fit (the kernel says what it needs)."""

    def __init__(
        self, kernel: Any, mdp: MDP, n_q: int, keys0: np.ndarray, automaton: SafetyAutomaton
    ) -> None:
        self.kernel, self.mdp, self.n_q, self.automaton = kernel, mdp, n_q, automaton
        self.keys0 = keys0
        k, n_a = int(keys0.size), mdp.n_actions
        states = max(mdp.n_states * 3 // 2, k)
        rows, entries = states * n_a, mdp.n_transitions * 3 // 2
        self.index = np.full(mdp.n_states * n_q, -1, dtype=np.int32)
        self.index[keys0] = np.arange(k, dtype=np.int32)
        self.s_of, self.q_of = np.empty(states, np.int32), np.empty(states, np.int32)
        np.floor_divide(keys0, n_q, out=self.s_of[:k], casting="unsafe")
        np.remainder(keys0, n_q, out=self.q_of[:k], casting="unsafe")
        self.next_q, self.known = np.empty(rows, np.int32), np.empty(rows, np.bool_)
        self.row_ptr = np.empty(rows + 1, np.int64)
        self.row_ptr[0] = 0
        self.succ, self.prob = np.empty(entries, np.int32), np.empty(entries, np.float64)
        self.state = np.array([0, k, k, 0, 0, 0, 0], dtype=np.int64)

    def run(self, table: np.ndarray, restarts: bool) -> ProductMDP:
        mdp = self.mdp
        args = (
            _c(mdp.row_ptr, np.int64), _c(mdp.succ, np.int32), _c(mdp.prob, np.float64),
            _c(mdp.known, np.bool_), _c(mdp.label_of, np.int32), _c(table.reshape(-1), np.int32),
            len(mdp.label_sets), self.n_q, int(restarts), self.automaton.initial,
        )  # fmt: skip
        while not self.kernel.product_rows(
            *args, self.index, self.s_of, self.q_of, self.next_q, self.known, self.row_ptr,
            self.succ, self.prob, self.state,
        ):  # fmt: skip
            self._grow(*(int(x) for x in self.state[4:]))
        return self._finish()

    def _grow(self, states: int, rows: int, entries: int) -> None:
        """Room for at least the next level (1.5x, in place: no data moves for large blocks)."""
        n_a = self.mdp.n_actions
        states = max(states, self.s_of.shape[0] * 3 // 2, rows // n_a)
        for a in (self.s_of, self.q_of):
            a.resize(states, refcheck=False)
        self.next_q.resize(states * n_a, refcheck=False)
        self.known.resize(states * n_a, refcheck=False)
        self.row_ptr.resize(states * n_a + 1, refcheck=False)
        if entries > self.succ.shape[0]:
            entries = max(entries, self.succ.shape[0] * 3 // 2)
            self.succ.resize(entries, refcheck=False)
            self.prob.resize(entries, refcheck=False)

    def _finish(self) -> ProductMDP:
        n, nnz, n_a = int(self.state[2]), int(self.state[3]), self.mdp.n_actions
        for a, size in ((self.s_of, n), (self.q_of, n), (self.next_q, n * n_a),
                        (self.known, n * n_a), (self.row_ptr, n * n_a + 1), (self.succ, nnz),
                        (self.prob, nnz)):  # fmt: skip
            a.resize(size, refcheck=False)
        keys = np.flatnonzero(self.index >= 0)
        return ProductMDP(
            mdp=self.mdp, automaton=self.automaton, s_of=self.s_of, q_of=self.q_of,
            initial=0, initial_states=np.arange(self.keys0.size, dtype=np.int32),
            next_q=self.next_q, known=self.known, row_ptr=self.row_ptr, succ=self.succ,
            prob=self.prob, sorted_keys=keys, sorted_index=self.index[keys],
        )  # fmt: skip


def _c(a: np.ndarray, dtype: type | None = None) -> np.ndarray:
    """``a`` as a contiguous array of ``dtype`` (default: its own; no copy when it is one)."""
    return np.ascontiguousarray(a, dtype=dtype)


class _Grow:
    """A 1-d array filled from the front that grows in place (``ndarray.resize`` reallocates,
    which moves no data for large blocks on Linux): the rows are written once, straight into
    the final array, with no per-frontier chunks to concatenate."""

    def __init__(self, dtype: type, capacity: int) -> None:
        self.array: np.ndarray = np.empty(max(capacity, 16), dtype=dtype)
        self.size = 0

    def take(self, k: int) -> np.ndarray:
        """A view of the next ``k`` free slots (use it before the next ``take``)."""
        need = self.size + k
        if need > self.array.shape[0]:
            self.array.resize(max(need, self.array.shape[0] * 3 // 2), refcheck=False)
        view = self.array[self.size : need]
        self.size = need
        return view

    def finish(self) -> np.ndarray:
        """The filled part, the spare capacity given back."""
        self.array.resize(self.size, refcheck=False)
        return self.array


class _Rows:
    """The product under construction: the key index and the final arrays, filled one BFS
    frontier at a time in product-row order (the order of the original chunked construction,
    so the arrays are bit-identical to it)."""

    def __init__(self, mdp: MDP, n_q: int, keys0: np.ndarray) -> None:
        self.mdp, self.n_q, self.n_a = mdp, n_q, mdp.n_actions
        n_keys = mdp.n_states * n_q
        self.keys_dtype = partial(np.asarray, dtype=np.int32 if n_keys < 2**31 else np.int64)
        self.index = KeyIndex(n_keys)  # key s * n_q + q -> product index
        self.index.add(keys0, 0)
        self.n = int(keys0.size)
        # Room for 1.5x the MDP (address space only: untouched pages cost no memory).
        rows, entries = mdp.n_states * self.n_a * 3 // 2, mdp.n_transitions * 3 // 2
        self.next_q, self.known = _Grow(np.int32, rows), _Grow(np.bool_, rows)
        self.length = _Grow(np.int64, rows + 1)
        self.length.take(1)[0] = 0
        self.succ, self.prob = _Grow(np.int32, entries), _Grow(np.float64, entries)
        states = mdp.n_states * 3 // 2
        self.s_of, self.q_of = _Grow(np.int32, states), _Grow(np.int32, states)
        # Per MDP state its n_a rows as one 2-d row each: a frontier's rows, letters, known
        # flags and row lengths are row gathers (np.take along axis 0), no broadcasting.
        n_rows = mdp.n_states * self.n_a
        row_dtype = np.int32 if n_rows < 2**31 and mdp.n_transitions < 2**31 else np.int64
        self.rows2d = np.arange(n_rows, dtype=row_dtype).reshape(mdp.n_states, self.n_a)
        self.known2d = mdp.known.reshape(mdp.n_states, self.n_a)
        self.len2d = np.diff(mdp.row_ptr).astype(row_dtype).reshape(mdp.n_states, self.n_a)
        self.label_of = mdp.label_of.astype(np.int64)
        self.row_gather = _row_gather(mdp)
        self.row_ptr32 = mdp.row_ptr.astype(np.int32) if self.row_gather is not None else None
        self.scratch = np.empty(0, dtype=np.float64)  # restart_keys' gathered probabilities

    def expand(self, frontier: np.ndarray, table: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Write the rows of the ``frontier`` keys; the new keys found (sorted, indexed from
        ``n`` on) and the known rows that violate at once (for the restart keys).

        ``table`` is the letter table as (n_q * n_labels, n_actions): row q * n_labels + label."""
        n_a, m = self.n_a, frontier.size
        # the frontier's states are the next product indices, in order: their (s, q) are
        # written straight into s_of and q_of
        s = self.s_of.take(m)
        np.floor_divide(frontier, self.n_q, out=s, casting="unsafe")
        q = self.q_of.take(m)
        np.remainder(frontier, self.n_q, out=q, casting="unsafe")
        letters = q * (table.shape[0] // self.n_q) + self.label_of[s]
        nq = self.next_q.take(m * n_a)
        np.take(table, letters, axis=0, out=nq.reshape(m, n_a), mode="clip")
        known = self.known.take(m * n_a)
        np.take(self.known2d, s, axis=0, out=known.reshape(m, n_a), mode="clip")
        rows = np.take(self.rows2d, s, axis=0, mode="clip").ravel()  # product-row order
        live = (nq != SINK) & known
        row_len = self.length.take(m * n_a)
        lengths = np.take(self.len2d, s, axis=0, mode="clip").ravel()
        np.multiply(lengths, live, out=row_len)
        length = lengths[live]
        keys = self._entries(rows[live], length)
        keys *= self.n_q
        keys += np.repeat(nq[live], length)
        fresh = self._lookup(keys, self.succ.take(keys.size))
        return fresh, rows[(nq == SINK) & known]

    def _entries(self, rows: np.ndarray, length: np.ndarray) -> np.ndarray:
        """The successors of MDP ``rows`` (of ``length`` entries; a new array of the keys'
        dtype); the probabilities are written to the product's buffer. One compiled pass over
        the rows with scipy's CSR row gather when available, else positions and two numpy
        gathers."""
        mdp = self.mdp
        if self.row_gather is None:
            idx, _ = entries_of_rows(mdp.row_ptr, rows)
            np.take(mdp.prob, idx, out=self.prob.take(idx.size), mode="clip")
            return self.keys_dtype(mdp.succ[idx])
        total = int(length.sum())
        succ = np.empty(total, dtype=np.int32)
        self.row_gather(
            rows.size, rows, self.row_ptr32, mdp.succ, mdp.prob, succ, self.prob.take(total)
        )
        return self.keys_dtype(succ)

    def restart_keys(self, dead: np.ndarray, q0: int) -> np.ndarray:
        """Keys (s', q0) not yet indexed, sorted, for the successors s' of the violating MDP
        rows ``dead``: the successors by the compiled row gather when there is one (its
        probabilities land in a scratch buffer), the unindexed ones kept before the sort."""
        if self.row_gather is None:
            return self.keys_dtype(_restart_keys(self.mdp, dead, self.index, self.n_q, q0))
        mdp = self.mdp
        total = int(self.len2d.reshape(-1)[dead].sum())
        succ = np.empty(total, dtype=np.int32)
        if self.scratch.shape[0] < total:
            self.scratch = np.empty(max(total, 2 * self.scratch.shape[0]), dtype=np.float64)
        self.row_gather(
            dead.size, dead, self.row_ptr32, mdp.succ, mdp.prob, succ, self.scratch[:total]
        )
        keys = self.keys_dtype(succ)
        keys *= self.n_q
        keys += q0
        keys = keys[self.index.get(keys) < 0]
        return distinct(keys) if keys.size else keys

    def _lookup(self, keys: np.ndarray, found: np.ndarray) -> np.ndarray:
        """Write the product indices of ``keys`` into ``found``, indexing the unseen ones."""
        if self.index.dense is not None:
            np.take(self.index.dense, keys, out=found, mode="clip")
        else:
            found[:] = self.index.get(keys)
        new = np.flatnonzero(found < 0)
        if not new.size:
            return keys[:0]
        unseen = keys[new]
        fresh = distinct(unseen)
        self.index.add(fresh, self.n)
        self.n += int(fresh.size)
        found[new] = self.index.get(unseen)
        return fresh

    def finish(self, automaton: SafetyAutomaton, n_initial: int) -> ProductMDP:
        """The ProductMDP of the filled arrays."""
        row_ptr = self.length.finish()
        np.cumsum(row_ptr, out=row_ptr)
        sorted_keys, sorted_index = self.index.sorted()
        assert self.s_of.size == self.n  # every indexed state was expanded, in index order
        return ProductMDP(
            mdp=self.mdp,
            automaton=automaton,
            s_of=self.s_of.finish(),
            q_of=self.q_of.finish(),
            initial=0,
            initial_states=np.arange(n_initial, dtype=np.int32),
            next_q=self.next_q.finish(),
            known=self.known.finish(),
            row_ptr=row_ptr,
            succ=self.succ.finish(),
            prob=self.prob.finish(),
            sorted_keys=sorted_keys,
            sorted_index=sorted_index,
        )


def _row_gather(mdp: MDP) -> Any:
    """scipy's compiled CSR row gather ``csr_row_index(n, rows, Ap, Aj, Ax, Bj, Bx)`` (private,
    present since scipy 0.14) when the MDP's arrays fit it (int32 successors and offsets,
    float64 probabilities, contiguous), else None: the numpy path gives the same arrays."""
    if not USE_SCIPY_GATHER or mdp.n_transitions < SCIPY_GATHER_MIN_TRANSITIONS:
        return None
    if mdp.n_transitions >= 2**31 or mdp.n_states * mdp.n_actions >= 2**31:
        return None
    if mdp.succ.dtype != np.int32 or mdp.prob.dtype != np.float64:
        return None
    if not (mdp.succ.flags.c_contiguous and mdp.prob.flags.c_contiguous):
        return None
    return kernel("csr_row_index")  # without importing scipy.sparse (mdp/sparsetools.py)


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
