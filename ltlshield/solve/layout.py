"""The iterated states laid out for value iteration: chunks of CSR rows, swept in order.

A plain sweep over the product is one scipy mat-vec over all rows into a fresh array (for
10^6 states 48 MB of new, page-faulting memory per sweep) and a strided max over actions
across that array. Here the states are cut into at most a few dozen *chunks* of
consecutive positions; a chunk's backup is scipy's compiled ``csr_matvec`` over its row range
into a small reused buffer (it stays in cache), the max over the actions a strided maximum
within that buffer, and the states whose values are fixed are restored afterwards.

Two layouts:

- *identity* (``rank=None``): the product's own arrays and order, no copy -- finite
  horizons, whose Jacobi iterates must be exactly V_1, V_2, ...;
- *ranked*: the iterated states ordered by ``rank`` (BFS layers backwards from the states
  of known value), their rows copied in that order by scipy's compiled row gather (12 bytes
  per transition, made once per solve) -- for Gauss-Seidel sweeps that carry values outward
  from the known states in one pass. Columns stay product states and value vectors stay in
  the product's order (a chunk reads and writes its states by index), so no column remap
  and no permuted copies of the vectors are needed.

Rows keep their entries in the product's order, so every Q value is the very float a CSR
mat-vec on the product gives (same products, same summation order): Jacobi sweeps here are
bit-identical to plain ones. A chunk none of whose read chunks changed since it was last
computed is skipped (its values would come out the same); which chunks a chunk reads is
worked out the first time some chunk stops changing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ltlshield.mdp.csr import entries_of_rows
from ltlshield.mdp.sparsetools import kernel
from ltlshield.product import ProductMDP
from ltlshield.solve import native
from ltlshield.solve.qualitative import any_action
from ltlshield.solve.rows import (
    SMALL,
    distinct_states,
    gather,
    index_dtype,
    is_small,
    row_of_entries,
    rows_reaching,
    transition_matrix,
)

MAX_CHUNKS = 48
MIN_CHUNK = 4096


@dataclass(frozen=True, eq=False)
class Layout:
    """Chunks of states and their rows; value vectors stay in the product's order.

    ``order`` None (identity): chunk c is the product states ``chunks[c]:chunks[c + 1]`` and
    its rows are the product's own rows; ``fixed[c]`` are the offsets in chunk c of the states
    whose values are not iterated. Ranked: chunk c is the states ``order[chunks[c]:chunks[c +
    1]]`` and the i-th state of ``order`` has rows ``n_actions * i + a`` of ``indptr``/
    ``indices``/``data`` (a copy of the product's rows in that order). Columns are always
    product states, so a sweep reads and writes product-order vectors.
    """

    order: np.ndarray | None  # int64[t]: the iterated states in sweep order (ranked)
    n_states: int
    n_actions: int
    chunks: np.ndarray  # int64[n_chunks + 1]
    fixed: tuple[np.ndarray, ...]
    indptr: np.ndarray
    indices: np.ndarray
    data: np.ndarray
    todo: np.ndarray  # int64: the iterated states (ranked: ``order``)

    @property
    def n_chunks(self) -> int:
        return int(self.chunks.shape[0]) - 1

    def states(self, c: int) -> slice | np.ndarray:
        """The product states of chunk c (a slice for the identity layout)."""
        lo, hi = int(self.chunks[c]), int(self.chunks[c + 1])
        return slice(lo, hi) if self.order is None else self.order[lo:hi]

    def to_internal(self, values: np.ndarray) -> np.ndarray:
        """The vector the sweeps work on (product order: a float64 copy)."""
        return np.array(values, dtype=np.float64)

    def to_product(self, x: np.ndarray) -> np.ndarray:
        """A sweep vector in product order (a copy)."""
        return x.copy()


def _chunk_bounds(ranks: np.ndarray) -> np.ndarray:
    """Chunk boundaries over sorted ranks: at rank changes, each chunk at least ``size``."""
    n = int(ranks.size)
    if n == 0:
        return np.zeros(1, dtype=np.int64)
    size = max(MIN_CHUNK, -(-n // MAX_CHUNKS))
    bounds = [0]
    for c in (np.flatnonzero(ranks[1:] != ranks[:-1]) + 1).tolist():
        while c - bounds[-1] >= 2 * size:  # split long runs of one rank
            bounds.append(bounds[-1] + size)
        if c - bounds[-1] >= size:
            bounds.append(c)
    while n - bounds[-1] >= 2 * size:
        bounds.append(bounds[-1] + size)
    return np.asarray([*bounds, n], dtype=np.int64)


def make_layout(product: ProductMDP, todo: np.ndarray, rank: np.ndarray | None = None) -> Layout:
    """The layout iterating the product states ``todo`` (the others keep their values)."""
    n, n_a = product.n_states, product.n_actions
    idt = index_dtype(product)
    todo = np.asarray(todo, dtype=np.int64)
    if rank is None:
        chunks = _chunk_bounds(np.zeros(n))
        is_fixed = np.ones(n, dtype=bool)
        is_fixed[todo] = False
        fixed = tuple(
            np.flatnonzero(is_fixed[lo:hi])
            for lo, hi in zip(chunks[:-1].tolist(), chunks[1:].tolist(), strict=True)
        )
        return Layout(
            None, n, n_a, chunks, fixed, product.row_ptr.astype(idt), product.succ,
            product.prob, todo,
        )  # fmt: skip
    key = np.asarray(rank)[todo]
    if key.size and int(key.min()) >= 0 and int(key.max()) < 2**15:
        key = key.astype(np.int16)  # numpy sorts 16-bit keys stably by radix sort
    order = todo[np.argsort(key, kind="stable")]
    chunks = _chunk_bounds(np.asarray(rank)[order])
    rows = (order[:, None] * n_a + np.arange(n_a)).ravel()  # a state's rows stay adjacent
    if is_small(product):
        pos, length = entries_of_rows(product.row_ptr, rows)
        indptr: np.ndarray = np.zeros(rows.size + 1, dtype=idt)
        np.cumsum(length, out=indptr[1:])
        indices, data = product.succ[pos].astype(idt), product.prob[pos]
    else:
        sub = transition_matrix(product)[rows]  # scipy's compiled row gather
        indptr = sub.indptr.astype(idt, copy=False)
        indices, data = sub.indices, sub.data
        del sub
    empty = tuple(np.zeros(0, dtype=np.int64) for _ in range(len(chunks) - 1))
    return Layout(order, n, n_a, chunks, empty, indptr, indices, data, order)


def chunk_reads(layout: Layout) -> list[list[int]]:
    """For each chunk, the chunks whose values its rows read."""
    lay = layout
    n_chunks = lay.n_chunks
    chunk_of = np.full(lay.n_states, n_chunks, dtype=np.int16)  # n_chunks: not in a chunk
    for c in range(n_chunks):
        chunk_of[lay.states(c)] = c
    out = []
    for c in range(n_chunks):
        lo = int(lay.indptr[lay.n_actions * int(lay.chunks[c])])
        hi = int(lay.indptr[lay.n_actions * int(lay.chunks[c + 1])])
        seen = np.zeros(n_chunks + 1, dtype=bool)
        seen[chunk_of[lay.indices[lo:hi]]] = True
        out.append(np.flatnonzero(seen[:n_chunks]).tolist())
    return out


class Iterator:
    """Sweeps over a layout; values are internal-order float64 vectors of length n.

    ``changed_chunks`` after a sweep: the chunks whose values changed in it.
    """

    def __init__(self, layout: Layout) -> None:
        self.layout = layout
        longest = int(np.diff(layout.chunks).max(initial=0))
        self.buffer = np.zeros(layout.n_actions * longest)
        self.scratch = np.zeros(longest)
        self.dirty = np.ones(layout.n_chunks, dtype=bool)  # must be recomputed next sweep
        self.changed_chunks = np.zeros(layout.n_chunks, dtype=bool)
        self.readers: list[list[int]] | None = None  # chunks reading each chunk (lazy)
        small = int(layout.indices.size) <= SMALL
        self._owner = row_of_entries(layout.indptr) if small else None  # numpy backups
        self._kernel = None if small else kernel("csr_matvec")  # None: A @ x per chunk
        self._matrices: dict[int, Any] = {}

    def reset(self) -> None:
        """Forget what changed: the next sweep recomputes every chunk."""
        self.dirty[:] = True

    def backup(self, c: int, x: np.ndarray) -> np.ndarray:
        """max_a Q of chunk c's positions from the values x (fixed positions keep theirs);
        a view into a reused buffer."""
        lay = self.layout
        lo, hi = int(lay.chunks[c]), int(lay.chunks[c + 1])
        n_a = lay.n_actions
        r0, r1 = n_a * lo, n_a * hi
        y = self.buffer[: r1 - r0]
        if self._owner is not None:  # small: numpy (same floats as the compiled kernel)
            e0, e1 = int(lay.indptr[r0]), int(lay.indptr[r1])
            contrib = lay.data[e0:e1] * x[lay.indices[e0:e1]]
            y[:] = np.bincount(self._owner[e0:e1] - r0, weights=contrib, minlength=r1 - r0)
        elif self._kernel is not None:
            y.fill(0.0)
            self._kernel(r1 - r0, x.size, lay.indptr[r0 : r1 + 1], lay.indices, lay.data, x, y)
        else:  # pragma: no cover
            y[:] = self._matrix(c, x.size) @ x
        out = y[0::n_a]
        for a in range(1, n_a):
            np.maximum(out, y[a::n_a], out=out)
        fixed = lay.fixed[c]
        if fixed.size:  # identity layouts only: chunk c is the states lo .. hi - 1
            out[fixed] = x[lo + fixed]
        return out

    def _matrix(self, c: int, n: int) -> Any:  # pragma: no cover - fallback only
        import scipy.sparse as sp

        if c not in self._matrices:
            lay = self.layout
            r0, r1 = lay.n_actions * int(lay.chunks[c]), lay.n_actions * int(lay.chunks[c + 1])
            lo, hi = int(lay.indptr[r0]), int(lay.indptr[r1])
            ptr = lay.indptr[r0 : r1 + 1] - lay.indptr[r0]
            self._matrices[c] = sp.csr_matrix(
                (lay.data[lo:hi], lay.indices[lo:hi], ptr), shape=(r1 - r0, n)
            )
        return self._matrices[c]

    def jacobi(self, x: np.ndarray, *, monotone: bool = False, skip: bool = True) -> np.ndarray:
        """One Jacobi sweep: a new vector (``monotone``: max with x). Skips clean chunks
        (``skip=False``: recomputes every chunk and keeps no record)."""
        lay = self.layout
        new = x.copy()
        changed = np.zeros(lay.n_chunks, dtype=bool)
        for c in np.flatnonzero(self.dirty).tolist() if skip else range(lay.n_chunks):
            states = lay.states(c)
            vals = self.backup(c, x)
            old = x[states]
            if monotone:
                np.maximum(vals, old, out=vals)
            if not np.array_equal(vals, old):
                new[states] = vals
                changed[c] = True
        self.changed_chunks = changed
        if skip:
            self._mark(changed, reset=True)
        return new

    def gauss_seidel(
        self, x: np.ndarray, *, monotone: bool = False, backwards: bool = False
    ) -> float:
        """One Gauss-Seidel sweep over the chunks in order (``backwards``: in reverse order),
        in place; returns max |change|."""
        lay = self.layout
        delta = 0.0
        changed = np.zeros(lay.n_chunks, dtype=bool)
        for c in range(lay.n_chunks - 1, -1, -1) if backwards else range(lay.n_chunks):
            if not self.dirty[c]:
                continue
            states = lay.states(c)
            vals = self.backup(c, x)
            old = x[states]
            if monotone:
                np.maximum(vals, old, out=vals)
            tmp = self.scratch[: vals.size]
            np.subtract(vals, old, out=tmp)
            if not monotone:
                np.abs(tmp, out=tmp)
            diff = float(tmp.max()) if vals.size else 0.0
            if diff > 0.0:
                x[states] = vals
                changed[c] = True
                delta = max(delta, diff)
        self.changed_chunks = changed
        self._mark(changed, reset=False)
        return delta

    def _mark(self, changed: np.ndarray, *, reset: bool) -> None:
        """Dirty = the readers of the changed chunks (Gauss-Seidel: a chunk that read a chunk
        before it changed later in the sweep stays dirty too)."""
        if 4 * np.count_nonzero(changed) >= 3 * changed.size:
            self.dirty[:] = True  # most chunks changed: skipping would not pay for the bookkeeping
            return
        if self.readers is None:
            self.readers = [[] for _ in range(self.layout.n_chunks)]
            for c, rs in enumerate(chunk_reads(self.layout)):
                for r in rs:
                    self.readers[r].append(c)
        if reset:
            self.dirty[:] = False
            for c in np.flatnonzero(changed).tolist():
                self.dirty[self.readers[c]] = True
            return
        dirty = np.zeros_like(self.dirty)
        for c in np.flatnonzero(changed).tolist():
            dirty[self.readers[c]] = True
        self.dirty = dirty


def layers_from(
    product: ProductMDP, seeds: np.ndarray, reverse: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """BFS layer of each product state backwards from ``seeds`` (bool[n]); -1 if unreached.

    Layer k: some row of the state reaches layer k - 1 with positive probability. A frontier
    with many predecessor entries (an eighth of all transitions or more, large products) is
    expanded by one mat-vec with its indicator instead of a gather over the reverse graph.
    """
    n_a = product.n_actions
    layer = np.full(product.n_states, -1, dtype=np.int64)
    frontier = np.flatnonzero(seeds)
    layer[frontier] = 0
    c = native.kernels()
    if c is not None:  # one compiled breadth-first search (the same layers)
        c.bfs_layers(reverse[0], reverse[1], n_a, layer)
        return layer
    rev_ptr = reverse[0]
    k = 0
    while frontier.size:
        k += 1
        work = int((rev_ptr[frontier + 1] - rev_ptr[frontier]).sum())
        if not is_small(product) and work * 8 >= product.n_transitions:
            mark = np.zeros(product.n_states, dtype=bool)
            mark[frontier] = True
            hit = any_action(rows_reaching(product, mark), n_a)
            frontier = np.flatnonzero(hit & (layer < 0))
        else:
            states = distinct_states(gather(rev_ptr, reverse[1], frontier) // n_a, product.n_states)
            frontier = states[layer[states] < 0]
        layer[frontier] = k
    return layer
