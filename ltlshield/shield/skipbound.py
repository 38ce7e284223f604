"""A cheap, sound test that new row estimates cannot change any decision of a finite-horizon shield.

Before an online shield pays for a re-synthesis, ``decisions_fixed`` bounds how far the new
estimates of k MDP rows can move Q_H of every product state and compares the bound with the
*decision margin* of each action (its distance from the boundary that decides "allowed"). When
no decision can flip, a full solve would give the same allowed sets, and the re-synthesis is
skipped.

**The bound.** Let P and P' be the old and new transition functions (they differ only on the
changed rows), V_k, V'_k the horizon-k values and e_k(p) = |V'_k(p) - V_k(p)|. For a row (p, a)

    Q'_k - Q_k = Σ (P' - P)(p, a, x) y(x)  +  Σ P'(p, a, x) (V'_{k-1} - V_{k-1})(x),

with y = V_{k-1} on the old successors and V'_{k-1} on successors only P' has (all in [0, 1]).
The first sum is 0 for unchanged rows; for a changed row it is at most d/2 · (1 - m) where d is
the L1 distance between the two distributions and m the least old V_H over both supports: a
mass-preserving change of total d/2 moves values that lie in [m, 1], because V_{k-1} >= V_H
(safety values do not grow with the horizon) and the successors only the new row has are
bounded below by V_H too (they must be states of the old product, see below; otherwise the test
gives up). Hence e_k(p) <= β_k(p) with β_0 = 0 (V_0, "some action does not violate", reads only
``known`` and the automaton, which do not change) and

    β_k(p) = max_a [ c(p, a) + Σ P'(p, a, x) β_{k-1}(x) ],   c = d/2 · (1 - m) on changed rows.

β_k is 0 outside the states within k steps (backwards) of a changed row, so H sparse backups
over that cone give the bound bQ(p, a) = c(p, a) + P' β_{H-1} of every |Q'_H - Q_H|.

**The decisions** (``Rule.admits`` and ``table.decide``'s fallback, both with tolerance TIE =
``Rule.tie``: 1e-12 with a horizon, 1e-9 for unbounded rules, shield/rule.py) are certain when,
for every action of every state in the cone, the interval [Q - bQ, Q + bQ] lies on one side of
the boundary: ``Q >= 1 - δ - TIE`` (max-risk); ``Q - λ·V >= -TIE`` with V moving by at most
max_a bQ (threshold); the almost-sure rule reads only the graph (the test requires the changed
rows' supports to stay the same); in a fallback state (no action meets the rule) every pairwise
comparison ``Q_a >= Q_b - TIE`` of the safest-actions set must be certain. States outside the
cone keep their values (docs/solver.md, finite-horizon warm start), so
their decisions are the same. ``rounding(H)`` widens every interval for the floating-point
rounding of two solves.

**The exact check.** When the bound cannot decide, Q'_H is recomputed on the cone itself: the
warm start's sweeps (solve/warm.py) on the old product with the changed rows replaced, over
the forward closure of the cone within H - 1 steps. Its decisions (within ``rounding(H)``)
must be those of the table. This costs about what the bound costs and decides exactly, so a
re-synthesis is paid for only when some allowed set really changes (or the test gives up). A
``Skipper`` whose bound failed to decide ``BOUND_MISSES`` checks in a row goes to the exact
check at once, trying the bound again every ``BOUND_RETRY``-th check (on MiniGrid
LavaCrossingS9N1 the bound never decides: the cones hold states next to lava).

**Which rows seed the cone.** Only changed rows with c > 0 or a successor the old row lacks:
a changed row with c = 0 (same distribution, or every successor at value 1) moves no value by
itself, so its state's Q changes only through successors whose values change, and those lie
in the cone; its old edges are in the old product's reverse graph, so the backward search
reaches it from them. A new edge is not in that graph, hence rows that gained a successor stay
seeds. (Without absorption, after many skips most pending rows are of the first kind.)

**Absorbing.** With ``values=True`` a fixed check also returns the cone, its Q'_H (the exact
check's; computed after the bound when the bound decided) and the changed product rows;
shield/absorb.py commits them into the solver state, so the next test compares only rows
with data new since then (``OnlineSkipper`` in shield/skipunbounded.py does so). An exact
check that found decisions changing returns them too (not fixed): ``OnlineSkipper`` then
absorbs them anyway and the re-synthesis only builds the new table (shield/absorb.py,
``retable``).

**W.** The almost-sure region W can change only if a W state's W-keeping row gains a successor
outside W (checked locally). W's states have value 1 at every horizon, so a change of W moves
the floats of the states outside the cone by rounding only (one solve fixes 1.0, the other
iterates values like 1 - 2e-16): harmless when every decision of the solve is farther than
``rounding(H)`` from its boundary, which ``is_rounding_safe`` checks once per solve. Inside
the cone the exact check must not keep such states at 1: a W state whose W-keeping row gained
an outside successor, and every W state reaching one inside W within H - 1 steps, may have
V'_k < 1 for some k < H, so the exact check iterates them like any other state (iterating a
state that stays in W gives 1 up to rounding). A W state farther from every such state keeps
V'_k = 1 for k < H: its old W-keeping strategy follows old rows for those H - 1 steps.

**No drift budget.** A test that skips without reading the changed rows would bound their
drift instead: one observation moves a row of total weight n by L1 <= 2/(n+1), so rows
with accumulated bounds D_r move Q_H by at most H · max D_r / 2 (the bound above with
c <= d/2), and a trigger could be skipped when that stays below the least decision margin
on the rows' cones. Measured first (``bench_online.py --margins``, docs/shield.md "Skip
tests, sixth session"): on MiniGrid LavaCrossingS9N1 even the budget of the distances the
test actually sees (a lower bound of any such budget) is far above the least margin on
the cone in every test — the cones hold states next to lava whose Q sits within ~0.02 of
1 - δ — so no budget is kept; the exact check decides instead.

**When it gives up** (``Check.reason``): the cone holds more than ``MAX_CONE_SHARE`` (a
quarter) of a product of more than ``MIN_CONE`` states (then testing costs what
re-synthesizing does; typically many rows changed since the last synthesis, and a
re-synthesis starts afresh); a changed row had no data before or has none now (``known``
would change); a new successor is a product state the old product lacks (product growth: the
table would gain states); W may change and some decision is within rounding of its boundary;
the almost-sure rule and a support changed; the rule is robust or unbounded (no horizon to
propagate over: ``Skipper`` hands unbounded rules to shield/skipunbounded.py, a fixed-point
bound instead of H backups).
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ltlshield.automata.safety import SINK
from ltlshield.mdp.csr import distinct, entries_of_rows, row_pointer
from ltlshield.mdp.model import MDP
from ltlshield.product import ProductMDP
from ltlshield.shield.online_base import NO_MASK, NO_PROB, NO_ROWS
from ltlshield.shield.rule import Rule
from ltlshield.solve.native import online
from ltlshield.solve.qualitative import affected_depth
from ltlshield.solve.rows import SMALL, reverse_graph
from ltlshield.solve.warm import backward_closure

if TYPE_CHECKING:
    from ltlshield.shield.synthesis import Synthesizer

__all__ = [
    "EPS",
    "MAX_HORIZON",
    "Check",
    "NewRows",
    "Skipper",
    "decisions_fixed",
    "is_rounding_safe",
    "q_change_bound",
    "rounding",
    "rows_of",
]

# Above this horizon the test is not run: its H backups over the cone would cost more than a
# re-synthesis, whose solve stops once the values converge (an online shield with H = 10^8 spent
# 0.13 s per skip test on MiniGrid; H = 2^40 did not finish), and rounding(H) >= 1e-9 there.
MAX_HORIZON = 1 << 16
MAX_CONE_SHARE = 0.25  # beyond this share of the product the test costs what a solve does
MIN_CONE = 4096  # ... when the cone has more states than this (small products: always test)
# after this many consecutive checks whose bound did not decide (the exact check did), go to
# the exact check at once, trying the bound again every BOUND_RETRY-th check
BOUND_MISSES = 3
BOUND_RETRY = 8
PROBE_MAX = 4096  # the unsafe-state probe runs on products of at most this many states
EPS = 1e-13  # rounding of the stored and the would-be values (far below the rules' TIE)


@dataclass(frozen=True)
class NewRows:
    """New estimates of some MDP rows, as COO entries: ``rows`` (MDP row indices, distinct),
    and per entry ``owner`` (position in ``rows``), ``succ`` (MDP state) and ``prob``."""

    rows: np.ndarray  # int64[k]
    owner: np.ndarray  # int64[m]
    succ: np.ndarray  # int64[m]
    prob: np.ndarray  # float64[m]


@dataclass(frozen=True)
class Check:
    """The outcome: ``fixed`` (no decision can change), the largest Q bound in the cone (nan
    when only the exact check ran), the cone's size (product states), and why the test gave
    up ("" when it did not)."""

    fixed: bool
    bound: float
    cone: int
    reason: str = ""
    exact: bool = False  # the bound did not decide; Q'_H was recomputed on the cone
    # when fixed and asked for (``values=True``): the product states whose Q can change
    # (int64, sorted) and their new Q (one row each; finite horizons: Q'_H up to rounding);
    # also when the exact check ran and found decisions that differ (``exact``, not fixed:
    # the cone's Q'_H, from which OnlineSkipper can finish the re-synthesis)
    states: np.ndarray | None = None
    q: np.ndarray | None = None
    absorbed: bool = False  # committed into the solver state (shield/absorb.py)
    rows: _Rows | None = None  # the changed product rows (with ``states``)


def _unmoved(n_actions: int, rows: _Rows | None = None) -> Check:
    """A fixed check that moved no value: no cone states, no Q'_H rows (built when needed)."""
    return Check(True, 0.0, 0, states=NO_ROWS, q=np.zeros((0, n_actions)), rows=rows)


LONG_HORIZON = f"horizon above {MAX_HORIZON} (the test would cost more than a re-synthesis)"


def _give_up(reason: str) -> Check:
    return Check(False, float("inf"), 0, reason)


def decisions_fixed(
    product: ProductMDP,
    V: np.ndarray,
    Q: np.ndarray,
    region: np.ndarray,
    rule: Rule,
    new: NewRows,
    reverse: tuple[np.ndarray, np.ndarray] | Callable[[], tuple[np.ndarray, np.ndarray]],
    rounding_safe: Callable[[], bool] | bool | None = None,
    exact: bool = True,
    bound_first: bool = True,
    probe: np.ndarray | None = None,
    values: bool = False,
) -> Check:
    """Whether the rows ``new`` (replacing those rows of ``product.mdp``) provably change no
    allowed set of the shield solved as ``V``, ``Q`` (n x n_actions), ``region`` (W) on
    ``product`` with ``rule`` (module docstring). ``reverse`` is ``reverse_graph(product)`` (or
    a function giving it, called only when a cone is needed); ``rounding_safe()``
    (optional, e.g. cached per product) is ``is_rounding_safe(...)`` of this solve, asked
    only when W may change (or that answer itself, when known). When the bound cannot
    decide, ``exact`` recomputes Q'_H on the cone (the warm start's sweeps on the old
    product with the new rows) and compares the decisions themselves, within rounding.
    With the compiled kernels (solve/native.py: ``online``) everything after the changed
    rows but a probe is one ``exact_check`` call (``_exact_compiled``). ``bound_first=False`` (with
    ``exact``) goes to the exact check at once (``Check.bound`` is then nan): the bound costs
    about as much and, on some models, never decides. ``probe`` (product states, sorted; on
    products of at most ``PROBE_MAX`` states): their exact Q'_H is computed first, and a
    decision that changes there ends the test (not fixed) before the cone is built.
    ``values``: a fixed check, or one whose exact check found a decision changing, also
    gives the cone's states and their Q'_H (``Check.states``, ``Check.q``; computed when
    only the bound ran), for shield/absorb.py."""
    if rule.robust or rule.horizon is None:
        return _give_up("robust or unbounded rule")
    if rule.horizon > MAX_HORIZON:
        return _give_up(LONG_HORIZON)
    if rule.horizon == 0 or not new.rows.size:
        return _unmoved(product.n_actions) if values else Check(True, 0.0, 0)
    rows = _changed_product_rows(product, V, new)
    if isinstance(rows, str):
        return _give_up(rows)
    eps = rounding(rule.horizon)
    kernel = online()
    probes = probe is not None and probe.size > 0 and product.n_states <= PROBE_MAX
    if kernel is not None and exact and not probes:
        return _exact_compiled(kernel, product, Q, region, rule, rows, reverse, rounding_safe,
                               values, bound_first)  # fmt: skip
    fixed_w = region  # W states the exact check may keep at value 1
    if rows.support_grows.any():
        if rule.kind == "almost-sure":
            return _give_up("a support changed (almost-sure rule)")
        leavers = _region_leavers(product, region, rows)
        if leavers.any():
            safe = rounding_safe() if callable(rounding_safe) else rounding_safe
            if safe is None:
                safe = is_rounding_safe(product, Q, rule, region)
            if not safe:
                return _give_up("W may change and a decision is within rounding of its boundary")
            graph = reverse() if callable(reverse) else reverse
            # they and the W states reaching them inside W within H - 1 steps may have
            # V'_k < 1 for some k < H: iterated, not fixed
            near = affected_depth(graph, product.n_actions, leavers, region, rule.horizon - 1)
            fixed_w = region & ~(near >= 0)
    if not np.any(rows.cost > 0):  # no value moves
        if not values:
            return Check(True, 0.0, 0)
        return _unmoved(product.n_actions, rows)
    if probe is not None and probe.size and exact and product.n_states <= PROBE_MAX:
        # the exact Q'_H of the unsafe state first (its forward closure only): a decision
        # that changes there decides the test at a fraction of the cone's cost
        q_probe = _recomputed(product, rows, rule.horizon, probe, fixed_w)
        q_here = np.asarray(Q, dtype=np.float64).reshape(-1, product.n_actions)[probe]
        why = _same_decisions(
            product, q_here, q_probe, np.full_like(q_probe, eps), probe, rule, region
        )
        if why:
            return Check(False, float("nan"), 0, why + " (at the unsafe state)", exact=True)
    cone = _cone(product, rows, rule.horizon, reverse() if callable(reverse) else reverse)
    if cone.size > max(MAX_CONE_SHARE * product.n_states, MIN_CONE):  # costs a re-synthesis
        return Check(False, float("inf"), int(cone.size), "the cone is most of the product")
    q_old = np.asarray(Q, dtype=np.float64).reshape(-1, product.n_actions)[cone]
    bound = float("nan")
    if bound_first or not exact:
        bq = _bound(product, rows, rule.horizon, cone)
        bound = float(bq.max(initial=0.0))
        why = _same_decisions(product, q_old, q_old, bq + eps, cone, rule, region)
        if not why:
            if not values:
                return Check(True, bound, int(cone.size))
            q_fixed = _recomputed(product, rows, rule.horizon, cone, fixed_w)
            return Check(True, bound, int(cone.size), states=cone, q=q_fixed, rows=rows)
        if not exact:
            return Check(False, bound, int(cone.size), why)
    q_new = _recomputed(product, rows, rule.horizon, cone, fixed_w)  # the exact check
    width = np.full_like(q_new, eps)
    why = _same_decisions(product, q_old, q_new, width, cone, rule, region)
    if not values:
        return Check(not why, bound, int(cone.size), why, exact=True)
    return Check(not why, bound, int(cone.size), why, exact=True, states=cone, q=q_new, rows=rows)


def _exact_compiled(
    kernel: Any,
    product: ProductMDP,
    Q: np.ndarray,
    region: np.ndarray,
    rule: Rule,
    rows: _Rows,
    reverse: tuple[np.ndarray, np.ndarray] | Callable[[], tuple[np.ndarray, np.ndarray]],
    rounding_safe: Callable[[], bool] | bool | None,
    values: bool,
    bound_first: bool = False,
) -> Check:
    """``decisions_fixed`` after the changed rows (with the exact check, no probe) by one
    ``exact_check`` call: W's leavers and the states near them, the cone, with
    ``bound_first`` the bound and its decisions (``_bound``'s sums in its order), Q'_H
    (also when the bound decided: it is absorbed) and its decisions; the numpy stages'
    outcome, Q'_H up to rounding. Called once more with ``rounding_safe``'s answer when W
    may change."""
    assert rule.horizon is not None
    n, n_a = product.n_states, product.n_actions
    graph = reverse() if callable(reverse) else reverse
    max_cone = int(max(MAX_CONE_SHARE * n, MIN_CONE))  # (cone sizes are whole: same test)
    cone, q = np.empty(n, dtype=np.int64), np.empty(min(n, max_cone) * n_a)
    kind = _KINDS[rule.kind]
    threshold = 1.0 - rule.delta - rule.tie if kind == 0 and rule.delta is not None else 0.0
    lam = float(rule.lam) if kind == 1 and rule.lam is not None else 0.0
    inputs = (
        product.row_ptr, product.succ, product.prob, product.next_q, region,
        np.ascontiguousarray(Q, dtype=np.float64).reshape(-1), rows.prow, rows.cost,
        rows.e_row, rows.e_succ, rows.support_grows, rows.changed, rows.new_ptr, rows.new_col,
        rows.new_prob, graph[0], graph[1],
    )  # fmt: skip
    safe = -1 if rounding_safe is None or callable(rounding_safe) else int(rounding_safe)
    while True:
        params = (n_a, rule.horizon, kind, threshold, lam, rule.tie, rounding(rule.horizon), safe,
                  SINK, max_cone, bound_first)  # fmt: skip
        status, size, code, by_bound, bound = kernel.exact_check(inputs, (cone, q), params)
        if status != _ASK_SAFE:
            break
        answer = rounding_safe() if callable(rounding_safe) else rounding_safe
        safe = int(is_rounding_safe(product, Q, rule, region) if answer is None else answer)
    if status in _GIVE_UP:
        return _give_up(_GIVE_UP[status])
    if status == _NO_MOVE:
        if not values:
            return Check(True, 0.0, 0)
        return _unmoved(n_a, rows)
    if status == _LARGE_CONE:
        return Check(False, float("inf"), size, "the cone is most of the product")
    bound = bound if bound_first else float("nan")
    why, exact = ("", False) if by_bound else (_REASONS[code], True)
    if not values:
        return Check(not why, bound, size, why, exact=exact)
    q_new = q[: size * n_a].reshape(size, n_a)  # (also when decisions change: Check.q)
    return Check(not why, bound, size, why, exact=exact, states=cone[:size], q=q_new, rows=rows)


# exact_check's statuses other than 0 (checked)
_GIVE_UP = {
    10: "a support changed (almost-sure rule)",
    12: "W may change and a decision is within rounding of its boundary",
}
_ASK_SAFE, _NO_MOVE, _LARGE_CONE = 11, 13, 14


def rounding(horizon: int) -> float:
    """How far the floats of two solves of the same horizon-H values may differ: each sweep
    rounds a sum of probability-weighted values (relative error a few 1e-16) and W's states
    are fixed at 1.0 by one solve and iterated by the other (values like 1 - 2e-16); 1.6e-14
    per step is ample, and stays below half the rules' TIE (1e-12) up to H = 30."""
    return EPS + 1.6e-14 * horizon


def is_rounding_safe(product: ProductMDP, Q: np.ndarray, rule: Rule, region: np.ndarray) -> bool:
    """Every decision of the solve (all product states) stays the same when each Q moves by
    ``rounding(H)``: then a change of W (which moves values only by rounding outside the
    changed rows' cone, since W's states have value 1 anyway) cannot flip a decision there."""
    if rule.horizon is None:
        return False
    cone = np.arange(product.n_states, dtype=np.int64)
    q = np.asarray(Q, dtype=np.float64).reshape(product.n_states, product.n_actions)
    width = np.full_like(q, rounding(rule.horizon))
    return not _same_decisions(product, q, q, width, cone, rule, region)


def q_change_bound(
    product: ProductMDP,
    V: np.ndarray,
    horizon: int,
    new: NewRows,
    reverse: tuple[np.ndarray, np.ndarray],
) -> tuple[np.ndarray, np.ndarray] | str:
    """(bQ, cone): ``|Q'_H - Q_H| <= bQ`` on the rows of the cone's states (|cone| x
    n_actions), Q unchanged elsewhere; or the reason no bound is given (module docstring)."""
    rows = _changed_product_rows(product, V, new)
    if isinstance(rows, str):
        return rows
    cone = _cone(product, rows, horizon, reverse)
    return _bound(product, rows, horizon, cone), cone


def rows_of(mdp: MDP, rows: np.ndarray) -> NewRows:
    """The rows ``rows`` of ``mdp`` (e.g. a new estimate) as ``NewRows``."""
    rows = np.asarray(rows, dtype=np.int64)
    pos, length = entries_of_rows(mdp.row_ptr, rows)
    owner = np.repeat(np.arange(rows.size, dtype=np.int64), length)
    return NewRows(rows, owner, mdp.succ[pos].astype(np.int64), mdp.prob[pos])


@dataclass(frozen=True)
class _Rows:
    """The product rows of the changed MDP rows and, per (product row, successor of the
    union of both supports), the entries: row position, product successor, whether only the
    new row has it, whether the row violates at once."""

    prow: np.ndarray  # int64[r]: product rows
    owner: np.ndarray  # int64[r]: position of its MDP row in NewRows.rows
    cost: np.ndarray  # float64[r]: c = d/2 (1 - m)
    e_row: np.ndarray  # int64[e]: position in prow
    e_succ: np.ndarray  # int64[e]: product successor (restart state for violating rows)
    support_grows: np.ndarray  # bool[e]: successor only the new row has (non-violating rows)
    e_prob: np.ndarray  # float64[e]: P'(p, a, successor); 0 for violating rows
    half_d: np.ndarray  # float64[r]: d/2, half the L1 distance of the old and new rows
    # the new rows as an overlay on the product's CSR: which product rows changed, and their
    # live entries (P' > 0) by product row, ascending. The row pointer is sparse: only
    # new_ptr[r], new_ptr[r + 1] of a changed row r and new_ptr[-1] (the overlay's size) are
    # defined (the compiled changed_rows writes no other entry: no pass over all rows)
    changed: np.ndarray  # bool[n * n_actions]
    new_ptr: np.ndarray  # int64[n * n_actions + 1], defined where changed (and at its end)
    new_col: np.ndarray  # int64[k]
    new_prob: np.ndarray  # float64[k]


def _changed_product_rows(product: ProductMDP, V: np.ndarray, new: NewRows) -> _Rows | str:
    """The product rows of the changed MDP rows with c = d/2 · (1 - m) (module docstring), or
    the reason to give up. With the compiled kernels (solve/native.py: ``online``) one
    ``changed_rows`` call (the same arrays)."""
    mdp, n_a = product.mdp, product.n_actions
    n_q = max(product.automaton.n_states, 1)
    rows = np.asarray(new.rows, dtype=np.int64)
    kernel = online()
    if kernel is not None:
        return _compiled_rows(kernel, product, V, new, rows, n_q)
    has_new = np.bincount(new.owner, minlength=rows.size) > 0
    if not mdp.known[rows].all() or not has_new.all():
        return "a changed row had no data or has none now"
    # the union of the old and new supports per MDP row, with the probability change
    pos, length = entries_of_rows(mdp.row_ptr, rows)
    owner = np.concatenate([np.repeat(np.arange(rows.size), length), new.owner])
    succ = np.concatenate([mdp.succ[pos].astype(np.int64), new.succ])
    diff = np.concatenate([-mdp.prob[pos], new.prob])
    is_old = np.concatenate([np.ones(pos.size), np.zeros(new.succ.size)])
    n_s = max(mdp.n_states, int(new.succ.max(initial=0)) + 1)
    uniq, inv = np.unique(owner * n_s + succ, return_inverse=True)
    u_owner, u_succ = uniq // n_s, uniq % n_s
    u_diff = np.bincount(inv, weights=diff, minlength=uniq.size)
    u_old = np.bincount(inv, weights=is_old, minlength=uniq.size) > 0
    u_new = np.bincount(inv, weights=np.where(is_old > 0, 0.0, diff), minlength=uniq.size)
    d = np.bincount(u_owner, weights=np.abs(u_diff), minlength=rows.size)
    # product rows (p, a) of each changed MDP row (s, a): every q with (s, q) in the product
    cand = product.index_of(np.repeat(rows // n_a, n_q), np.tile(np.arange(n_q), rows.size))
    which = np.repeat(np.arange(rows.size), n_q)[cand >= 0]
    prow = cand[cand >= 0] * n_a + rows[which] % n_a
    q2 = product.next_q[prow].astype(np.int64)
    # (product row) x (union entry of its MDP row)
    starts = np.searchsorted(u_owner, np.arange(rows.size + 1))
    e_len = np.diff(starts)[which]
    e_row = np.repeat(np.arange(prow.size), e_len)
    first = np.repeat(starts[which] - (np.cumsum(e_len) - e_len), e_len)
    e_u = np.arange(int(e_len.sum())) + first
    live = q2[e_row] != SINK
    target_q = np.where(live, q2[e_row], product.automaton.initial)  # violating: a restart
    e_succ = product.index_of(u_succ[e_u], target_q)
    if (e_succ < 0).any():
        return "a new successor is not in the product (product growth)"
    low = np.ones(prow.size)
    np.minimum.at(low, e_row[live], np.asarray(V, dtype=np.float64)[e_succ[live]])
    cost = np.where(q2 == SINK, 0.0, d[which] / 2.0 * (1.0 - low))
    grows = ~u_old[e_u] & live
    half_d = np.where(q2 == SINK, 0.0, d[which] / 2.0)
    e_prob = np.where(live, u_new[e_u], 0.0)
    changed = np.zeros(product.n_states * n_a, dtype=bool)
    changed[prow] = True
    on = e_prob > 0
    at = prow[e_row[on]]
    order = np.argsort(at, kind="stable")
    new_ptr = row_pointer(at[order], product.n_states * n_a)
    return _Rows(
        prow, which, cost, e_row, e_succ, grows, e_prob, half_d, changed, new_ptr,
        e_succ[on][order], e_prob[on][order],
    )  # fmt: skip


def _compiled_rows(
    kernel: Any, product: ProductMDP, V: np.ndarray, new: NewRows, rows: np.ndarray, n_q: int
) -> _Rows | str:
    """``_changed_product_rows`` by the kernel, into arrays sized for every product row
    (rows x n_q) and union entry (their old + new entries x n_q), cut to what it wrote."""
    mdp, n_a = product.mdp, product.n_actions
    lengths = mdp.row_ptr[rows + 1] - mdp.row_ptr[rows] if rows.size else rows
    cap_p, cap_e = rows.size * n_q, (int(lengths.sum()) + new.succ.size) * n_q
    n_rows = product.n_states * n_a
    i64, f64 = np.int64, np.float64
    out = (
        np.empty(cap_p, i64), np.empty(cap_p, i64), np.empty(cap_p, f64), np.empty(cap_p, f64),
        np.empty(cap_e, i64), np.empty(cap_e, i64), np.empty(cap_e, bool), np.empty(cap_e, f64),
        np.zeros(n_rows, bool), np.empty(n_rows + 1, i64), np.empty(cap_e, i64),
        np.empty(cap_e, f64),
    )  # fmt: skip
    inputs = (
        mdp.row_ptr, mdp.succ, mdp.prob, mdp.known, rows, new.owner, new.succ, new.prob,
        product.sorted_keys, product.sorted_index, product.next_q,
        np.ascontiguousarray(V, dtype=np.float64), n_q, n_a, int(product.automaton.initial),
        _state_starts(product, n_q),
    )  # fmt: skip
    code, n_p, n_e = kernel.changed_rows(inputs, out)
    if code == 1:
        return "a changed row had no data or has none now"
    if code == 2:
        return "a new successor is not in the product (product growth)"
    p_part = [x[:n_p] for x in out[:4]]
    e_part = [x[:n_e] for x in out[4:8]]
    n_on = int(out[9][-1])
    return _Rows(
        p_part[0], p_part[1], p_part[2], e_part[0], e_part[1], e_part[2], e_part[3],
        p_part[3], out[8], out[9], out[10][:n_on], out[11][:n_on],
    )  # fmt: skip


_starts_kept: list[Any] = [None]  # (weakref to sorted_keys, n_q, n_s, starts) of the last


def _state_starts(product: ProductMDP, n_q: int) -> np.ndarray:
    """Where each MDP state's keys begin in ``product.sorted_keys`` (int64[n_s + 1]; keys
    s * n_q + q): ``changed_rows`` then finds a product state by a short scan instead of a
    binary search over every key per union entry (its cold-cache cost). Kept for the last
    key array (a product's keys are never written; the skips between two re-syntheses share
    them); the kernel compares the keys it reads, so a stale table could cost a search,
    never a wrong state."""
    keys, n_s = product.sorted_keys, product.mdp.n_states
    kept = _starts_kept[0]
    if kept is not None and kept[0]() is keys and kept[1] == n_q and kept[2] == n_s:
        return kept[3]
    per_state = np.bincount(keys // n_q, minlength=n_s)  # (keys ascend: a count per state)
    starts = np.zeros(n_s + 1, dtype=np.int64)
    np.cumsum(per_state[:n_s], out=starts[1:])  # = searchsorted(keys, arange(n_s + 1) * n_q)
    _starts_kept[0] = (weakref.ref(keys), n_q, n_s, starts)
    return starts


def _region_leavers(product: ProductMDP, region: np.ndarray, rows: _Rows) -> np.ndarray:
    """bool[n]: the W states with a W-keeping row that gains a successor outside W. W can
    change only through them (a state outside W stays out when its rows gain successors; a
    row that already left W stays so)."""
    n_a = product.n_actions
    p = rows.prow // n_a
    kernel = online()
    if kernel is not None:  # one pass over the rows (the same flags)
        leaves, enabled = np.empty(p.size, dtype=bool), np.empty(p.size, dtype=bool)
        kernel.row_leaves(product.row_ptr, product.succ, region, rows.prow, leaves, enabled)
    else:
        pos, length = entries_of_rows(product.row_ptr, rows.prow)
        owner = np.repeat(np.arange(rows.prow.size), length)
        leaves = np.zeros(rows.prow.size, dtype=bool)
        leaves[owner[~region[product.succ[pos]]]] = True
    keeps = region[p] & ~leaves & (product.next_q[rows.prow] != SINK)
    gains_out = np.zeros(rows.prow.size, dtype=bool)
    gains_out[rows.e_row[rows.support_grows & ~region[rows.e_succ]]] = True
    out = np.zeros(product.n_states, dtype=bool)
    out[p[keeps & gains_out]] = True
    return out


def _cone(
    product: ProductMDP, rows: _Rows, horizon: int, reverse: tuple[np.ndarray, np.ndarray]
) -> np.ndarray:
    """Product states within H - 1 steps backwards of a changed row (sorted): the only states
    whose Q_H can change (β_{H-1} lives within H - 2 steps, bQ one step further).

    Only changed rows with c > 0 or a successor the old row lacks seed the search: a row
    with c = 0 moves no value by itself (its Q changes only through successors whose values
    change, which lie in the cone), and when its support did not grow its edges are in the old
    product's reverse graph, so the search reaches it from those successors. A new edge is not
    in that graph: rows that gained a successor stay seeds."""
    n_a = product.n_actions
    seeds = np.zeros(product.n_states, dtype=bool)
    grows = np.zeros(rows.prow.size, dtype=bool)
    grows[rows.e_row[rows.support_grows]] = True
    seeds[rows.prow[(rows.cost > 0) | grows] // n_a] = True
    return np.flatnonzero(backward_closure(reverse, n_a, seeds, horizon - 1))


def _local_rows(
    product: ProductMDP, rows: _Rows, states: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The rows of ``states`` as COO (local row, product column, probability) with the
    changed rows' entries replaced by their new estimates; and each changed row's local row
    (-1 if its state is not among ``states``)."""
    r_all, col, prob, local_rows = _overlay_rows(product, rows, states)
    return r_all, col, prob, _find(local_rows, rows.prow)


def _overlay_rows(
    product: ProductMDP, rows: _Rows, states: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``_local_rows`` without the changed rows' positions (and the local rows' product rows):
    the old CSR rows of ``states`` where unchanged, the overlay's entries where changed."""
    n_a = product.n_actions
    local_rows = (states[:, None] * n_a + np.arange(n_a)).ravel()  # sorted: states are
    pos, length = entries_of_rows(product.row_ptr, local_rows)
    local = np.arange(local_rows.size)
    r_of = np.repeat(local, length)
    over = rows.changed[local_rows]
    keep = ~np.repeat(over, length)
    pos_new, length_new = entries_of_rows(rows.new_ptr, local_rows[over])  # (sparse pointer)
    r_all = np.concatenate([r_of[keep], np.repeat(local[over], length_new)])
    col = np.concatenate([product.succ[pos[keep]].astype(np.int64), rows.new_col[pos_new]])
    prob = np.concatenate([product.prob[pos[keep]], rows.new_prob[pos_new]])
    return r_all, col, prob, local_rows


def _operator(
    r_all: np.ndarray, col: np.ndarray, prob: np.ndarray, n_rows: int, n_cols: int
) -> Callable[[np.ndarray], np.ndarray]:
    """``x[n_cols] -> (Σ prob · x[col]) per local row``: numpy for small operators (no scipy
    import on small models), a scipy CSR matrix built once otherwise."""
    if prob.size <= SMALL:
        return lambda x: np.bincount(r_all, weights=prob * x[col], minlength=n_rows)
    from scipy.sparse import csr_matrix

    matrix = csr_matrix((prob, (r_all, col)), shape=(n_rows, n_cols))
    return lambda x: np.asarray(matrix @ x)


def _find(sorted_values: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Positions of ``x`` in ``sorted_values`` (-1 where absent), without an O(n) table."""
    if not sorted_values.size:
        return np.full(x.shape, -1, dtype=np.int64)
    pos = np.minimum(np.searchsorted(sorted_values, x), sorted_values.size - 1)
    return np.where(sorted_values[pos] == x, pos, -1).astype(np.int64)


def _bound(product: ProductMDP, rows: _Rows, horizon: int, cone: np.ndarray) -> np.ndarray:
    """bQ (|cone| x n_actions, the bound of |Q'_H - Q_H|) by H backups of β with the new
    rows' probabilities over the cone's rows (β is 0 off the cone: those entries drop)."""
    n_a = product.n_actions
    r_all, col, prob, where = _local_rows(product, rows, cone)
    at = _find(cone, col)
    inside = at >= 0
    apply = _operator(r_all[inside], at[inside], prob[inside], cone.size * n_a, cone.size)
    cost = np.zeros(cone.size * n_a)
    inside_cone = where >= 0  # a changed row with c = 0 may lie off the cone
    cost[where[inside_cone]] = rows.cost[inside_cone]
    beta = np.zeros(cone.size)
    bq = cost
    for _ in range(horizon):
        bq = cost + apply(beta)
        beta = bq.reshape(-1, n_a).max(axis=1)
    return bq.reshape(-1, n_a)


def _recomputed(
    product: ProductMDP, rows: _Rows, horizon: int, cone: np.ndarray, region: np.ndarray
) -> np.ndarray:
    """Q'_H of the cone's rows (|cone| x n_actions) with the new rows, up to rounding: the
    finite-horizon warm start's sweeps (solve/warm.py) on N = the forward closure of the cone
    within H - 1 steps over the new graph, from V_0 (unchanged: ``known`` is); states off the
    iterated set keep V_0 (or 1 in W), which nothing needed reads stale. With the compiled
    kernels (solve/native.py: ``online``) one ``finite_q`` call does all of it (sums in row
    order: equal up to rounding)."""
    n, n_a = product.n_states, product.n_actions
    kernel = online()
    if kernel is not None:
        out = np.empty(cone.size * n_a)
        kernel.finite_q(
            product.row_ptr, product.succ, product.prob, rows.changed, rows.new_ptr,
            rows.new_col, rows.new_prob, n_a, cone, region, horizon, out,
        )  # fmt: skip
        return out.reshape(-1, n_a)
    alive = product.enabled.reshape(n, n_a).any(axis=1)
    mark = np.zeros(n, dtype=bool)
    mark[cone] = True
    frontier = cone
    for _ in range(horizon - 1):
        if not frontier.size:
            break
        _, col, _, _ = _overlay_rows(product, rows, frontier)
        nxt = distinct(col)
        frontier = nxt[~mark[nxt]]
        mark[frontier] = True
    upd = np.flatnonzero(mark & alive & ~region)
    values: np.ndarray = np.asarray(alive, dtype=np.float64)
    if horizon >= 2 and upd.size:
        r_all, col, prob, _ = _overlay_rows(product, rows, upd)
        at = _find(upd, col)
        inside = at >= 0
        n_rows = upd.size * n_a
        const = np.bincount(r_all[~inside], weights=prob[~inside] * values[col[~inside]],
                            minlength=n_rows)  # fmt: skip
        apply = _operator(r_all[inside], at[inside], prob[inside], n_rows, upd.size)
        x = values[upd]
        for _ in range(horizon - 1):
            nxt = (const + apply(x)).reshape(-1, n_a).max(axis=1)
            if np.array_equal(nxt, x):
                break  # a fixpoint: every later sweep gives the same floats
            x = nxt
        values[upd] = x
    r_all, col, prob, _ = _overlay_rows(product, rows, cone)
    q = np.bincount(r_all, weights=prob * values[col], minlength=cone.size * n_a)
    return q.reshape(-1, n_a)


def _same_decisions(
    product: ProductMDP,
    q_old: np.ndarray,
    center: np.ndarray,
    b: np.ndarray,
    cone: np.ndarray,
    rule: Rule,
    region: np.ndarray,
) -> str:
    """ "" if every Q' within ``b`` of ``center`` gives the allowed sets ``q_old`` gives, on the
    cone's states (rows of ``q_old``, ``center``, ``b``); else what may differ. With the
    compiled kernels (solve/native.py: ``online``) one ``same_decisions`` pass (the same
    comparisons in the same order)."""
    n_a, tie = product.n_actions, rule.tie
    kernel = online()
    if kernel is not None:
        kind = _KINDS[rule.kind]
        admitted = _keeps_region(product, cone, region).ravel() if kind == 2 else NO_MASK
        threshold = 1.0 - rule.delta - tie if kind == 0 and rule.delta is not None else 0.0
        lam = float(rule.lam) if kind == 1 and rule.lam is not None else 0.0
        flat = [np.ascontiguousarray(x, dtype=np.float64).ravel() for x in (q_old, center, b)]
        code = kernel.same_decisions(kind, n_a, *flat, admitted, threshold, lam, tie)
        return _REASONS[code]
    if rule.kind == "almost-sure":  # the graph decides, and the supports did not change
        admitted = _keeps_region(product, cone, region)
        admitted_old = admitted
    elif rule.kind == "max-risk":
        assert rule.delta is not None
        admitted = rule.admits(center, 0.0, False)
        admitted_old = rule.admits(q_old, 0.0, False)
        if (np.abs(center - (1.0 - rule.delta - tie)) <= b).any():
            return "a rule decision is within the bound"
    else:
        assert rule.lam is not None
        best = center.max(axis=1, keepdims=True)
        admitted = rule.admits(center, best, False)
        admitted_old = rule.admits(q_old, q_old.max(axis=1, keepdims=True), False)
        width = b + rule.lam * b.max(axis=1, keepdims=True)
        if (np.abs(center - rule.lam * best + tie) <= width).any():
            return "a rule decision is within the bound"
    if not np.array_equal(admitted, admitted_old):
        return "a rule decision changes"
    fallback = ~admitted.any(axis=1)
    if fallback.any():
        qf, bf = center[fallback], b[fallback]
        diff = qf[:, :, None] - qf[:, None, :] + tie  # Q_a - Q_b + tie >= 0: a ties with b
        width = bf[:, :, None] + bf[:, None, :]
        other = ~np.eye(n_a, dtype=bool)  # an action always ties with itself
        if ((np.abs(diff) <= width) & other).any():
            return "a fallback tie is within the bound"
        qo = q_old[fallback]
        ties_old = qo >= qo.max(axis=1, keepdims=True) - tie
        if not np.array_equal(qf >= qf.max(axis=1, keepdims=True) - tie, ties_old):
            return "a fallback's safest actions change"
    return ""


_REASONS = (
    "",
    "a rule decision is within the bound",
    "a rule decision changes",
    "a fallback tie is within the bound",
    "a fallback's safest actions change",
)
_KINDS = {"max-risk": 0, "threshold": 1, "almost-sure": 2}


def _keeps_region(product: ProductMDP, cone: np.ndarray, region: np.ndarray) -> np.ndarray:
    """bool[|cone|, n_actions]: the action does not violate and every successor is in W
    (``almost_sure_actions`` on the cone's rows only)."""
    n_a = product.n_actions
    cone_rows = (cone[:, None] * n_a + np.arange(n_a)).ravel()
    pos, length = entries_of_rows(product.row_ptr, cone_rows)
    owner = np.repeat(np.arange(cone_rows.size), length)
    out = np.zeros(cone_rows.size, dtype=bool)
    out[owner[~region[product.succ[pos]]]] = True
    return ((length > 0) & ~out).reshape(-1, n_a)  # enabled (has successors), stays in W


class Skipper:
    """The skip test as an online shield asks it: the synthesizer's last solve, the rows with
    new data and their new weights (keeps the reverse graph of the last product it saw)."""

    def __init__(self) -> None:
        self._product: ProductMDP | None = None
        self._reverse: tuple[np.ndarray, np.ndarray] | None = None
        self._safe: list[bool] = []  # is_rounding_safe of the last product's solve, once asked
        self._rows: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # row -> (succ, prob), new
        self._rows_product: ProductMDP | None = None
        self._misses = 0  # consecutive checks where the bound ran and did not decide
        self._calls = 0

    def check(
        self,
        synth: Synthesizer,
        rows: Iterable[int],
        weights: Callable[[int], Mapping[int, float]],
        fresh: Iterable[int] | None = None,
    ) -> Check:
        """``decisions_fixed`` for the MDP rows ``rows`` whose new pseudo-counts plus counts
        are ``weights(row) -> {successor: weight}`` (normalized here, as Eq. 7 does).
        ``fresh``: the rows whose weights may have changed since the last call (the others are
        reused; default all)."""
        order = sorted(rows)
        product = synth.state.product if synth.state is not None else None
        if self._rows_product is not product:  # estimates cached per product (as before)
            self._rows_product, self._rows = product, {}
        cache = self._rows
        for r in order if fresh is None else set(fresh) | (set(order) - cache.keys()):
            cache[r] = _normalized(weights(r))
        return self.check_rows(synth, _stack(order, cache))

    def check_rows(
        self,
        synth: Synthesizer,
        new: NewRows,
        at: tuple[int, int] | None = None,
        values: bool = False,
    ) -> Check:
        """``decisions_fixed`` for the new estimates ``new`` of some MDP rows (``rows``
        ascending), e.g. ``OnlineModel.row_estimates``; ``at`` = (MDP state index, q) of the
        unsafe state, probed first on small products; ``values``: as ``decisions_fixed``."""
        state = synth.state
        if state is None or state.product is None or synth.parts.monitor is not None:
            return _give_up("no solver state of a plain spec to compare with")
        if state.horizon != synth.rule.horizon or state.robust or synth.rule.robust:
            return _give_up("robust rule, or another horizon than the last solve's")
        product = state.product
        if self._product is not product:
            self._product = product
            self._reverse = state.reverse if state.reverse is not None else None
            self._safe = []
        if new.rows.size and int(new.rows[-1]) >= product.mdp.n_states * product.n_actions:
            return _give_up("a changed row belongs to a state the last solve did not know")
        if synth.rule.horizon is None:
            return self._unbounded(synth, new)

        def safe() -> bool:
            if not self._safe:
                self._safe.append(is_rounding_safe(product, state.Q, synth.rule, state.almost_sure))
            return self._safe[0]

        self._calls += 1
        bound_first = self._misses < BOUND_MISSES or self._calls % BOUND_RETRY == 0
        probe = None
        if at is not None and at[0] < product.mdp.n_states and product.n_states <= PROBE_MAX:
            found = product.index_of(np.array([at[0]]), np.array([at[1]]))
            probe = found[found >= 0].astype(np.int64)
        known = self._safe[0] if self._safe else safe  # (the answer itself once asked)
        check = decisions_fixed(
            product, state.V, state.Q, state.almost_sure, synth.rule, new, self.reverse, known,
            bound_first=bound_first, probe=probe, values=values,
        )  # fmt: skip
        if bound_first and check.cone:
            self._misses = self._misses + 1 if check.exact else 0
        return check

    def _unbounded(self, synth: Synthesizer, new: NewRows) -> Check:
        """Unbounded rules: shield/skipunbounded.py's ``OnlineSkipper`` answers them."""
        return _give_up("unbounded rule")

    def reverse(self) -> tuple[np.ndarray, np.ndarray]:
        """The reverse graph of the last product seen (built at the first need)."""
        assert self._product is not None
        if self._reverse is None:
            self._reverse = reverse_graph(self._product)
        return self._reverse


def _normalized(weights: Mapping[int, float]) -> tuple[np.ndarray, np.ndarray]:
    """A row's successors and probabilities from its weights (Eq. 7's normalization; plain
    Python sums: rows are short, a numpy reduction per row costs more)."""
    items = [(j, x) for j, x in weights.items() if x > 0]
    total = sum(x for _, x in items)
    succ = np.fromiter((j for j, _ in items), dtype=np.int64, count=len(items))
    prob = np.fromiter((x / total for _, x in items), dtype=np.float64, count=len(items))
    return succ, prob


def _stack(rows: list[int], cache: Mapping[int, tuple[np.ndarray, np.ndarray]]) -> NewRows:
    """NewRows of ``rows`` from the per-row arrays."""
    if not rows:
        return NewRows(NO_ROWS, NO_ROWS, NO_ROWS, NO_PROB)
    parts = [cache[r] for r in rows]
    length = np.fromiter((p[0].size for p in parts), dtype=np.int64, count=len(parts))
    owner = np.repeat(np.arange(len(rows), dtype=np.int64), length)
    succ = np.concatenate([p[0] for p in parts])
    prob = np.concatenate([p[1] for p in parts])
    return NewRows(np.array(rows, dtype=np.int64), owner, succ, prob)
