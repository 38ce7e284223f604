"""Maximal probability of no violation: finite horizon H and unbounded, point or robust.

DESIGN.md: V_0(p) = 1 if some action does not violate at once, else 0;
Q_k(p, a) = 0 if a violates (or its row is unknown), else Σ P(p, a, p') V_{k-1}(p');
V_k = max_a Q_k. States in the almost-sure region W have V_k = 1 for every k and states with
V_0 = 0 stay 0; only the others are iterated. Unbounded values use interval iteration on the
states of value strictly between 0 and 1 (found by graph analysis first): a lower bound from
the reachability of W and an upper bound from the safety iteration. No end component of
non-violating actions lies outside W, so both converge to the same limit and stopping when
they are ``2 * tol`` apart is sound.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ltlshield.errors import ModelError
from ltlshield.product import ProductMDP
from ltlshield.solve.qualitative import almost_sure_region, positive_region
from ltlshield.solve.robust import RobustRows
from ltlshield.solve.rows import reverse_graph, transition_matrix


@dataclass(frozen=True, eq=False)
class SafetyValues:
    """V[p] and Q[p, a] (float64); ``error`` bounds |V - true value| (0 for finite horizons).

    ``exact`` is False only if an unbounded iteration hit ``max_iterations`` before its bounds
    met; then ``V`` is the (sound) upper bound and ``error`` the remaining gap.
    """

    V: np.ndarray
    Q: np.ndarray
    horizon: int | None
    iterations: int
    exact: bool
    error: float
    robust: bool
    region: np.ndarray  # bool[n]: the almost-sure region W (value 1 for every horizon)


Backup = Callable[[np.ndarray], np.ndarray]  # values[n] -> Q over the block's rows


def _row_radius(product: ProductMDP) -> np.ndarray:
    mdp = product.mdp
    if mdp.l1_radius is None:
        raise ModelError("robust values need an MDP estimated with a confidence level")
    n_a = product.n_actions
    mdp_rows = (product.s_of.astype(np.int64)[:, None] * n_a + np.arange(n_a)).ravel()
    return np.asarray(mdp.l1_radius, dtype=np.float64)[mdp_rows]


def _block_backup(product: ProductMDP, states: np.ndarray, robust: bool) -> Backup:
    """Q over the rows of ``states`` as a function of the full value vector."""
    n, n_a = product.n_states, product.n_actions
    whole = states.size == n
    rows = (states.astype(np.int64)[:, None] * n_a + np.arange(n_a)).ravel()
    if robust:
        radius = _row_radius(product)
        block = RobustRows.select(product.row_ptr, product.succ, product.prob, radius, rows)
        return block.backup
    matrix = transition_matrix(product)
    if not whole:
        matrix = matrix[rows]
    return matrix.dot


def _full_backup(product: ProductMDP, robust: bool) -> Backup:
    return _block_backup(product, np.arange(product.n_states), robust)


def _max_over_actions(q_rows: np.ndarray, n_a: int) -> np.ndarray:
    return q_rows.reshape(-1, n_a).max(axis=1)


def safety_values(
    product: ProductMDP,
    horizon: int | None,
    *,
    robust: bool = False,
    init: np.ndarray | None = None,
    tol: float = 1e-10,
    max_iterations: int = 1_000_000,
) -> SafetyValues:
    """V_H and Q_H per DESIGN.md; ``horizon=None`` gives the unbounded limit within ``tol``.

    ``robust`` uses the worst distribution in each row's L1 ball (the MDP must have been
    estimated with a confidence). ``init`` warm-starts the unbounded iteration: it is used as a
    lower and/or upper starting bound only where it passes the corresponding sound check.
    """
    if horizon is not None and horizon < 0:
        raise ValueError(f"horizon must be >= 0, got {horizon}")
    n, n_a = product.n_states, product.n_actions
    enabled = product.enabled.reshape(n, n_a)
    alive = enabled.any(axis=1)
    reverse = reverse_graph(product)
    region = almost_sure_region(product, reverse)
    if horizon is None:
        return _unbounded(product, region, reverse, robust, init, tol, max_iterations)
    values: np.ndarray = np.asarray(alive, dtype=np.float64)
    if horizon == 0:
        return SafetyValues(values, enabled.astype(np.float64), 0, 0, True, 0.0, robust, region)
    todo = np.flatnonzero(alive & ~region)
    backup = _block_backup(product, todo, robust) if todo.size else None
    iterations = 0
    for _ in range(horizon - 1):
        if backup is None:
            break
        new = _max_over_actions(backup(values), n_a)
        iterations += 1
        if np.array_equal(new, values[todo]):
            break  # a fixpoint: every later iterate is the same
        values[todo] = new
    q = _full_backup(product, robust)(values).reshape(n, n_a)
    v = q.max(axis=1)
    v[region] = 1.0
    return SafetyValues(v, q, horizon, iterations + 1, True, 0.0, robust, region)


def _unbounded(
    product: ProductMDP,
    region: np.ndarray,
    reverse: tuple[np.ndarray, np.ndarray],
    robust: bool,
    init: np.ndarray | None,
    tol: float,
    max_iterations: int,
) -> SafetyValues:
    n, n_a = product.n_states, product.n_actions
    positive = positive_region(product, region, reverse)
    todo = np.flatnonzero(positive & ~region)
    lower = region.astype(np.float64)
    upper = positive.astype(np.float64)
    iterations = 0
    gap = 0.0
    if todo.size:
        backup = _block_backup(product, todo, robust)

        def step(vec: np.ndarray) -> np.ndarray:
            return _max_over_actions(backup(vec), n_a)

        if init is not None:
            guess = np.clip(np.asarray(init, dtype=np.float64), 0.0, 1.0)
            cand = lower.copy()
            cand[todo] = guess[todo]
            if (step(cand) >= cand[todo]).all():  # F(x) >= x: x is below the value
                lower = cand
            cand = upper.copy()
            cand[todo] = np.minimum(guess[todo] + 1e-6, 1.0)
            if (step(cand) <= cand[todo]).all():  # F(y) <= y: y is above the value
                upper = cand
        while True:
            gap = float((upper[todo] - lower[todo]).max())
            if gap <= 2.0 * tol or iterations >= max_iterations:
                break
            lower[todo] = np.maximum(step(lower), lower[todo])
            upper[todo] = np.minimum(step(upper), upper[todo])
            iterations += 1
            if iterations % 16 == 0:  # optimistic guess: an upper bound just above the lower
                cand = upper.copy()
                cand[todo] = np.minimum(lower[todo] + tol, upper[todo])
                if (step(cand) <= cand[todo]).all():
                    upper = cand
    exact = gap <= 2.0 * tol
    values = (lower + upper) / 2.0 if exact else upper
    q = _full_backup(product, robust)(values).reshape(n, n_a)
    v = q.max(axis=1)
    v[region] = 1.0
    v[~positive] = 0.0
    error = gap / 2.0 if exact else gap
    return SafetyValues(v, q, None, iterations, exact, error, robust, region)
