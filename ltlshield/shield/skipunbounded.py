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

- e = 0 on W_fixed, the W states that stay in the new region W' (value 1 in both models).
  Only a W state whose W-keeping row gains a successor outside W can make W lose states
  (skipbound's ``_region_leavers``); those and the W states that reach them inside W are left
  out of W_fixed and treated as any other state below (the inequality holds everywhere). Any
  other W state keeps a strategy that stays in W under P' (W-keeping rows that gained no
  outside successor, over states that are not leavers), so it stays in W'.
- e = 0 off the *cone* C: the states of changed rows with c > 0 or a grown support and the W
  states outside W_fixed (seeds), and every state with a path to a seed through states
  outside W_fixed in the old product (a W_fixed seed is not expanded: its value is 1 either
  way). A state off C outside W_fixed has its successors off C or in W_fixed under P' (a grown
  row is a seed), and its rows are unchanged (or identical): the same
  Bellman equations on a set every policy leaves almost surely (outside W a finite MDP has no
  end component that avoids violations: it would be almost-surely safe, hence in W), whose
  solution is unique. So V'* = V* there, and Q'* = Q* on rows whose successors are all off C.
- On C \\ W_fixed, any β with β >= e and β <= 1 gives β' = min(1, T(β)) >= e (T is monotone and
  e <= T(e)). Starting from β = 1 every sweep is a sound bound, decreasing towards the fixed
  point, so the test may stop after any sweep (β stays 1 on a set the process need not leave,
  such as W states that may leave W: sound, only weak).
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
quarter of a large product, the almost-sure rule and a support changed), and
when some decision is too close to its boundary for the bound after ``MAX_SWEEPS`` sweeps.

**The exact check** (``incremental_fixed``) is the incremental unbounded solve itself
(solve/incremental.py, certified values) on the state's model with the new rows: it skips
when every recomputed decision is the state's and certain within the new error +
``UNBOUNDED_TOL`` (rows fixed by graph analysis within rounding), the others certain by
``is_tolerance_safe``. ``OnlineSkipper`` (absorbing, the default) uses it instead of the
bound, which never decides on grids (long detours keep β near 1), and absorbs the new values
(shield/absorb.py); the bound stays for ``OnlineSkipper(absorb=False)``. When decisions do
change there, the solve's values are a re-synthesis's: with ``check_rows(finish=True)``
they are absorbed anyway when every new decision is certain within the new error +
``UNBOUNDED_TOL`` (``finishable``), and the table is built from them (``retabled``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ltlshield.mdp.csr import entries_of_rows
from ltlshield.product import ProductMDP
from ltlshield.shield.absorb import (
    Applied,
    Buffers,
    Held,
    absorb,
    absorb_deferred,
    apply_rows,
    release,
    retable,
    settle,
    spare_of,
)
from ltlshield.shield.online_arrays import Estimated, made
from ltlshield.shield.replaced import replaced
from ltlshield.shield.rule import Rule
from ltlshield.shield.skipbound import (
    BOUND_MISSES,
    BOUND_RETRY,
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
    _region_leavers,
    _same_decisions,
    is_rounding_safe,
    rounding,
)
from ltlshield.shield.skipfused import (
    Workspace,
    copied,
    fusable,
    fused_skip,
    is_built,
    model_of,
    plain,
)
from ltlshield.solve.native import online
from ltlshield.solve.qualitative import affected_depth

if TYPE_CHECKING:
    from ltlshield.shield.runtime import ShieldTable
    from ltlshield.shield.synthesis import SolverState, Synthesizer
    from ltlshield.solve.incremental import ConeValues

__all__ = [
    "CHECK_EVERY",
    "FINISHABLE",
    "MAX_SWEEPS",
    "RESTING",
    "UNBOUNDED_TOL",
    "OnlineSkipper",
    "finishable",
    "incremental_fixed",
    "is_tolerance_safe",
    "unbounded_fixed",
]

UNBOUNDED_TOL = 1e-10  # |V - V*| of a converged full unbounded solve (safety_values' tol)
MAX_SWEEPS = 64
CHECK_EVERY = 8
RESTING = 8  # OnlineSkipper: after this many unbounded tests without a skip, every 8th only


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
    graph = reverse() if callable(reverse) else reverse
    n, n_a = product.n_states, product.n_actions
    fixed_w = region  # W states whose value stays 1
    if rows.support_grows.any():
        if rule.kind == "almost-sure":
            return _give_up("a support changed (almost-sure rule)")
        leavers = _region_leavers(product, region, rows)
        if leavers.any():  # they, and the W states reaching them inside W, may leave W
            fixed_w = region & ~(affected_depth(graph, n_a, leavers, region) >= 0)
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
    seeds = np.zeros(n, dtype=bool)
    seeds[rows.prow[seed_rows] // n_a] = True
    seeds |= region & ~fixed_w
    reached = affected_depth(graph, n_a, seeds & ~fixed_w, ~fixed_w) >= 0
    cone = np.flatnonzero(reached | seeds)
    if cone.size > max(MAX_CONE_SHARE * n, MIN_CONE):
        return Check(False, float("inf"), int(cone.size), "the cone is most of the product")
    return _iterate(product, Q, region, fixed_w, rule, rows, cost, cone, error)


def _iterate(
    product: ProductMDP,
    Q: np.ndarray,
    region: np.ndarray,
    fixed_w: np.ndarray,
    rule: Rule,
    rows: object,
    cost: np.ndarray,
    cone: np.ndarray,
    error: float,
) -> Check:
    """β from 1 down on the cone's states outside ``fixed_w`` (the W states that keep value
    1; every sweep a sound bound), the decisions checked every CHECK_EVERY sweeps with
    bQ = c + P'β."""
    n_a = product.n_actions
    r_all, col, prob, where = _local_rows(product, rows, cone)  # type: ignore[arg-type]
    at = _find(cone, col)
    inner = ~fixed_w[cone]  # β lives on the cone's states whose value may move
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


def _widths(
    product: ProductMDP,
    states: np.ndarray,
    region: np.ndarray,
    positive: np.ndarray | None,
    error: float,
    loose: np.ndarray | None = None,
) -> np.ndarray:
    """(|states| x n_actions): how far a full solve's Q of these states' rows may be from
    values of error ``error``: error + ``UNBOUNDED_TOL``, or rounding only for a row whose
    successors all lie in W or outside the positive region (values 1 and 0 in every solve,
    fixed by graph analysis), as ``is_tolerance_safe`` has it. ``loose``: those rows' flags
    when the cone solve gave them (``ConeValues.loose``: a successor in positive \\ W)."""
    n_a = product.n_actions
    if loose is not None and positive is not None:
        return np.where(loose, error + UNBOUNDED_TOL + EPS, EPS)
    rows = (states[:, None] * n_a + np.arange(n_a)).ravel()
    width = np.full(rows.size, error + UNBOUNDED_TOL + EPS)
    kernel = online()
    if positive is not None and kernel is not None and product.row_ptr.dtype == np.int64:
        uncertain = np.empty(rows.size, dtype=bool)  # a successor in positive \ W:
        kernel.row_leaves(product.row_ptr, product.succ, ~positive | region, rows, uncertain,
                          np.empty(rows.size, dtype=bool))  # fmt: skip
        width[~uncertain] = EPS
    elif positive is not None:
        pos, length = entries_of_rows(product.row_ptr, rows)
        loose = positive[product.succ[pos]] & ~region[product.succ[pos]]
        uncertain = np.zeros(rows.size, dtype=bool)
        uncertain[np.repeat(np.arange(rows.size), length)[loose]] = True
        width[~uncertain] = EPS
    return width.reshape(-1, n_a)


def is_tolerance_safe(
    product: ProductMDP,
    Q: np.ndarray,
    rule: Rule,
    region: np.ndarray,
    error: float,
    reverse: tuple[np.ndarray, np.ndarray] | None = None,
    positive: np.ndarray | None = None,
) -> bool:
    """Every decision of the solve stays the same when each Q moves by ``error`` (the stored
    values' error) + ``UNBOUNDED_TOL`` (a full solve's): off the cone a re-solve cannot flip
    a decision. A row whose successors all lie in W or outside the positive region (values
    1 and 0 in every solve, fixed by graph analysis) moves by rounding only. ``positive``:
    the positive region if the caller keeps it (``SolverState.positive``), else computed."""
    from ltlshield.solve.qualitative import positive_region

    n, n_a = product.n_states, product.n_actions
    cone = np.arange(n, dtype=np.int64)
    q = np.asarray(Q, dtype=np.float64).reshape(n, n_a)
    if positive is None:
        positive = np.asarray(positive_region(product, region, reverse), dtype=bool)
    loose = positive & ~region  # values only a solver's iteration fixes
    rows = np.repeat(np.arange(n * n_a), np.diff(product.row_ptr))
    uncertain = np.zeros(n * n_a, dtype=bool)
    uncertain[rows[loose[product.succ]]] = True
    width = np.where(uncertain, error + UNBOUNDED_TOL + EPS, EPS).reshape(n, n_a)
    return not _same_decisions(product, q, q, width, cone, rule, region)


class OnlineSkipper(Skipper):
    """skipbound's ``Skipper`` as ``OnlineShield`` asks it: it also answers unbounded rules,
    and (``absorb``, the default) commits every skip it can into the synthesizer's state
    (shield/absorb.py), so later tests compare only rows new since then.

    Finite horizons: the exact check's Q'_H on the cone is absorbed. Unbounded rules: with
    ``absorb`` the test is ``incremental_fixed`` (the incremental unbounded solve on the
    affected states, its decisions certain within its error + ``UNBOUNDED_TOL``), absorbed
    when no decision changes; without, the fixed-point bound ``unbounded_fixed``. After
    ``RESTING`` unbounded tests in a row that did not skip it runs only every
    ``RESTING``-th (counted in triggers, so runs stay reproducible): where decisions keep
    changing the test would only add its cost. ``defer`` (the default): absorptions leave
    the table arrays and the reachable set to ``settle`` (shield/absorb.py), which the
    caller runs before the next re-synthesis.

    ``check_rows(finish=True)`` (with ``absorb`` and ``defer``): an exact check (finite
    horizons: Q'_H on the cone; unbounded: the incremental solve) that failed only because
    decisions change, each new one certain within what a full solve may differ by
    (``finishable``), is absorbed too, and ``retabled`` builds the new table from it
    (shield/absorb.py ``retable``, ``Synthesizer.retabled``) instead of a re-synthesis."""

    def __init__(self, absorb: bool = True, defer: bool = True) -> None:
        super().__init__()
        self.absorb = absorb
        self.defer = defer  # absorb_deferred: table arrays and reachable set at settle()
        self._held: Held | None = None
        self._held_for: SolverState | None = None  # the state the held work belongs to
        self._unbounded_misses = 0  # consecutive unbounded tests that did not skip
        self._finishing = False  # check_rows(finish=True) under way
        self._unbounded_calls = 0
        self._work = Workspace()  # (fused tests' work arrays, kept)
        self._built: SolverState | None = None  # the state the last fused test built
        # (the state a failed test's absorption installed, its recomputed states): retabled
        # decides only there when that absorption is still the last (absorb.retable)
        self._failed: tuple[SolverState | None, np.ndarray] | None = None
        # (buffers a replaced absorbed state's model lay in, nothing reads them any more:
        # the next unbounded test's copy of the model goes there, absorb.spare_of)
        self._spare: Buffers | None = None

    def check_rows(
        self,
        synth: Synthesizer,
        new: NewRows | Estimated,
        at: tuple[int, int] | None = None,
        values: bool = False,
        finish: bool = False,
    ) -> Check:
        """``Skipper.check_rows``, and a fixed finite-horizon check absorbed (``absorb``).
        ``finish``: an exact check that failed only because decisions change, each new one
        certain within rounding (``finishable``), is absorbed too (``Check.absorbed``, not
        ``fixed``): ``retabled`` then gives the new table without a re-synthesis."""
        self._finishing = finish and self.defer  # (read by _unbounded_test)
        fused = self._fused(synth, new)
        if fused is not None:
            return fused
        new = made(new)  # (a fused test's estimates not made yet: online_arrays.Estimated)
        self._plain(synth)  # (the stages read plain CSR arrays: a fused skip's state built)
        check = super().check_rows(synth, new, at, values=values or self.absorb)
        state = synth.state
        if not (self.absorb and not check.absorbed and check.q is not None):
            return check
        if state is None or check.states is None or check.rows is None:
            return check
        if synth.rule.horizon is None:
            return check
        if not check.fixed and not (finish and self.defer and finishable(state, synth.rule, check)):
            return check
        # the test decided: the arrays of the state the last absorption installed (nothing
        # else holds them) are rewritten in place
        held = self._held if self._held_for is state and self.defer else None
        applied = apply_rows(state, new, check.rows, None if held is None else held.buffers)
        if applied is None:
            return check
        self._install(synth, state, applied, check.states, check.q)
        self._failed = None if check.fixed else (synth.state, check.states)
        return replace(check, absorbed=True)

    def _fused(self, synth: Synthesizer, new: NewRows | Estimated) -> Check | None:
        """``check_rows`` by one compiled call (shield/skipfused.py) when the test is
        finite-horizon and exact: in place on the state the last absorption installed, else
        (a synthesis's state) on copies of its arrays; None: not taken, or it must go through
        the stages (nothing was written). Small products take it too: skipbound's probe of
        the unsafe state (the stages' early answer when a decision changes there) costs a
        fused test's time several times over on a test that skips."""
        state, rule = synth.state, synth.rule
        kernel = online()
        if kernel is None or not (self.absorb and self.defer) or rule.robust:
            return None
        if rule.horizon is None or rule.horizon < 1 or synth.parts.monitor is not None:
            return None
        product = None if state is None else model_of(state)  # (not built: skipfused.Pending)
        if state is None or product is None:
            return None
        if state.horizon != rule.horizon or state.robust or not new.rows.size:
            return None
        if int(new.rows[-1]) >= product.mdp.n_states * product.n_actions:
            return None
        source, held = state, self._held
        if not fusable(state, held, self._held_for, self._built):
            if state is self._held_for:  # (held, but not as fused_skip needs it)
                return None
            new = made(new)  # (copied sizes its room by the estimates)
            start = copied(state, new)  # the first absorption from a synthesis's state
            if start is None:
                return None
            source, held = start
        assert held is not None
        if self._product is not product:
            self._product, self._reverse, self._safe = product, state.reverse, []
        calls = self._calls + 1
        bound_first = self._misses < BOUND_MISSES or calls % BOUND_RETRY == 0

        def ask() -> bool:
            if not self._safe:
                built = state.product  # (its CSR: the almost-sure rule reads the rows)
                assert built is not None
                self._safe.append(is_rounding_safe(built, state.Q, rule, state.almost_sure))
            return self._safe[0]

        def finish(check: Check) -> bool:  # (check_rows(finish=True): absorbed all the same)
            built = product if rule.kind != "almost-sure" else state.product  # (its rows read)
            return self._finishing and finishable(state, rule, check, product=built)

        known = self._safe[0] if self._safe else None
        done = fused_skip(kernel, source, held, rule, new, self._work, known, ask,
                          bound_first, finish)  # fmt: skip
        if done is None:
            return None
        check, absorbed, held = done
        self._calls = calls
        if bound_first and check.cone:
            self._misses = self._misses + 1 if check.exact else 0
        if absorbed is not None:
            self._held, self._held_for = held, absorbed
            self._built = absorbed  # (built from the held buffers: fusable trusts it)
            self._moved(absorbed, synth, state.error)
            if not check.fixed and check.states is not None:  # (retabled decides on its cone)
                self._failed = (absorbed, check.states)
        return check

    def _plain(self, synth: Synthesizer) -> None:
        """Before the stages, ``settle`` or ``retable`` (they read plain CSR arrays and
        rewrite the held buffers in place): a fused skip's state built and its held work
        moved to the buffers it was built into (shield/skipfused.py: ``plain``)."""
        state, held = synth.state, self._held
        if state is None or held is None or held.ends is None or state is not self._held_for:
            return
        state, self._held = plain(state, held)
        assert state.product is not None
        self._product, self._reverse = state.product, state.reverse  # (the same model: _safe kept)

    def _install(
        self,
        synth: Synthesizer,
        state: SolverState,
        applied: Applied,
        states: np.ndarray,
        q: np.ndarray,
        **unbounded: Any,
    ) -> None:
        """Absorb (``defer``: ``absorb_deferred``, continuing the held work when ``state``
        is the one the last absorption installed) and install the new state."""
        if not self.defer:
            self._moved(absorb(state, applied, states, q, **unbounded), synth, state.error)
            return
        held = self._held if self._held_for is state else None
        out, self._held = absorb_deferred(state, applied, states, q, held, **unbounded)
        self._held_for = out
        self._moved(out, synth, state.error)

    def retabled(self, synth: Synthesizer) -> tuple[ShieldTable, np.ndarray] | None:
        """After a ``check_rows(finish=True)`` that absorbed a failed check: the new table
        from the absorbed state (``absorb.retable``: the decision recomputed where values
        moved, table arrays, reachable set; ``Synthesizer.retabled``: the table), installed
        as ``synth.state``, and the product states whose decision and table rows were
        recomputed; None (nothing changed) when the held work does not allow it."""
        self._plain(synth)
        state = synth.state
        if state is None or self._held is None or state is not self._held_for:
            return None
        failed, self._failed = self._failed, None
        cone = failed[1] if failed is not None and failed[0] is state else None
        done = retable(state, self._held, synth.rule, cone)
        if done is None:
            return None
        self._held = self._held_for = self._work.frame = None  # (no buffers kept alive)
        release(done[0])  # (the held work consumed: its buffers are appended to from now on)
        table = synth.retabled(done[0], int(done[1].size))
        assert synth.state is not None
        self._moved(synth.state, synth, state.error)
        return table, done[1]

    def settled(self, synth: Synthesizer) -> SolverState | None:
        """``synth.state`` with the table arrays and the reachable set that deferred
        absorptions left to do (shield/absorb.py: ``settle``); the state itself when none.
        The state returned shares the V and Q that later absorptions write in place
        (``absorb.Held.owned``) until ``settle`` installs it."""
        self._plain(synth)
        state = synth.state
        if state is None or self._held is None or state is not self._held_for:
            return state
        return settle(state, self._held)

    def settle(self, synth: Synthesizer) -> None:
        """Install ``settled(synth)``: before a re-synthesis (``OnlineShield`` does), whose
        incremental path reuses the table arrays and the reachable set."""
        state = self.settled(synth)
        if self._held is not None and self._held_for is synth.state:
            release(state)  # (the held work consumed: its buffers are appended to from now on)
        self._held = self._held_for = self._work.frame = None  # (no buffers kept alive)
        if state is not synth.state:
            synth.state = state

    def _moved(self, state: SolverState, synth: Synthesizer, error: float) -> None:
        """Install an absorbed state; the cached rounding / tolerance answer carries over
        when it was "safe" and the error did not grow (the cone's decisions were certain
        within a wider margin, the others' values did not move)."""
        safe = self._safe[:1] if self._safe == [True] and state.error <= error else []
        synth.state = state
        product = model_of(state)  # (a fused skip's state is not built here)
        assert product is not None
        reverse = state.reverse if is_built(state) else None  # (Skipper.reverse: after _plain)
        self._product, self._reverse, self._safe = product, reverse, safe

    def _unbounded(self, synth: Synthesizer, new: NewRows) -> Check:
        self._unbounded_calls += 1
        if self._unbounded_misses >= RESTING and self._unbounded_calls % RESTING:
            return _give_up(f"resting: the last {RESTING}+ unbounded tests did not skip")
        check = self._unbounded_test(synth, new)
        done = check.fixed or check.absorbed  # (absorbed: a re-synthesis finished)
        self._unbounded_misses = 0 if done else self._unbounded_misses + 1
        return check

    def _tolerance_safe(self, synth: Synthesizer) -> Callable[[], bool]:
        state = synth.state
        assert state is not None and state.product is not None
        product = state.product

        def safe() -> bool:
            if not self._safe:
                self._safe.append(
                    is_tolerance_safe(
                        product, state.Q, synth.rule, state.almost_sure, state.error,
                        self.reverse(), state.positive,
                    )
                )  # fmt: skip
            return self._safe[0]

        return safe

    def _unbounded_test(self, synth: Synthesizer, new: NewRows) -> Check:
        state = synth.state
        assert state is not None and state.product is not None
        product = state.product
        safe = self._tolerance_safe(synth)
        if not self.absorb:
            return unbounded_fixed(
                product, state.V, state.Q, state.almost_sure, synth.rule, new, self.reverse,
                state.error, safe,
            )  # fmt: skip
        if not new.rows.size:
            return Check(True, 0.0, 0)
        rows = _changed_product_rows(product, state.V, new)
        if isinstance(rows, str):
            return _give_up(rows)
        applied = apply_rows(state, new, rows, spare=self._spare)
        if applied is None:
            return _give_up("a changed row lost a successor")
        held = self._held if self._held_for is state else None
        check, solved = incremental_fixed(state, applied, synth.rule, safe)
        if solved is None or check.states is None or check.q is None:
            return check
        if not check.fixed:  # decisions change: absorbed when the new ones are certain
            width = _widths(applied.increment.update.product, check.states,
                            applied.increment.region, solved.positive, solved.error,
                            solved.loose)  # fmt: skip
            if not (self._finishing and finishable(state, synth.rule, check, width)):
                return check
        # (V: the recomputed states' best Q, 1 on W, as the solve has it: ``absorb``'s own)
        self._spare = spare_of(state, held, applied)  # (state: replaced, not read again)
        self._install(synth, state, applied, check.states, check.q, error=solved.error,
                      positive=solved.positive)  # fmt: skip
        self._failed = None if check.fixed else (synth.state, check.states)
        return replaced(check, absorbed=True)


FINISHABLE = ("a rule decision changes", "a fallback's safest actions change")


def finishable(
    state: SolverState,
    rule: Rule,
    check: Check,
    width: np.ndarray | None = None,
    product: ProductMDP | None = None,
) -> bool:
    """Whether a skip test that did not skip holds a re-synthesis's values: its exact
    check ran (``Check.q``: finite horizons Q'_H of the cone, up to rounding; unbounded
    rules the incremental solve's certified Q of the states it recomputed) and failed only
    because decisions change (``FINISHABLE``), and every new decision there is certain
    within ``width`` (default ``rounding(H)``; unbounded: ``incremental_fixed``'s widths,
    the new error + ``UNBOUNDED_TOL``): a full solve's values differ by no more, so it
    decides the same. ``product``: ``state.product`` when the caller has it (the fused
    skip's: ``skipfused.model_of``, whose rows only the almost-sure rule reads)."""
    product = state.product if product is None else product
    if not check.exact or check.reason not in FINISHABLE or product is None:
        return False
    if check.q is None or check.states is None or (width is None and rule.horizon is None):
        return False
    if width is None:
        assert rule.horizon is not None
        width = np.full_like(check.q, rounding(rule.horizon))
    q = check.q
    return not _same_decisions(product, q, q, width, check.states, rule, state.almost_sure)


def incremental_fixed(
    state: SolverState,
    applied: Applied,
    rule: Rule,
    tolerance_safe: Callable[[], bool],
) -> tuple[Check, ConeValues | None]:
    """The exact unbounded test: the incremental unbounded solve (solve/incremental.py) of
    the state's model with the new rows (``applied``), from the state's values; fixed when
    every decision of the states it recomputed is the state's, certain within the new
    values' error + ``UNBOUNDED_TOL`` (what a full solve may differ by), and every other
    decision is certain within the stored error + ``UNBOUNDED_TOL`` (``tolerance_safe``:
    their values did not move). ``Check.states``/``q``: the recomputed states and their Q."""
    from ltlshield.solve.incremental import cone_of, incremental_cone, incremental_unbounded
    from ltlshield.solve.region_update import update_positive

    if rule.robust or rule.horizon is not None:
        return _give_up("not a plain unbounded rule"), None
    if not math.isfinite(state.error) or state.error > 1e-3:
        return _give_up("the stored values are not precise enough"), None
    prev = state.product
    assert prev is not None and state.action_mask is not None
    inc = applied.increment
    up, n_a = inc.update, prev.n_actions
    if rule.kind == "almost-sure" and not np.array_equal(inc.actions, state.action_mask):
        return _give_up("an almost-sure action changed (almost-sure rule)"), None
    if not tolerance_safe():
        return _give_up("a decision is within the solvers' tolerance of its boundary"), None
    positive = None
    if state.positive is not None:
        positive = update_positive(
            up.product, up.n_old, state.positive, state.almost_sure, inc.region, up.changed,
            inc.reverse,
        )  # fmt: skip
    if up.n_old == up.product.n_states:  # (the skip test's case: no product growth)
        solved = incremental_cone(
            up.product, state.V, state.error, region=inc.region,
            previous_region=state.almost_sure, changed=up.changed, reverse=inc.reverse,
            positive=positive,
        )  # fmt: skip
    else:
        full = incremental_unbounded(
            up.product, prev, state.V, state.Q, state.error, region=inc.region,
            previous_region=state.almost_sure, known=(up.n_old, up.changed),
            reverse=inc.reverse, positive=positive,
        )  # fmt: skip
        solved = None if full is None else cone_of(full)
    if solved is None:
        return _give_up("the incremental solve does not apply (large cone or uncertified)"), None
    states, q_new = solved.states, solved.Q
    q_old = np.asarray(state.Q, dtype=np.float64).reshape(-1, n_a)[states]
    width = _widths(up.product, states, inc.region, solved.positive, solved.error, solved.loose)
    why = _same_decisions(prev, q_old, q_new, width, states, rule, state.almost_sure)
    check = Check(not why, float("nan"), int(states.size), why, exact=True, states=states, q=q_new)
    return check, solved
