"""The skip test for unbounded rules: new row estimates provably change no decision.

shield/skipbound.py bounds |Q'_H - Q_H| for a horizon H by H backups over a cone; with no
horizon there is nothing to count backups over, so this module bounds the change of the
unbounded values by a fixed point instead. Notation as in skipbound.py: P, P' the old and new
transition functions (they differ on the changed rows), V*, V'* the true unbounded safety
values, V, Q the stored ones (the last solve's) with ``|V - V*| <= ε`` (``SolverState.error``),
W the almost-sure region, e = |V'* - V*|.

**The bound.** For a non-violating product row (p, a)

    Q'*(p, a) - Q*(p, a) = Σ (P' - P)(p, a, x) V*(x) + Σ P'(p, a, x) (V'* - V*)(x),

so |Q'* - Q*| <= c(p, a) + Σ P'(p, a, x) e(x), with c = d/2 · (1 - m + ε) (capped at d/2)
where d is the L1 distance of the two rows and m the least stored V over both supports (the
true values there are >= m - ε, and exactly 1 on W); c = 0 on unchanged rows, and violating
rows have Q = 0 in both models. Hence e <= T(e) with T(β)(p) = max_a [c(p, a) + P'β](p, a).

- e = 0 on W: the test requires that W cannot lose a state (skipbound's ``_region_may_change``:
  only a W state's W-keeping row that gains a successor outside W could); W states have
  value 1 in both models.
- e = 0 off the *cone* C: the changed rows with c > 0 or a grown support (seeds), and every
  state with a path to a seed through non-W states in the old product (a W seed is not
  expanded: its value is 1 either way). A non-W state off C has its successors off C or in W
  under P' (a grown row is a seed), and its rows are unchanged (or identical): the same
  Bellman equations on a set every policy leaves almost surely (outside W a finite MDP has no
  end component that avoids violations: it would be almost-surely safe, hence in W), whose
  solution is unique. So V'* = V* there, and Q'* = Q* on rows whose successors are all off C.
- On C \\ W, any β with β >= e and β <= 1 gives β' = min(1, T(β)) >= e (T is monotone and
  e <= T(e)). Starting from β = 1 every sweep is a sound bound, decreasing towards the fixed
  point (unique: C \\ W is transient under every policy), so the test may stop after any sweep.
  It checks the decisions every ``CHECK_EVERY`` sweeps, up to ``MAX_SWEEPS``.

Then bQ = c + P'β bounds |Q'* - Q*| on the cone's rows (0 elsewhere).

**Against a full solve.** A full solve gives Q'' with |Q'' - Q'*| <= ``UNBOUNDED_TOL`` (the
unbounded solver's default tolerance, for a solve that converged), so |Q'' - Q| <= bQ + ε +
``UNBOUNDED_TOL``: every decision of the cone must be certain within that width, and every
decision off the cone within ε + ``UNBOUNDED_TOL`` (``is_tolerance_safe``, once per solve: a
re-solve could flip a decision that close to its boundary even though no value changed). The
decision comparisons are skipbound's (``_same_decisions``: max-risk, threshold, fallback
ties, the almost-sure rule with unchanged supports).

**When it gives up**: as skipbound (a changed row without data, product growth, a cone over a
quarter of a large product, W may change, the almost-sure rule and a support changed), and
when some decision is too close to its boundary for the bound after ``MAX_SWEEPS`` sweeps.
There is no exact check here (it would be the incremental unbounded solve itself).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from ltlshield.product import ProductMDP
from ltlshield.shield.rule import Rule
from ltlshield.shield.skipbound import (
    EPS,
    MAX_CONE_SHARE,
    MIN_CONE,
    Check,
    NewRows,
    Skipper,
    _changed_product_rows,
    _find,
    _give_up,
    _local_rows,
    _operator,
    _region_may_change,
    _same_decisions,
)
from ltlshield.solve.warm import affected_depth

if TYPE_CHECKING:
    from ltlshield.shield.synthesis import Synthesizer

__all__ = [
    "CHECK_EVERY",
    "MAX_SWEEPS",
    "UNBOUNDED_TOL",
    "OnlineSkipper",
    "is_tolerance_safe",
    "unbounded_fixed",
]

UNBOUNDED_TOL = 1e-10  # |V - V*| of a converged full unbounded solve (safety_values' tol)
MAX_SWEEPS = 64
CHECK_EVERY = 8


def unbounded_fixed(
    product: ProductMDP,
    V: np.ndarray,
    Q: np.ndarray,
    region: np.ndarray,
    rule: Rule,
    new: NewRows,
    reverse: tuple[np.ndarray, np.ndarray] | Callable[[], tuple[np.ndarray, np.ndarray]],
    error: float,
    tolerance_safe: Callable[[], bool] | None = None,
) -> Check:
    """Whether the rows ``new`` provably change no allowed set of the unbounded shield solved
    as ``V``, ``Q``, ``region`` (W) on ``product`` with ``rule`` (values within ``error`` of
    the true ones) that a full solve of the new model would give (module docstring).
    ``tolerance_safe()`` (optional, cached per solve) is ``is_tolerance_safe(...)``."""
    if rule.robust or rule.horizon is not None:
        return _give_up("not a plain unbounded rule")
    if not new.rows.size:
        return Check(True, 0.0, 0)
    if not np.isfinite(error) or error > 1e-3:
        return _give_up("the stored values are not precise enough")
    rows = _changed_product_rows(product, V, new)
    if isinstance(rows, str):
        return _give_up(rows)
    if rows.support_grows.any():
        if rule.kind == "almost-sure":
            return _give_up("a support changed (almost-sure rule)")
        if _region_may_change(product, region, rows):
            return _give_up("W may change (unbounded rule)")
    safe = tolerance_safe() if tolerance_safe is not None else None
    if safe is None:
        safe = is_tolerance_safe(product, Q, rule, region, error)
    if not safe:
        return _give_up("a decision is within the solvers' tolerance of its boundary")
    cost = np.minimum(rows.half_d, rows.cost + rows.half_d * error)
    grows = np.zeros(rows.prow.size, dtype=bool)
    grows[rows.e_row[rows.support_grows]] = True
    seed_rows = (cost > 0) | grows
    if not seed_rows.any():
        return Check(True, 0.0, 0)
    n, n_a = product.n_states, product.n_actions
    seeds = np.zeros(n, dtype=bool)
    seeds[rows.prow[seed_rows] // n_a] = True
    graph = reverse() if callable(reverse) else reverse
    reached = affected_depth(graph, n_a, seeds & ~region, ~region) >= 0
    cone = np.flatnonzero(reached | seeds)
    if cone.size > max(MAX_CONE_SHARE * n, MIN_CONE):
        return Check(False, float("inf"), int(cone.size), "the cone is most of the product")
    return _iterate(product, Q, region, rule, rows, cost, cone, error)


def _iterate(
    product: ProductMDP,
    Q: np.ndarray,
    region: np.ndarray,
    rule: Rule,
    rows: object,
    cost: np.ndarray,
    cone: np.ndarray,
    error: float,
) -> Check:
    """β from 1 down on the cone's non-W states (every sweep a sound bound), the decisions
    checked every CHECK_EVERY sweeps with bQ = c + P'β."""
    n_a = product.n_actions
    r_all, col, prob, where = _local_rows(product, rows, cone)  # type: ignore[arg-type]
    at = _find(cone, col)
    inner = ~region[cone]  # β lives on the non-W states of the cone
    inside = at >= 0
    inside[inside] = inner[at[inside]]
    apply = _operator(r_all[inside], at[inside], prob[inside], cone.size * n_a, cone.size)
    c_local = np.zeros(cone.size * n_a)
    on = where >= 0
    c_local[where[on]] = cost[on]
    q_old = np.asarray(Q, dtype=np.float64).reshape(-1, n_a)[cone]
    width = error + UNBOUNDED_TOL + EPS
    beta = inner.astype(np.float64)
    why = "a rule decision is within the bound"
    bound = 1.0
    for sweep in range(1, MAX_SWEEPS + 1):
        nxt = np.minimum(1.0, (c_local + apply(beta)).reshape(-1, n_a).max(axis=1)) * inner
        still = bool(np.abs(nxt - beta).max(initial=0.0) > EPS)
        beta = nxt
        if sweep % CHECK_EVERY and still and sweep < MAX_SWEEPS:
            continue
        bq = np.minimum(1.0, c_local + apply(beta)).reshape(-1, n_a)
        bound = float(bq.max(initial=0.0))
        why = _same_decisions(product, q_old, q_old, bq + width, cone, rule, region)
        if not why or not still:
            break
    return Check(not why, bound, int(cone.size), why)


def is_tolerance_safe(
    product: ProductMDP,
    Q: np.ndarray,
    rule: Rule,
    region: np.ndarray,
    error: float,
    reverse: tuple[np.ndarray, np.ndarray] | None = None,
) -> bool:
    """Every decision of the solve stays the same when each Q moves by ``error`` (the stored
    values' error) + ``UNBOUNDED_TOL`` (a full solve's): off the cone a re-solve cannot flip
    a decision. A row whose successors all lie in W or outside the positive region (values
    1 and 0 in every solve, fixed by graph analysis) moves by rounding only."""
    from ltlshield.solve.qualitative import positive_region

    n, n_a = product.n_states, product.n_actions
    cone = np.arange(n, dtype=np.int64)
    q = np.asarray(Q, dtype=np.float64).reshape(n, n_a)
    positive = np.asarray(positive_region(product, region, reverse), dtype=bool)
    loose = positive & ~region  # values only a solver's iteration fixes
    rows = np.repeat(np.arange(n * n_a), np.diff(product.row_ptr))
    uncertain = np.zeros(n * n_a, dtype=bool)
    uncertain[rows[loose[product.succ]]] = True
    width = np.where(uncertain, error + UNBOUNDED_TOL + EPS, EPS).reshape(n, n_a)
    return not _same_decisions(product, q, q, width, cone, rule, region)


class OnlineSkipper(Skipper):
    """skipbound's ``Skipper`` that also answers unbounded rules (``unbounded_fixed``, the
    tolerance check cached per solve): what ``OnlineShield`` asks."""

    def _unbounded(self, synth: Synthesizer, new: NewRows) -> Check:
        state = synth.state
        assert state is not None and state.product is not None
        product = state.product

        def safe() -> bool:
            if not self._safe:
                self._safe.append(
                    is_tolerance_safe(
                        product, state.Q, synth.rule, state.almost_sure, state.error,
                        self.reverse(),
                    )
                )  # fmt: skip
            return self._safe[0]

        return unbounded_fixed(
            product, state.V, state.Q, state.almost_sure, synth.rule, new, self.reverse,
            state.error, safe,
        )  # fmt: skip
