"""Array helpers shared by the solvers: per-row reductions, the mat-vec, the reverse graph.

Products with at most ``SMALL`` transitions are handled with numpy alone (``np.bincount``
sums each row's products in entry order from 0.0, exactly as scipy's CSR mat-vec does, so
the floats are the same), which keeps scipy -- about a tenth of a second to import -- out
of a cold ``ltlshield synth`` on a small model; larger ones use scipy's compiled kernels,
called on the product's arrays and loaded without ``import scipy.sparse`` (``mdp/sparsetools``:
that package import costs 0.15-0.35 s; the cold unbounded solve's row gathers call
``csr_row_index`` the same way, warm ranked layouts still build a scipy matrix).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ltlshield.mdp.csr import distinct, entries_of_rows
from ltlshield.mdp.sparsetools import kernel
from ltlshield.product import ProductMDP

SMALL = 1 << 16  # transitions up to which the solvers use numpy only


def is_small(product: ProductMDP) -> bool:
    return product.n_transitions <= SMALL


def row_of_entries(row_ptr: np.ndarray) -> np.ndarray:
    """int64 row index of each CSR entry."""
    return np.repeat(np.arange(row_ptr.shape[0] - 1, dtype=np.int64), np.diff(row_ptr))


def matvec(product: ProductMDP) -> Callable[[np.ndarray], np.ndarray]:
    """values[n] -> P values over all product rows (flat), numpy-only for small products."""
    if not is_small(product):
        return compiled_matvec(product)
    owner = row_of_entries(product.row_ptr)
    n_rows, succ, prob = product.n_states * product.n_actions, product.succ, product.prob
    return lambda values: np.bincount(owner, weights=prob * values[succ], minlength=n_rows)


def rows_matvec(
    product: ProductMDP,
) -> Callable[[np.ndarray], Callable[[np.ndarray], np.ndarray]]:
    """``rows -> (values[n] -> P values over the product rows rows)``, rows int64 in order.

    The same floats as ``transition_matrix(product)[rows].dot(values)`` (each row's products
    summed in entry order from 0.0). The rows' entries are gathered once per call of the
    outer function (a cost of those rows only: no matrix of the whole product is built, as a
    warm re-synthesis needs a few rows); large ones are summed by scipy's compiled
    ``csr_matvec`` (``mdp/sparsetools``, no scipy.sparse import), small ones by numpy."""
    run = None if is_small(product) else kernel("csr_matvec")

    def some_rows(rows: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
        pos, length = entries_of_rows(product.row_ptr, rows)
        succ, prob, n_rows = product.succ[pos], product.prob[pos], int(rows.shape[0])
        if run is None or pos.shape[0] >= 2**31 - 1:
            owner = np.repeat(np.arange(n_rows, dtype=np.int64), length)
            return lambda values: np.bincount(owner, weights=prob * values[succ], minlength=n_rows)
        ptr = np.zeros(n_rows + 1, dtype=np.int32)
        np.cumsum(length, out=ptr[1:])
        cols = succ.astype(np.int32, copy=False)
        p = prob.astype(np.float64, copy=False)
        n = product.n_states

        def matvec_rows(values: np.ndarray) -> np.ndarray:
            out = np.zeros(n_rows)
            run(n_rows, n, ptr, cols, p, np.ascontiguousarray(values, dtype=np.float64), out)
            return out

        return matvec_rows

    return some_rows


def index_dtype(product: ProductMDP) -> type:
    """int32 indices for scipy when they fit (halves the matrix's index memory)."""
    big = max(product.n_transitions, product.n_states * product.n_actions) >= 2**31 - 1
    return np.int64 if big else np.int32


def transition_matrix(product: ProductMDP, dtype: type = np.float64) -> Any:
    """P as a scipy CSR matrix (n * n_actions) x n sharing ``succ`` (no copy of the indices)."""
    import scipy.sparse as sp

    idt = index_dtype(product)
    return sp.csr_matrix(
        (product.prob.astype(dtype, copy=False), product.succ.astype(idt, copy=False),
         product.row_ptr.astype(idt, copy=False)),
        shape=(product.n_states * product.n_actions, product.n_states),
        copy=False,
    )  # fmt: skip


def any_per_row(values: np.ndarray, row_ptr: np.ndarray) -> np.ndarray:
    """bool per CSR row: some entry of the row is True (empty rows give False).

    ``reduceat`` runs over the non-empty rows only: their starts are strictly increasing and
    each segment ends where the next non-empty row starts, as it must.
    """
    n_rows = row_ptr.shape[0] - 1
    out = np.zeros(n_rows, dtype=bool)
    nonempty = np.flatnonzero(row_ptr[1:] > row_ptr[:-1])
    if nonempty.size:
        out[nonempty] = np.logical_or.reduceat(values, row_ptr[nonempty])
    return out


def rows_reaching(product: ProductMDP, states: np.ndarray) -> np.ndarray:
    """bool per product row: some successor is in ``states`` (bool[n]). Large products: one
    compiled mat-vec with the indicator (every stored probability is positive, so a row's sum
    is positive exactly when it reaches the set) -- a fraction of the gather-and-reduce."""
    if is_small(product):
        return any_per_row(states[product.succ], product.row_ptr)
    return compiled_matvec(product)(states.astype(np.float64)) > 0.0


def compiled_matvec(product: ProductMDP) -> Callable[[np.ndarray], np.ndarray]:
    """values[n] -> P values over all product rows: scipy's compiled ``csr_matvec`` on the
    product's arrays (``mdp/sparsetools``: no scipy.sparse import; the same floats as
    ``transition_matrix(product) @ values``), else the scipy matrix's product."""
    run = kernel("csr_matvec")
    if run is None:  # pragma: no cover - other scipy layouts
        matrix = transition_matrix(product)
        return lambda values: np.asarray(matrix.dot(values))
    rows = ProductRows(product, run)
    return lambda values: rows.matvec(
        np.ascontiguousarray(values, dtype=np.float64), np.empty(rows.n_rows)
    )


class ProductRows:
    """The product's CSR rows for scipy's compiled kernels, called on the product's own arrays
    (``mdp/sparsetools``: no scipy.sparse import): the mat-vec over all rows and row gathers
    (``csr_row_index``; numpy positions and two gathers when it is missing: same arrays)."""

    def __init__(self, product: ProductMDP, matvec: Any) -> None:
        idt = index_dtype(product)
        self.ptr: np.ndarray = product.row_ptr.astype(idt, copy=False)
        self.succ: np.ndarray = product.succ.astype(idt, copy=False)
        self.prob: np.ndarray = product.prob.astype(np.float64, copy=False)
        self.n_rows, self.n = product.n_states * product.n_actions, product.n_states
        self.matvec_kernel, self.gather_kernel = matvec, kernel("csr_row_index")

    def matvec(self, values: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``out = P values`` over all product rows (``out`` reused: no fresh pages)."""
        out.fill(0.0)
        self.matvec_kernel(self.n_rows, self.n, self.ptr, self.succ, self.prob, values, out)
        return out

    def gather(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Rows ``rows`` concatenated: (their lengths, successors, probabilities)."""
        rows = rows.astype(self.ptr.dtype, copy=False)
        if self.gather_kernel is None:  # pragma: no cover - other scipy layouts
            pos, length = entries_of_rows(self.ptr, rows)
            return length, self.succ[pos], self.prob[pos]
        length = self.ptr[rows + 1] - self.ptr[rows]
        total = int(length.sum())
        succ, prob = np.empty(total, dtype=self.succ.dtype), np.empty(total)
        self.gather_kernel(rows.size, rows, self.ptr, self.succ, self.prob, succ, prob)
        return length, succ, prob


def reverse_graph(product: ProductMDP) -> tuple[np.ndarray, np.ndarray]:
    """Predecessor rows per product state, as CSR (ptr int64[n+1], rows int32/int64[nnz])."""
    n_rows = product.n_states * product.n_actions
    if is_small(product):  # numpy: a stable sort by successor keeps the rows ascending
        order = np.argsort(product.succ, kind="stable")
        ptr = np.zeros(product.n_states + 1, dtype=np.int64)
        np.cumsum(np.bincount(product.succ, minlength=product.n_states), out=ptr[1:])
        rows: np.ndarray = row_of_entries(product.row_ptr)[order].astype(index_dtype(product))
        return ptr, rows
    idt, m = index_dtype(product), product.n_transitions
    ones = np.ones(m, dtype=np.int8)
    ptr_in: np.ndarray = product.row_ptr.astype(idt, copy=False)
    succ: np.ndarray = product.succ.astype(idt, copy=False)
    to_csc = kernel("csr_tocsc")  # column-major = predecessors of each state; O(nnz) in C
    if to_csc is None:  # pragma: no cover - other scipy layouts
        import scipy.sparse as sp

        t = sp.csr_matrix((ones, succ, ptr_in), shape=(n_rows, product.n_states)).tocsc()
        return t.indptr.astype(np.int64, copy=False), t.indices
    ptr, rows = np.empty(product.n_states + 1, dtype=idt), np.empty(m, dtype=idt)
    to_csc(n_rows, product.n_states, ptr_in, succ, ones, ptr, rows, np.empty(m, dtype=np.int8))
    return ptr.astype(np.int64, copy=False), rows


def distinct_states(states: np.ndarray, n: int) -> np.ndarray:
    """Sorted distinct values of ``states`` (ints in 0 .. n-1): a mark-and-scan over n flags
    when there are many (no O(k log k) sort), else a sort."""
    if states.size * 8 < n:
        return distinct(states)
    mark = np.zeros(n, dtype=bool)
    mark[states] = True
    return np.flatnonzero(mark)


def gather(ptr: np.ndarray, idx: np.ndarray, items: np.ndarray) -> np.ndarray:
    """Concatenation of ``idx[ptr[i]:ptr[i+1]]`` for i in ``items`` (vectorized)."""
    return idx[entries_of_rows(ptr, items)[0]]
