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

__all__ = [
    "SCIPY_REACH_ALWAYS",
    "SCIPY_REACH_MIN_TRANSITIONS",
    "reachable_added",
    "reachable_after",
    "reachable_under",
]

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


def _reachable_compiled(
    product: Any, allowed: np.ndarray, starts: np.ndarray, seen: np.ndarray | None = None
) -> np.ndarray | None:
    """``reachable_under`` by ``_kernels.reach_rows``, or None (kernels not built, or arrays it
    does not take). With ``seen``: marked in place from the distinct, unmarked ``starts``.
    The solvers' module is imported here, on first use."""
    from ltlshield.solve import native

    kernel = native.kernels()
    if kernel is None or product.succ.dtype != np.int32 or product.n_states >= _INT32_MAX:
        return None
    seen = np.zeros(product.n_states, dtype=bool) if seen is None else seen
    flat = np.ascontiguousarray(np.asarray(allowed, dtype=bool).reshape(-1))
    row_ptr = np.ascontiguousarray(product.row_ptr, dtype=np.int64)
    kernel.reach_rows(row_ptr, np.ascontiguousarray(product.succ), flat, product.n_actions,
                      np.ascontiguousarray(starts), seen)  # fmt: skip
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


def _reachable_frontiers(
    product: Any, allowed: np.ndarray, starts: np.ndarray, seen: np.ndarray | None = None
) -> np.ndarray:
    """Breadth-first by frontiers; each frontier's successors are made distinct with a stamp
    array (one scatter and one gather) instead of a sort or hash per frontier. With
    ``seen``: marked in place from the distinct, unmarked ``starts``."""
    n_a = product.n_actions
    row_ptr, succ = product.row_ptr, product.succ
    seen = np.zeros(product.n_states, dtype=bool) if seen is None else seen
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


def reachable_after(
    product: Any,
    reverse: tuple[np.ndarray, np.ndarray],
    old_allowed: np.ndarray,
    old_seen: np.ndarray,
    allowed: np.ndarray,
    states: np.ndarray,
    grown: np.ndarray,
    added: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """``reachable_under(product, allowed)`` from ``old_seen`` = ``reachable_under(old,
    old_allowed)`` when the allowed actions differ only at ``states`` and ``product`` differs
    from ``old`` only by successors added to rows of the states ``grown`` marks (bool[n];
    same states; ``reverse``: ``product``'s predecessor rows per state, a superset is fine,
    every edge is checked). ``added``: those transitions themselves (successor, product row;
    each one an edge of ``product``), when known: then only their targets are searched
    on, not the grown states' every row (``grown`` is not read).

    Decremental: a state that no old path through a removed (state, action) row reaches keeps
    an old path, all of whose rows are still allowed, so only the states the removed rows'
    successors reach under the old actions are at risk; those entered from a kept state by
    an allowed row, the start states at risk, the kept states with a newly allowed row, and
    the grown states (or the targets of the added transitions from kept states by allowed
    rows) seed a search over the new actions that skips the kept states.
    The same set as a search from the start states (tests/test_reach_after.py), visiting
    only the states at risk and those newly reached."""
    if added is not None:
        got = _after_compiled(product, reverse, old_allowed, old_seen, allowed, states, added)
        if got is not None:
            return got
    n_a = product.n_actions
    flat_old = np.asarray(old_allowed, dtype=bool).reshape(-1)
    flat = np.ascontiguousarray(allowed, dtype=bool).reshape(-1)
    states = np.asarray(states, dtype=np.int64)
    held = states[old_seen[states]]
    rows = (held[:, None] * n_a + np.arange(n_a, dtype=np.int64)).ravel()
    lost = rows[flat_old[rows] & ~flat[rows]]
    opened = rows[~flat_old[rows] & flat[rows]] // n_a  # kept ones: expanded again below
    idx, _ = entries_of_rows(product.row_ptr, lost)
    risk = np.zeros(product.n_states, dtype=bool)
    _expand(product, flat_old, risk, distinct(product.succ[idx].astype(np.int64)))
    keep = old_seen & ~risk
    at_risk = np.flatnonzero(risk)
    ptr, pred = reverse
    where, _ = entries_of_rows(ptr, at_risk)
    into = np.repeat(at_risk, ptr[at_risk + 1] - ptr[at_risk])
    pr = pred[where].astype(np.int64)
    ok = flat[pr] & keep[pr // n_a]
    pr, into = pr[ok], into[ok]
    idx, lens = entries_of_rows(product.row_ptr, pr)
    owner = np.repeat(np.arange(pr.size, dtype=np.int64), lens)
    entered = into[owner[product.succ[idx] == into[owner]]]
    starts = np.asarray(product.initial_states, dtype=np.int64)
    # (added: a kept state's new transitions by allowed rows into states not kept)
    news = np.flatnonzero(grown & keep) if added is None else _added_targets(n_a, flat, keep, added)
    more = [entered, starts[~keep[starts]], opened[keep[opened]], news]
    frontier = distinct(np.concatenate(more))
    keep[frontier] = False  # (expanded below, marked there)
    _expand(product, flat, keep, frontier)
    return keep


def _expand(product: Any, flat: np.ndarray, seen: np.ndarray, frontier: np.ndarray) -> None:
    """Mark in ``seen`` (in place) every state reached from the distinct, unmarked states
    ``frontier`` over the rows ``flat`` allows: ``reachable_under``'s own searches (the
    compiled one when built, else by frontiers) started from a marked set."""
    if frontier.size and _reachable_compiled(product, flat, frontier, seen) is None:
        _reachable_frontiers(product, flat, frontier, seen)


def _after_compiled(
    product: Any,
    reverse: tuple[np.ndarray, np.ndarray],
    old_allowed: np.ndarray,
    old_seen: np.ndarray,
    allowed: np.ndarray,
    states: np.ndarray,
    added: tuple[np.ndarray, np.ndarray],
) -> np.ndarray | None:
    """``reachable_after`` with ``added`` by ``_growth.reach_after`` (one call, the same
    set), or None (not built, or arrays it does not take)."""
    from ltlshield.solve import native

    kernel = native.growth()
    fn = getattr(kernel, "reach_after", None)
    if fn is None or product.row_ptr.dtype != np.int64:
        return None
    c = np.ascontiguousarray
    seen = np.empty(product.n_states, dtype=bool)
    fn(
        c(product.row_ptr), c(product.succ), product.n_actions, c(old_allowed, bool).reshape(-1),
        c(allowed, bool).reshape(-1), c(old_seen, bool), c(states), c(reverse[0]),
        c(reverse[1]), c(product.initial_states), c(added[0]), c(added[1]), seen,
    )  # fmt: skip
    return seen


def _added_targets(
    n_a: int, flat: np.ndarray, seen: np.ndarray, added: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """The unmarked targets of the transitions ``added`` (successor, product row) whose row
    ``flat`` allows at a state ``seen`` marks (int64, possibly repeated)."""
    to = np.asarray(added[0], dtype=np.int64)
    rows = np.asarray(added[1], dtype=np.int64)
    ok = flat[rows] & seen[rows // n_a]
    to = to[ok]
    return to[~seen[to]]


def reachable_added(
    product: Any, allowed: np.ndarray, seen: np.ndarray, added: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """``reachable_under(product, allowed)`` from ``seen`` = ``reachable_under(old,
    allowed)`` when ``product`` differs from ``old`` only by the transitions ``added``
    (successor, product row, each an edge of ``product``; same states): ``seen``
    (copied) grown by what those transitions' targets reach, searched only from the targets
    of the ones leaving a marked state by an allowed row (absorbed skips only add
    successors: shield/absorb.py ``settle``)."""
    flat = np.ascontiguousarray(allowed, dtype=bool).reshape(-1)
    out = np.array(seen, dtype=bool, copy=True)
    frontier = distinct(_added_targets(product.n_actions, flat, out, added))
    _expand(product, flat, out, frontier)
    return out
