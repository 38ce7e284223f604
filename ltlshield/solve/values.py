"""Maximal probability of no violation: finite horizon H and unbounded, point or robust.

DESIGN.md: V_0(p) = 1 if some action does not violate at once, else 0;
Q_k(p, a) = 0 if a violates (or its row is unknown), else Σ P(p, a, p') V_{k-1}(p');
V_k = max_a Q_k. Violating and unknown rows have no successors in the product, so one sparse
mat-vec gives every Q_k. States with V_0 = 0 stay 0 and states of the almost-sure region W
stay 1; only the others are iterated. Unbounded values use interval iteration on the states of
value strictly between 0 and 1 (found by graph analysis first): a lower bound from the
reachability of W and an upper bound from the safety iteration. No end component of
non-violating actions lies outside W, so both converge to the same limit and stopping when
they are ``2 * tol`` apart is sound.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ltlshield.errors import ModelError
from ltlshield.product import ProductMDP
from ltlshield.solve import native
from ltlshield.solve.layout import Iterator, Layout, layers_from, make_layout
from ltlshield.solve.policy_chain import policy_bounds
from ltlshield.solve.qualitative import (
    alive_states,
    almost_sure_region_actions,
    positive_region,
)
from ltlshield.solve.race import Runner, race
from ltlshield.solve.robust import RobustRows
from ltlshield.solve.rows import SMALL, is_small, matvec, reverse_graph
from ltlshield.solve.sweep import Sweeper


@dataclass(frozen=True, eq=False)
class SafetyValues:
    """V[p] and Q[p, a] (float64); ``error`` bounds |V - true value| (0 for finite horizons).

    ``exact`` is False only if an unbounded iteration hit ``max_iterations`` before its bounds
    met; then ``V`` is the (sound) upper bound and ``error`` the remaining gap. ``region`` is
    the almost-sure region W when it was computed (always for ``horizon=None``, or when the
    caller passed it), else None; ``actions`` W's almost-sure actions (bool[n, n_actions],
    ``qualitative.almost_sure_actions``) when the solve computed W itself (an unbounded
    solve without ``region``: one fixpoint gives both), else None.
    """

    V: np.ndarray
    Q: np.ndarray
    horizon: int | None
    iterations: int
    exact: bool
    error: float
    robust: bool
    region: np.ndarray | None
    actions: np.ndarray | None = None


Step = Callable[[np.ndarray], np.ndarray]  # values[n] -> next values[n]


def _row_radius(product: ProductMDP) -> np.ndarray:
    mdp = product.mdp
    if mdp.l1_radius is None:
        raise ModelError("robust values need an MDP estimated with a confidence level")
    n_a = product.n_actions
    mdp_rows = (product.s_of.astype(np.int64)[:, None] * n_a + np.arange(n_a)).ravel()
    return np.asarray(mdp.l1_radius, dtype=np.float64)[mdp_rows]


def max_over_actions(q_rows: np.ndarray, n_a: int) -> np.ndarray:
    """max over each state's n_a consecutive rows (strided maximum: faster than .max(axis=1))."""
    out = q_rows[0::n_a].copy()
    for a in range(1, n_a):
        np.maximum(out, q_rows[a::n_a], out=out)
    return out


def q_backup(product: ProductMDP, robust: bool) -> Callable[[np.ndarray], np.ndarray]:
    """values[n] -> Q over all product rows (flat), point estimate or worst case."""
    if robust:
        rows = np.arange(product.n_states * product.n_actions, dtype=np.int64)
        radius = _row_radius(product)
        return RobustRows.select(product.row_ptr, product.succ, product.prob, radius, rows).backup
    return matvec(product)


def bellman_step(
    product: ProductMDP, todo: np.ndarray, full: Callable[[np.ndarray], np.ndarray]
) -> Step:
    """One Bellman update of the states ``todo`` with the backup ``full`` (robust values);
    every other state keeps its value."""
    n, n_a = product.n_states, product.n_actions
    keep = np.ones(n, dtype=bool)
    keep[todo] = False
    kept = np.flatnonzero(keep)

    def step_full(values: np.ndarray) -> np.ndarray:
        out = max_over_actions(full(values), n_a)
        out[kept] = values[kept]
        return out

    return step_full


def safety_values(
    product: ProductMDP,
    horizon: int | None,
    *,
    robust: bool = False,
    init: np.ndarray | None = None,
    tol: float = 1e-10,
    region: np.ndarray | None = None,
    max_iterations: int = 1_000_000,
    reverse: tuple[np.ndarray, np.ndarray] | None = None,
) -> SafetyValues:
    """Safety values of every product state and action over ``horizon`` steps (None: unbounded).

    V_0(s, q) = 1 if some action does not violate at once; Q_k(s, q, a) = 0 for a violating or
    unknown row, else the expected V_{k-1} of the successors; V_k = max_a Q_k (DESIGN.md,
    "Semantics of the product"). ``robust=True`` takes the worst case over the MDP's confidence
    sets instead of the point estimate. ``reverse``: the product's reverse graph
    (``rows.reverse_graph``) when the caller has it already (unbounded solves use it for the
    graph analyses; it is built otherwise); ``region``: W, when known.

    Returns
    -------
    SafetyValues
        ``V`` float64[n_product], ``Q`` float64[n_product, n_actions], the horizon, the
        iterations used and whether the unbounded value is exact.

    Examples
    --------
    >>> from ltlshield.automata.translate import translate
    >>> from ltlshield.mdp.generate import edge_pit_mdp
    >>> from ltlshield.product import build_product
    >>> mdp = edge_pit_mdp()
    >>> values = safety_values(build_product(translate("G !pit"), mdp), 5)
    >>> values.V.tolist(), values.Q[1].round(3).tolist()
    ([1.0, 1.0, 0.0], [1.0, 0.7])
    """
    if horizon is not None and horizon < 0:
        raise ValueError(f"horizon must be >= 0, got {horizon}")
    n, n_a = product.n_states, product.n_actions
    full = q_backup(product, robust)
    if horizon is None:
        return _unbounded(product, full, robust, init, tol, max_iterations, region, reverse)
    alive = alive_states(product)
    values: np.ndarray = np.asarray(alive, dtype=np.float64)
    if horizon == 0:
        q0 = product.enabled.reshape(n, n_a).astype(np.float64)
        return SafetyValues(values, q0, 0, 0, True, 0.0, robust, region)
    todo = np.flatnonzero(alive if region is None else alive & ~region)
    if robust:
        values, iterations = _finite_robust(product, todo, full, values, horizon)
    else:
        values, iterations = _finite_point(product, todo, values, horizon)
    q_rows = full(values)
    v = max_over_actions(q_rows, n_a)  # strided, as above
    if region is not None:
        v[region] = 1.0
    return SafetyValues(v, q_rows.reshape(n, n_a), horizon, iterations, True, 0.0, robust, region)


def _finite_point(
    product: ProductMDP, todo: np.ndarray, values: np.ndarray, horizon: int
) -> tuple[np.ndarray, int]:
    """V_{H-1} by Jacobi sweeps: full ones on the (identity) solver layout, local ones once few
    states still change (solve/sweep.py); both bit-identical to plain mat-vecs."""
    if not todo.size or horizon < 2:
        return values, 1
    it = Iterator(make_layout(product, todo))
    sweep = Sweeper(product, todo, lambda x: it.jacobi(x, skip=False))
    iterations = 1
    for _ in range(horizon - 1):
        new = sweep(values)
        if sweep.changed is not None and not sweep.changed.size:
            break  # a fixpoint: every later iterate is the same
        values = new
        iterations += 1
    return values, iterations


def _finite_robust(
    product: ProductMDP,
    todo: np.ndarray,
    full: Callable[[np.ndarray], np.ndarray],
    values: np.ndarray,
    horizon: int,
) -> tuple[np.ndarray, int]:
    """V_{H-1} with the robust backup (Jacobi sweeps over the product rows)."""
    sweep = Sweeper(product, todo, bellman_step(product, todo, full), local=False)
    iterations = 1
    for _ in range(horizon - 1):
        new = sweep(values)
        if sweep.changed is not None and not sweep.changed.size:
            break
        values = new
        iterations += 1
    return values, iterations


def _unbounded(
    product: ProductMDP,
    full: Callable[[np.ndarray], np.ndarray],
    robust: bool,
    init: np.ndarray | None,
    tol: float,
    max_iterations: int,
    region: np.ndarray | None,
    reverse: tuple[np.ndarray, np.ndarray] | None = None,
) -> SafetyValues:
    n, n_a = product.n_states, product.n_actions
    if reverse is None:
        reverse = reverse_graph(product)
    actions = None
    if region is None:  # (with the reverse graph: the compiled fixpoint when built)
        region, actions = almost_sure_region_actions(product, reverse)
    # BFS layers back from W: positive_region's states (layer >= 0), and the Gauss-Seidel order
    layers = None if robust else layers_from(product, region, reverse)
    positive = positive_region(product, region, reverse) if layers is None else layers >= 0
    del reverse  # (peak memory: the solver layout is built next)
    todo = np.flatnonzero(positive & ~region)
    bounds = Bounds(region.astype(np.float64), positive.astype(np.float64), 0, False)
    if todo.size and layers is None:
        bounds = _robust_bounds(product, full, todo, bounds, init, tol, max_iterations)
    elif todo.size and layers is not None:
        if init is None and uses_policy_chain(product):
            bounds = _policy_bounds(product, layers, bounds, tol, max_iterations)
        else:  # warm starts and small products: Gauss-Seidel sweeps over all actions
            layout = make_layout(product, todo, layers)
            bounds = _point_bounds(layout, bounds, init, tol, max_iterations)
    lower, upper = bounds.lower, bounds.upper
    gap = float((upper[todo] - lower[todo]).max()) if todo.size else 0.0
    exact = bounds.stalled or gap <= 2.0 * tol
    values = upper if bounds.stalled or not exact else (lower + upper) / 2.0
    c = native.kernels()
    if c is not None and not robust and not is_small(product):  # Q and V in one compiled
        q_flat, v = np.empty(n * n_a), np.empty(n)  # pass (the floats of full's mat-vec)
        x = np.ascontiguousarray(values, dtype=np.float64)
        c.backup_all(product.row_ptr, product.succ, product.prob, n_a, x, q_flat, v)
    else:
        q_flat = full(values)
        v = max_over_actions(q_flat, n_a)
    q = q_flat.reshape(n, n_a)
    v[region] = 1.0
    v[~positive] = 0.0
    error = 0.0 if bounds.stalled else gap / 2.0 if exact else gap
    return SafetyValues(v, q, None, bounds.iterations, exact, error, robust, region, actions)


@dataclass(frozen=True, eq=False)
class Bounds:
    """A lower and an upper bound of the unbounded value; ``stalled``: the upper bound is a
    floating-point fixpoint (the greatest one, i.e. the value)."""

    lower: np.ndarray
    upper: np.ndarray
    iterations: int
    stalled: bool


def _robust_bounds(
    product: ProductMDP,
    full: Callable[[np.ndarray], np.ndarray],
    todo: np.ndarray,
    cold: Bounds,
    init: np.ndarray | None,
    tol: float,
    max_iterations: int,
) -> Bounds:
    """Interval iteration with the robust backup (Jacobi sweeps over the product rows)."""
    step = bellman_step(product, todo, full)
    lower, upper = cold.lower, cold.upper
    if init is not None:
        lower = _robust_warm_lower(step, todo, lower, init)
    iterations = 0
    while True:
        gap = float((upper[todo] - lower[todo]).max())
        if gap <= 2.0 * tol or iterations >= max_iterations:
            return Bounds(lower, upper, iterations, False)
        lower = np.maximum(step(lower), lower)
        new_upper = np.minimum(step(upper), upper)
        iterations += 1
        if np.array_equal(new_upper, upper):
            return Bounds(lower, upper, iterations, True)
        upper = new_upper


POLICY_CHAIN_MIN_TRANSITIONS = SMALL + 1  # smaller products: numpy layout sweeps, no scipy


def uses_policy_chain(product: ProductMDP) -> bool:
    """Cold unbounded point solves of products this large use solve/policy_chain.py."""
    return product.n_transitions >= POLICY_CHAIN_MIN_TRANSITIONS


def _policy_bounds(
    product: ProductMDP, layers: np.ndarray, cold: Bounds, tol: float, max_iterations: int
) -> Bounds:
    """Modified policy iteration inside optimistic value iteration; if its guesses keep
    failing (or scipy's kernel is missing), interval iteration on the solver layout from its
    (sound) lower bound."""
    region, positive = cold.lower > 0.0, cold.upper > 0.0
    res = policy_bounds(product, region, positive, layers, tol, max_iterations)
    if res is not None and res.certified:
        return Bounds(res.lower, res.upper, res.iterations, False)
    done = 0 if res is None else res.iterations
    lower = cold.lower if res is None else res.lower
    layout = make_layout(product, np.flatnonzero(positive & ~region), layers)
    lo, hi = layout.to_internal(lower), layout.to_internal(cold.upper)
    lo, hi, more, stalled = _interval(layout, lo, hi, tol, max(0, max_iterations - done))
    return Bounds(layout.to_product(lo), layout.to_product(hi), done + more, stalled)


def _point_bounds(
    layout: Layout, cold: Bounds, init: np.ndarray | None, tol: float, max_iterations: int
) -> Bounds:
    """Point estimates on the solver layout (internal order inside, product order out):
    optimistic value iteration from below, raced sweep for sweep against plain Gauss-Seidel
    from the warm guess ``init`` if given (solve/race.py: a guess above the value can descend
    very slowly), else interval iteration."""
    lo, hi = layout.to_internal(cold.lower), layout.to_internal(cold.upper)
    lower = lo.copy()  # the optimistic runner's lower bound, in place (always sound)
    runners: list[Runner[tuple[np.ndarray, np.ndarray]]] = [_optimistic(layout, lower, hi, tol)]
    if init is not None:  # the warm guess first: it usually certifies within a few sweeps
        runners.insert(0, _from_guess(layout, lo, hi, init, tol))
    won, iterations = race(runners, max_iterations)
    stalled = False
    if won is not None:
        lo, hi = won
    else:  # interval iteration (when every guess failed) from the sound lower bound
        lo, hi, more, stalled = _interval(layout, lower, hi, tol, max_iterations - iterations)
        iterations += more
    return Bounds(layout.to_product(lo), layout.to_product(hi), iterations, stalled)


SLACK = 1e-15  # certification checks allow this much floating-point rounding


def _robust_warm_lower(
    step: Step, todo: np.ndarray, lower: np.ndarray, init: np.ndarray
) -> np.ndarray:
    """``init`` as the robust lower start if F(x) >= x (then x <= the greatest fixpoint, the
    robust safety value); upper guesses are never taken in robust mode, where the fixpoint
    need not be unique."""
    cand = lower.copy()
    cand[todo] = np.clip(np.asarray(init, dtype=np.float64)[todo], 0.0, 1.0)
    return cand if (step(cand)[todo] >= cand[todo] - SLACK).all() else lower


def _certified(layout: Layout, x: np.ndarray, below: bool) -> bool:
    """One full Jacobi step: F(x) >= x (x is below the value) or F(x) <= x (above it)."""
    t = layout.todo
    fx = Iterator(layout).jacobi(x, skip=False)[t]  # one full step, no skipping records
    return bool((fx >= x[t] - SLACK).all() if below else (fx <= x[t] + SLACK).all())


def _from_guess(
    layout: Layout,
    lower: np.ndarray,
    upper: np.ndarray,
    init: np.ndarray,
    tol: float,
    attempts: int = 4,
) -> Runner[tuple[np.ndarray, np.ndarray]]:
    """Warm start for point estimates (a solve/race.py runner): plain (Gauss-Seidel) value
    iteration from ``init`` (from any start it converges to the unique fixpoint), then
    certify ``lo = x - tol/2`` by F(lo) >= lo (so lo is below the value) and ``hi = x +
    tol/2`` by F(hi) <= hi (so hi is above it). Internal order. Gives up after ``attempts``
    failed certificates."""
    t = layout.todo
    x = lower.copy()
    x[t] = np.clip(layout.to_internal(init)[t], 0.0, 1.0)
    it = Iterator(layout)
    threshold = tol / 4.0
    while attempts > 0:
        delta = it.gauss_seidel(x)
        if delta <= threshold:
            lo, hi = x.copy(), x.copy()
            lo[t] = np.maximum(x[t] - tol / 2.0, lower[t])
            hi[t] = np.minimum(x[t] + tol / 2.0, upper[t])
            if _certified(layout, lo, True) and _certified(layout, hi, False):
                yield lo, hi
                return
            attempts -= 1
            threshold /= 16.0
        yield None


def _optimistic(
    layout: Layout,
    lower: np.ndarray,
    upper: np.ndarray,
    tol: float,
    attempts: int = 24,
) -> Runner[tuple[np.ndarray, np.ndarray]]:
    """Optimistic value iteration (Hartmanns & Kaminski 2020) for point estimates (a
    solve/race.py runner): iterate the lower bound only, in place in ``lower`` (Gauss-Seidel
    sweeps from below stay below the value); once a sweep moved it by at most ``threshold``,
    guess ``lower + tol`` and keep it as the upper bound if one Jacobi step does not raise it
    (then it is above the unique fixpoint); after a failed guess the threshold shrinks
    4-fold. Internal order. Gives up after ``attempts`` failed guesses (``lower`` is then
    the sound lower bound reached)."""
    t = layout.todo
    it = Iterator(layout)
    threshold = tol / 2.0
    while attempts > 0:
        delta = it.gauss_seidel(lower, monotone=True)
        if delta == 0.0:  # a fixpoint from below: the (unique) value, up to rounding
            yield lower.copy(), lower.copy()
            return
        if delta <= threshold:
            cand = upper.copy()
            cand[t] = np.minimum(lower[t] + tol, upper[t])
            if _certified(layout, cand, False):
                yield lower.copy(), cand
                return
            attempts -= 1
            threshold /= 4.0
        yield None


def _interval(
    layout: Layout, lower: np.ndarray, upper: np.ndarray, tol: float, max_iterations: int
) -> tuple[np.ndarray, np.ndarray, int, bool]:
    """Interval iteration: Jacobi sweeps from both bounds until they are ``2 * tol`` apart or
    the upper bound is an exact floating-point fixpoint (returned as ``stalled``)."""
    t = layout.todo
    below, above = Iterator(layout), Iterator(layout)
    iterations = 0
    while iterations < max_iterations and float((upper[t] - lower[t]).max()) > 2.0 * tol:
        lower = below.jacobi(lower, monotone=True)
        new_upper = np.minimum(above.jacobi(upper), upper)
        iterations += 1
        if np.array_equal(new_upper, upper):
            return lower, upper, iterations, True
        upper = new_upper
    return lower, upper, iterations, False


def transfer_values(old: ProductMDP, values: np.ndarray, new: ProductMDP) -> np.ndarray:
    """Carry a value vector of ``old`` over to ``new`` by (s, q) -- a warm start after the
    counts changed. Product states new to ``new`` get 0.5 (the soundness checks of
    ``safety_values`` decide whether the guess is used at all).

    Examples
    --------
    >>> from ltlshield.automata.translate import translate
    >>> from ltlshield.mdp.generate import edge_pit_mdp
    >>> from ltlshield.product import build_product
    >>> mdp = edge_pit_mdp()
    >>> product = build_product(translate("G !pit"), mdp)
    >>> v = safety_values(product, None).V
    >>> transfer_values(product, v, product).tolist() == v.tolist()
    True
    """
    idx = old.index_of(new.s_of, new.q_of)
    out = np.full(new.n_states, 0.5)
    hit = idx >= 0
    out[hit] = np.asarray(values, dtype=np.float64)[idx[hit]]
    return out
