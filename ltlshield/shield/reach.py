"""``reachable_under``: the product states reachable from the initial ones by allowed actions.

Synthesis reports how many reachable product states the shield leaves unsafe or on a fallback
(``stats``), so it searches the product under the allowed actions once per table. Small
products: breadth-first by frontiers in numpy (no scipy import, which matters for a cold
``ltlshield synth``). Large ones (see ``SCIPY_REACH_ALWAYS``): the frontier loop pays ~20
numpy calls per BFS level, and a grid of 10^6 cells has thousands of levels, so the search
runs in scipy's compiled ``csgraph.breadth_first_order`` over the product's own successor
array (copied once, the blocked rows' entries pointing at a dead-end node; no per-edge data
is allocated). With the compiled kernels built: one breadth-first search in C
(``_kernels.reach_rows``) over the product's own arrays at any size, no scipy (~2x faster than
csgraph's on the pit grids: 4 vs 8 ms at 10^5 cells, 45 vs 92 ms at 10^6).
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np

from ltlshield.mdp.csr import distinct, entries_of_rows

__all__ = ["SCIPY_REACH_ALWAYS", "SCIPY_REACH_MIN_TRANSITIONS", "reachable_under"]

# scipy's csgraph from this many product transitions when it is imported already (below: the
# numpy frontier search), and from SCIPY_REACH_ALWAYS on in any case: importing it costs
# ~0.09 s once (it pulls in scipy.linalg), more than the frontier search below ~4·10^6
# transitions. Either way the result is the same (tests/test_synthesis_bulk.py).
SCIPY_REACH_MIN_TRANSITIONS = 1 << 16
SCIPY_REACH_ALWAYS = 1 << 22
_INT32_MAX = (1 << 31) - 1


def reachable_under(product: Any, allowed: np.ndarray) -> np.ndarray:
    """bool[n]: product states reachable from ``product.initial_states`` using only the
    actions ``allowed`` (bool[n, n_actions]) marks."""
    starts = distinct(np.asarray(product.initial_states, dtype=np.int64))  # (np.unique: numpy.ma)
    seen = _reachable_compiled(product, allowed, starts)
    if seen is not None:
        return seen
    m = int(product.n_transitions)
    if _compiled_search(m) and m + starts.size + 2 < _INT32_MAX:
        return _reachable_csgraph(product, allowed, starts)
    return _reachable_frontiers(product, allowed, starts)


def _reachable_compiled(product: Any, allowed: np.ndarray, starts: np.ndarray) -> np.ndarray | None:
    """``reachable_under`` by ``_kernels.reach_rows``, or None (kernels not built, or arrays it
    does not take). The solvers' module is imported here, on first use."""
    from ltlshield.solve import native

    kernel = native.kernels()
    if kernel is None or product.succ.dtype != np.int32 or product.n_states >= _INT32_MAX:
        return None
    seen = np.zeros(product.n_states, dtype=bool)
    flat = np.ascontiguousarray(np.asarray(allowed, dtype=bool).reshape(-1))
    row_ptr = np.ascontiguousarray(product.row_ptr, dtype=np.int64)
    kernel.reach_rows(row_ptr, np.ascontiguousarray(product.succ), flat, product.n_actions,
                      starts, seen)  # fmt: skip
    return seen


def _compiled_search(n_transitions: int) -> bool:
    if n_transitions >= SCIPY_REACH_ALWAYS:
        return True
    return n_transitions >= SCIPY_REACH_MIN_TRANSITIONS and "scipy.sparse.csgraph" in sys.modules


def _reachable_csgraph(product: Any, allowed: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """One compiled BFS over the state graph: node p's edges are its rows' entries (the rows
    of a state are consecutive, so ``row_ptr[::n_actions]`` is the state-level pointer), a
    blocked row's entries lead to node n (no edges), node n + 1 is a source with an edge to
    every initial state."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import breadth_first_order

    n, n_a, m = product.n_states, product.n_actions, int(product.n_transitions)
    indices = np.empty(m + starts.size, dtype=np.int32)
    indices[:m] = product.succ
    indices[m:] = starts
    blocked = np.flatnonzero(~np.asarray(allowed, dtype=bool).reshape(-1))
    if blocked.size:
        pos, _ = entries_of_rows(product.row_ptr, blocked)
        indices[pos] = n
    indptr = np.empty(n + 3, dtype=np.int32)
    indptr[: n + 1] = product.row_ptr[::n_a]
    indptr[n + 1] = m
    indptr[n + 2] = m + starts.size
    ones = np.broadcast_to(np.float64(1.0), indices.shape)  # csgraph reads no edge data
    graph = csr_matrix((ones, indices, indptr), shape=(n + 2, n + 2))
    order = breadth_first_order(graph, n + 1, directed=True, return_predecessors=False)
    seen = np.zeros(n + 2, dtype=bool)
    seen[order] = True
    return seen[:n]


def _reachable_frontiers(product: Any, allowed: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Breadth-first by frontiers; each frontier's successors are made distinct with a stamp
    array (one scatter and one gather) instead of a sort or hash per frontier."""
    n_a = product.n_actions
    row_ptr, succ = product.row_ptr, product.succ
    seen = np.zeros(product.n_states, dtype=bool)
    stamp = np.zeros(product.n_states, dtype=np.int64)
    frontier = starts
    seen[frontier] = True
    flat = np.asarray(allowed, dtype=bool).reshape(-1)
    acts = np.arange(n_a, dtype=np.int64)
    while frontier.size:
        rows = (frontier[:, None] * n_a + acts).ravel()
        idx, _ = entries_of_rows(row_ptr, rows[flat[rows]])
        nxt = succ[idx]
        nxt = nxt[~seen[nxt]]
        if not nxt.size:
            break
        order = np.arange(nxt.size, dtype=np.int64)
        stamp[nxt] = order  # one position survives per state
        frontier = nxt[stamp[nxt] == order].astype(np.int64)
        seen[frontier] = True
    return seen
