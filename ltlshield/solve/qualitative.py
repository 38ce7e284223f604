"""Graph analyses on the product: the almost-sure-safe region and the states of value 0.

Both are backward fixpoints computed frontier by frontier. A frontier with few predecessors is
expanded over the reverse graph (work proportional to its in-degree); a large one by one pass
over all transitions (direction-optimizing, as in graph BFS) -- so the total work stays
O(transitions) however many rounds the fixpoint needs, and the reverse graph is only built
when some round is small.
"""

from __future__ import annotations

import numpy as np

from ltlshield.mdp.csr import distinct
from ltlshield.product import ProductMDP
from ltlshield.solve import native
from ltlshield.solve.rows import (
    distinct_states,
    gather,
    is_small,
    reverse_graph,
    rows_reaching,
)

Reverse = tuple[np.ndarray, np.ndarray]
# frontiers of more than 1/WIDE_FRONTIER of the states: their in-degree is counted before the
# reverse graph is built (a wide frontier often takes the full pass)
WIDE_FRONTIER = 64


class _LazyReverse:
    """The reverse graph, built on first use (or taken from the caller)."""

    def __init__(self, product: ProductMDP, given: Reverse | None) -> None:
        self.product = product
        self.value = given

    def __call__(self) -> Reverse:
        if self.value is None:
            self.value = reverse_graph(self.product)
        return self.value

    def work(self, frontier: np.ndarray) -> int:
        """How many transitions enter ``frontier``: from the reverse graph (built now if it
        is not yet, unless the frontier is a sizable share of the states: then one gather
        over the successors counts them, a fraction of building the graph -- which a round
        that then takes the full pass would have built for nothing)."""
        if self.value is None and frontier.size * WIDE_FRONTIER > self.product.n_states:
            mark = np.zeros(self.product.n_states, dtype=bool)
            mark[frontier] = True
            return int(np.count_nonzero(mark[self.product.succ]))
        ptr = self()[0]
        return int((ptr[frontier + 1] - ptr[frontier]).sum())


def _small(frontier: np.ndarray, product: ProductMDP, reverse: _LazyReverse) -> bool:
    """Expand ``frontier`` backwards (True) or by a full pass over all transitions (False)?

    Frontiers are disjoint, so at most a few rounds can need a large share of all transitions:
    those take the full pass, the others the reverse graph. On large products the full pass is
    one compiled mat-vec (``rows.rows_reaching``), so it wins from an eighth of the transitions.
    The reverse graph is built only when a round is small.
    """
    if reverse.value is None and frontier.size * 8 > product.n_states:
        return False  # a big first frontier: do not build the reverse graph for it
    work = reverse.work(frontier)
    return work * (3 if is_small(product) else 8) < product.n_transitions


def almost_sure_region(product: ProductMDP, reverse: Reverse | None = None) -> np.ndarray:
    """The almost-sure-safe region W: the greatest fixpoint of "some action does not violate and
    keeps every successor in W" (bool[n_product]).

    Examples
    --------
    >>> from ltlshield.automata.translate import translate
    >>> from ltlshield.mdp.generate import edge_pit_mdp
    >>> from ltlshield.product import build_product
    >>> mdp = edge_pit_mdp()
    >>> product = build_product(translate("G !pit"), mdp)
    >>> region = almost_sure_region(product)
    >>> region.tolist(), almost_sure_actions(product, region).tolist()
    ([True, True, False], [[True, True], [True, False], [False, False]])
    """
    return almost_sure_region_actions(product, reverse)[0]


def almost_sure_region_actions(
    product: ProductMDP, reverse: Reverse | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """W and ``almost_sure_actions(product, W)`` from one fixpoint: the rows the fixpoint keeps
    are exactly those (every state that leaves W is once a frontier, and every row reaching a
    frontier is struck), so the actions cost no extra pass over the transitions. With the
    compiled kernels and a given reverse graph: the same fixpoint by one worklist in C."""
    n, n_a = product.n_states, product.n_actions
    c = native.kernels()
    if c is not None and reverse is not None:  # one compiled worklist over the reverse graph
        ok, in_w = product.enabled.copy(), np.empty(n, dtype=bool)
        c.almost_sure(reverse[0], reverse[1], n_a, ok, in_w)
        return in_w, ok.reshape(n, n_a)
    rev = _LazyReverse(product, reverse)
    ok = product.enabled.copy()
    ok_by_state = ok.reshape(n, n_a)
    in_w = any_action(ok, n_a)
    frontier = np.flatnonzero(~in_w)
    while frontier.size:
        if not _small(frontier, product, rev):
            ok &= ~rows_reaching(product, ~in_w)
            still = any_action(ok, n_a)
            frontier = np.flatnonzero(in_w & ~still)
            in_w = still
            continue
        rev_ptr, rev_rows = rev()
        preds = gather(rev_ptr, rev_rows, frontier)
        preds = preds[ok[preds]]
        ok[preds] = False  # these actions may now leave W
        states = distinct_states(preds // n_a, n)  # each state checked once
        states = states[in_w[states]]
        frontier = states[~any_action(ok_by_state[states].ravel(), n_a)]
        in_w[frontier] = False
    return in_w, ok_by_state


def any_action(rows: np.ndarray, n_a: int) -> np.ndarray:
    """any over each state's n_a consecutive rows (strided: faster than .any(axis=1))."""
    out = rows[0::n_a].copy()
    for a in range(1, n_a):
        out |= rows[a::n_a]
    return out


def alive_states(product: ProductMDP) -> np.ndarray:
    """bool[n]: states with an enabled action (a non-empty row): ``any_action(
    product.enabled)`` by one compare of the row pointer at the states' first rows (the
    pointer is monotone, so a state's rows hold entries iff its pointer span is non-empty)."""
    n_a, ptr = product.n_actions, product.row_ptr
    return np.asarray(ptr[n_a::n_a] > ptr[:-1:n_a], dtype=bool)


def almost_sure_actions(product: ProductMDP, region: np.ndarray) -> np.ndarray:
    """bool[n, n_actions]: actions that do not violate and keep every successor in ``region``.

    ``almost_sure_region``'s example shows it on a three-state model.
    """
    leaves = rows_reaching(product, ~region)
    return (product.enabled & ~leaves).reshape(product.n_states, product.n_actions)


def positive_region(
    product: ProductMDP, region: np.ndarray, reverse: Reverse | None = None
) -> np.ndarray:
    """States that reach ``region`` with positive probability using non-violating actions.

    With ``region`` = W these are exactly the states of positive unbounded safety value: a run
    that stays safe forever ends (almost surely) in an end component of non-violating actions,
    which lies inside W.

    Examples
    --------
    >>> from ltlshield.automata.translate import translate
    >>> from ltlshield.mdp.generate import edge_pit_mdp
    >>> from ltlshield.product import build_product
    >>> mdp = edge_pit_mdp()
    >>> product = build_product(translate("G !pit"), mdp)
    >>> positive_region(product, almost_sure_region(product)).tolist()
    [True, True, False]

    With the reverse graph given and the compiled kernels built (solve/native.py:
    ``online``), one backward search from ``region`` (``backward_depth``, every state
    expanded): the same set, without the frontier rounds.
    """
    n_a = product.n_actions
    if native.online() is not None and reverse is not None:
        return affected_depth(reverse, n_a, np.asarray(region, dtype=bool)) >= 0
    rev = _LazyReverse(product, reverse)
    pos = region.copy()
    frontier = np.flatnonzero(region)
    while frontier.size:
        if not _small(frontier, product, rev):
            hit = any_action(rows_reaching(product, pos), n_a)
            frontier = np.flatnonzero(hit & ~pos)
            pos |= hit
            continue
        rev_ptr, rev_rows = rev()
        states = gather(rev_ptr, rev_rows, frontier) // n_a
        new = states[~pos[states]]
        pos[new] = True
        frontier = distinct_states(new, product.n_states)
    return pos


def affected_depth(
    reverse: tuple[np.ndarray, np.ndarray],
    n_a: int,
    seeds: np.ndarray,
    through: np.ndarray | None = None,
    steps: int | None = None,
) -> np.ndarray:
    """int64[n]: backward distance from the seeds (bool[n]), -1 where none is reached within
    ``steps`` (None: no limit); the search expands the seeds and the states of ``through``
    only (None: every state; the others are reached but their predecessors are not: their
    values are fixed). With the compiled kernels (solve/native.py: ``online``) one call to
    ``backward_depth`` searches (same depths)."""
    depth = np.full(seeds.shape[0], -1, dtype=np.int64)
    expand = None if through is None else seeds | through
    kernel = native.online()
    if kernel is not None:
        depth[seeds] = 0
        kernel.backward_depth(
            reverse[0], reverse[1], n_a, depth, expand, -1 if steps is None else steps
        )
        return depth
    frontier = np.flatnonzero(seeds)
    depth[frontier] = 0
    d = 0
    while frontier.size and (steps is None or d < steps):
        d += 1
        grow = frontier if expand is None else frontier[expand[frontier]]
        if not grow.size:
            break
        states = distinct(gather(reverse[0], reverse[1], grow) // n_a)
        frontier = states[depth[states] < 0]
        depth[frontier] = d
    return depth
