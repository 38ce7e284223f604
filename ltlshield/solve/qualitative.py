"""Graph analyses on the product: the almost-sure-safe region and the states of value 0.

Both are computed backwards, frontier by frontier over the reverse graph, so the total work is
O(transitions) however many rounds the fixpoint needs.
"""

from __future__ import annotations

import numpy as np

from ltlshield.product import ProductMDP
from ltlshield.solve.rows import any_per_row, gather, reverse_graph


def almost_sure_region(
    product: ProductMDP, reverse: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray:
    """The greatest fixpoint W = {p : ∃a not violating with supp P(p, a, ·) ⊆ W} (bool[n]).

    From W the agent can stay safe forever with probability 1; outside W it cannot.
    """
    n, n_a = product.n_states, product.n_actions
    ok = product.enabled.copy()
    ok_by_state = ok.reshape(n, n_a)
    in_w = ok_by_state.any(axis=1)
    frontier = np.flatnonzero(~in_w)
    rev_ptr, rev_rows = reverse if reverse is not None else reverse_graph(product)
    while frontier.size:
        preds = gather(rev_ptr, rev_rows, frontier)
        preds = preds[ok[preds]]
        ok[preds] = False  # these actions may now leave W
        states = preds // n_a
        states = states[in_w[states]]
        dead = states[~ok_by_state[states].any(axis=1)]
        in_w[dead] = False
        frontier = distinct(dead)
    return in_w


def distinct(values: np.ndarray) -> np.ndarray:
    """Sorted distinct values (sort-based: faster than hashing for these integer arrays)."""
    if values.size < 2:
        return values
    values = np.sort(values)
    return values[np.concatenate(([True], values[1:] != values[:-1]))]


def almost_sure_actions(product: ProductMDP, region: np.ndarray) -> np.ndarray:
    """bool[n, n_actions]: actions that do not violate and keep every successor in ``region``."""
    leaves = any_per_row(~region[product.succ], product.row_ptr)
    return (product.enabled & ~leaves).reshape(product.n_states, product.n_actions)


def positive_region(
    product: ProductMDP, region: np.ndarray, reverse: tuple[np.ndarray, np.ndarray] | None = None
) -> np.ndarray:
    """States that reach ``region`` with positive probability using non-violating actions.

    With ``region`` = W these are exactly the states of positive unbounded safety value: a run
    that stays safe forever ends (almost surely) in an end component of non-violating actions,
    which lies inside W.
    """
    n_a = product.n_actions
    pos = region.copy()
    frontier = np.flatnonzero(region)
    rev_ptr, rev_rows = reverse if reverse is not None else reverse_graph(product)
    while frontier.size:
        states = gather(rev_ptr, rev_rows, frontier) // n_a
        new = states[~pos[states]]
        pos[new] = True
        frontier = distinct(new)
    return pos
