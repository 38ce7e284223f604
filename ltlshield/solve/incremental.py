"""Incremental unbounded safety values: after some rows changed, iterate only the states whose
value can change, from the previous solution, with certified bounds.

The unbounded value of a state depends on the rows it can reach; after new counts in some rows
(or product growth: new product states and rows), the values that can change are those of the
*affected* states: the changed states (a row whose data, ``known`` or ``next_q`` differ, a
change of W or of the positive region, or new to the product) and, backwards over the reverse
graph, every state that can reach one through states whose value is not fixed by graph
analysis (states of W stay 1, states of value 0 stay 0, so the cone does not pass through
them unless they are changed states themselves). Every other state keeps its true value, so its
previous V is still within the previous error ``e`` of it.

On the affected iterated states U (affected, positive and outside W) the Bellman operator with
the other states as constants has a unique fixpoint (no end component of enabled actions lies
outside W, docs/solver.md), so:

1. Gauss-Seidel sweeps over U (ordered by distance from the changed states: values flow from
   them outwards) from the previous values, the states outside U held at their previous V,
   raced against monotone sweeps from 0 on U (solve/race.py: a previous value above the new
   one, e.g. 1 on states that just left W, can descend by ~1e-4 per sweep) and against
   policy iteration on U (the greedy policy's chain solved exactly: when the values are near
   1 on a nearly closed set, sweeps from above and from below both move ~1e-4 per sweep);
2. once a sweep moves U by at most ``tol / 4``, ``lo = x - s`` (s = max(tol/2, e)) on U with
   ``V_prev - e`` on the unaffected iterated states is certified by one Jacobi step: G(lo) >= lo
   on U puts lo below the fixpoint with those (lower) constants, hence below the value;
   ``hi = x + s`` with ``V_prev + e`` by G(hi) <= hi likewise (the same argument as
   ``safety_values``' warm start; the constants are certified bounds because the unaffected
   values did not change);
3. the result is the midpoint on U, one Bellman step of it on the affected states' rows (as
   the full solve returns V and Q), 1 on W and 0 off the positive region: |V - value| <= s
   everywhere, the full solve's guarantee (its error, at most tol) -- errors do not accumulate
   over a chain of updates, since each state's interval is certified against certified
   constants.

When the affected iterated states are more than half of all iterated states (and more than
4096), None is returned at once: the full solver (its own warm start from the previous values,
policy-iteration guesses, layer-ordered sweeps) is faster on so large a cone.
If certification fails eight times for both runners (the sweep threshold shrinking 16-fold
each time: a state whose mass all stays among the iterated and held states needs a residual
below the 1e-15 rounding slack) the caller solves in full.

``incremental_cone`` is the same solve for the online skip test (shield/skipunbounded.py):
the product keeps its states, and only the recomputed states' values are returned
(``ConeValues``), without copies of V and Q. With the compiled kernels the cone works in a
local space (``cone_local``), the plain runner's head start and every sweeping turn are
single ``cone_head`` calls, and the policy runner's steps are ``policy_greedy`` /
``policy_chain``: the same floats and turns as the numpy steps (docs/solver.md,
"Unbounded skip glue, tenth session").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ltlshield.mdp.csr import entries_of_rows
from ltlshield.product import ProductMDP
from ltlshield.solve import native
from ltlshield.solve.layout import MIN_CHUNK, Iterator, Layout, make_layout
from ltlshield.solve.native import growth
from ltlshield.solve.qualitative import affected_depth, positive_region
from ltlshield.solve.race import HEAD, Runner, race
from ltlshield.solve.rows import rows_matvec
from ltlshield.solve.values import SafetyValues
from ltlshield.solve.warm import warm_start

__all__ = [
    "ConeValues",
    "IncrementalResult",
    "affected_depth",
    "cone_of",
    "incremental_cone",
    "incremental_unbounded",
]

MAX_SHARE = 0.5  # beyond this share of the iterated states the full solver is faster ...
MIN_CONE = 4096  # ... when the cone has more states than this
SLACK = 1e-15  # certification allows this much floating-point rounding (as safety_values)
POLICY_WAIT = 0  # turns the policy runner waits after the head start (no work)
POLICY_STEPS = 16  # the policy runner's steps (a solve or, once frozen, a sweep) before it gives up
KEEP = SLACK / 4  # the policy runner keeps an action no other beats by more than this
ATTEMPTS = 8  # a sweeping runner's failed certificates before it gives up
BAND_WORK = 1 << 24  # band_solve up to this many multiply-adds (~10 ms), else scipy's LU


@dataclass(frozen=True)
class IncrementalResult:
    """The values (``error`` as the full solve states it), how many states were affected
    (values or Q recomputed) and iterated, and the reverse graph (kept for the next call)."""

    values: SafetyValues
    affected: int
    iterated: int
    reverse: tuple[np.ndarray, np.ndarray]
    affected_states: np.ndarray | None = None  # int64: the states whose V/Q were recomputed
    positive: np.ndarray | None = None  # bool[n]: the positive region (kept for the next call)


def incremental_unbounded(
    product: ProductMDP,
    previous: ProductMDP,
    previous_V: np.ndarray,
    previous_Q: np.ndarray,
    previous_error: float,
    *,
    region: np.ndarray,
    previous_region: np.ndarray,
    changed_rows: np.ndarray | None = None,
    previous_reverse: tuple[np.ndarray, np.ndarray] | None = None,
    tol: float = 1e-10,
    max_iterations: int = 100_000,
    known: tuple[int, np.ndarray] | None = None,
    reverse: tuple[np.ndarray, np.ndarray] | None = None,
    positive: np.ndarray | None = None,
) -> IncrementalResult | None:
    """``safety_values(product, None, region=region)`` (point estimates) from the previous
    solve of ``previous`` (``previous_V``, ``previous_Q``, its ``error``), iterating only the
    affected states (module docstring); None if the MDPs are not comparable (the caller then
    solves in full) or certification failed. ``changed_rows`` (MDP rows) is a hint that can
    only widen the affected set; ``previous_reverse`` is reused when the graph is the same.
    ``known`` and ``reverse``: as ``warm_safety_values`` takes them (what changed, given by an
    incremental product update, and the new product's reverse graph); ``positive``: the new
    product's positive region if the caller has it (``region_update.update_positive``)."""
    start = warm_start(
        product, previous, previous_V, previous_Q, region, previous_region,
        changed_rows, previous_reverse, known, reverse,
    )  # fmt: skip
    if start is None:
        return None
    seeds, V, Q, reverse = start
    cone = _cone_values(product, V, seeds, region, reverse, positive, previous_error, tol,
                        max_iterations)  # fmt: skip
    if cone is None:
        return None
    affected = cone.states
    Q[affected] = cone.Q
    V[affected] = cone.V
    V[region] = 1.0
    V[~cone.positive] = 0.0
    values = SafetyValues(V, Q, None, cone.iterations, True, cone.error, False, region)
    return IncrementalResult(
        values, int(affected.size), cone.iterated, reverse, affected, cone.positive
    )


@dataclass(frozen=True)
class ConeValues:
    """What the incremental unbounded solve recomputed (``incremental_cone``): the affected
    states (int64, ascending), their Q rows and V (1 on W, 0 off the positive region) as
    ``incremental_unbounded`` writes them, the error, how many states were iterated and the
    sweeps, the reverse graph and the positive region (kept for the next call), and which
    of the recomputed rows reach the positive region outside W (``loose``, compiled path
    only). Every other state keeps its previous V and Q."""

    states: np.ndarray
    Q: np.ndarray
    V: np.ndarray
    error: float
    iterated: int
    iterations: int
    reverse: tuple[np.ndarray, np.ndarray]
    positive: np.ndarray
    # bool (states x actions): the row has a successor in the positive region outside W (its
    # value only an iteration fixes); None: not computed (the numpy path)
    loose: np.ndarray | None = None


def cone_of(result: IncrementalResult) -> ConeValues | None:
    """``incremental_unbounded``'s result as ``ConeValues`` (None without its affected
    states or positive region)."""
    states, positive = result.affected_states, result.positive
    if states is None or positive is None:
        return None
    values = result.values
    V = np.asarray(values.V, dtype=np.float64)
    q = np.asarray(values.Q, dtype=np.float64).reshape(V.shape[0], -1)
    return ConeValues(
        np.asarray(states, dtype=np.int64), q[states], V[states],
        float(values.error), result.iterated, int(values.iterations), result.reverse, positive,
    )  # fmt: skip


def incremental_cone(
    product: ProductMDP,
    previous_V: np.ndarray,
    previous_error: float,
    *,
    region: np.ndarray,
    previous_region: np.ndarray,
    changed: np.ndarray,
    reverse: tuple[np.ndarray, np.ndarray],
    positive: np.ndarray | None = None,
    tol: float = 1e-10,
    max_iterations: int = 100_000,
) -> ConeValues | None:
    """``incremental_unbounded`` on the same states (``known=(n, changed)``: the product is
    the previous one with the rows of the ``changed`` states rewritten, nothing appended),
    returning the recomputed states' values only (``ConeValues``): no copy of V or Q, no
    pass over all product states but the masks of the seeds and the search (the online skip
    test's path, shield/skipunbounded.py). Equal to ``incremental_unbounded``'s values on
    those states; None where it gives None."""
    V = np.asarray(previous_V, dtype=np.float64)
    if V.shape[0] != product.n_states or changed.shape[0] != product.n_states:
        raise ValueError("incremental_cone: expected V and changed of one entry per state")
    seeds = changed | (np.asarray(previous_region, dtype=bool) != region)
    return _cone_values(product, V, seeds, region, reverse, positive, previous_error, tol,
                        max_iterations)  # fmt: skip


def _cone_values(
    product: ProductMDP,
    V: np.ndarray,
    seeds: np.ndarray,
    region: np.ndarray,
    reverse: tuple[np.ndarray, np.ndarray],
    positive: np.ndarray | None,
    previous_error: float,
    tol: float,
    max_iterations: int,
) -> ConeValues | None:
    """The affected states from the seeds (``seeds``, written), their cone solved from the
    carried values ``V`` (read only) and their Q rows (module docstring)."""
    n_a = product.n_actions
    if positive is None:
        positive = np.asarray(positive_region(product, region, reverse), dtype=bool)
    todo, depth, y, affected, U, n_todo = _start(V, seeds, region, positive, reverse, n_a)
    if U.size > MAX_SHARE * max(n_todo, 1) and U.size > MIN_CONE:
        return None  # most values may change: the full solver, warm-started, is faster
    error = max(float(previous_error), tol / 2.0)
    iterations = 0
    if U.size:
        solved = _solve_cone(product, y, U, depth[U], todo, float(previous_error), tol,
                             max_iterations)  # fmt: skip
        if solved is None:
            return None
        iterations = solved  # (y holds the cone's values now)
    q, v, loose = _finish(product, affected, y, region, positive)
    return ConeValues(affected, q, v, error, int(U.size), iterations, reverse, positive, loose)


def _finish(
    product: ProductMDP,
    affected: np.ndarray,
    y: np.ndarray,
    region: np.ndarray,
    positive: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The affected states' Q rows on the solved ``y``, their V (the best action, 1 on W, 0
    off the positive region) and, with the compiled kernels, which of their rows have a
    successor in the positive region outside W (``ConeValues.loose``): one
    ``_online.cone_rows`` call, the floats of the numpy lines (``_rows_q``, the max)."""
    n_a = product.n_actions
    if not affected.size:
        return np.zeros((0, n_a)), np.zeros(0), None
    kernel = native.online()
    arrays = (product.row_ptr, product.succ, product.prob, affected, y, region, positive)
    fits = product.row_ptr.dtype == np.int64 and product.prob.dtype == np.float64
    fits = fits and all(a.flags.c_contiguous for a in arrays)
    masks = region.dtype == np.bool_ and positive.dtype == np.bool_
    if kernel is not None and fits and masks and y.dtype == np.float64:
        q, v = np.empty(affected.size * n_a), np.empty(affected.size)
        loose = np.empty(affected.size * n_a, dtype=bool)
        kernel.cone_rows(product.row_ptr, product.succ, product.prob, n_a, affected, y, region,
                         positive, q, v, loose)  # fmt: skip
        return q.reshape(-1, n_a), v, loose.reshape(-1, n_a)
    q = _rows_q(product, affected, y)
    v = q.max(axis=1)
    v[region[affected]] = 1.0
    v[~positive[affected]] = 0.0
    return q, v, None


_Start = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]


def _start(
    V: np.ndarray,
    seeds: np.ndarray,
    region: np.ndarray,
    positive: np.ndarray,
    reverse: tuple[np.ndarray, np.ndarray],
    n_a: int,
) -> _Start:
    """The cone solve's start (``seeds`` written): the states to iterate (todo: positive,
    not W), the backward depth from the seeds, the start vector y (V, 1 on W, 0 off the
    positive region, clipped to [0, 1] on the cone), the affected states, the cone U (the
    affected states to iterate) and how many states todo has. With the compiled kernels one
    ``_online.cone_start`` call gives the same arrays."""
    kernel = native.online()
    fits = V.dtype == np.float64 and seeds.dtype == region.dtype == positive.dtype == np.bool_
    arrays = (V, seeds, region, positive, *reverse)
    if kernel is not None and fits and all([a.flags.c_contiguous for a in arrays]):
        n = V.shape[0]
        todo, depth, y = np.empty(n, dtype=bool), np.empty(n, dtype=np.int64), np.empty(n)
        affected, U = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
        n_todo, n_affected, n_u = kernel.cone_start(
            V, seeds, region, positive, *reverse, n_a, todo, depth, y, affected, U
        )
        return todo, depth, y, affected[:n_affected], U[:n_u], int(n_todo)
    seeds |= (V > 0) != positive  # the positive region changed (new states are seeds anyway)
    todo = positive & ~region
    depth = affected_depth(reverse, n_a, seeds, todo)
    affected = np.flatnonzero(depth >= 0)
    U = affected[todo[affected]]
    y = np.where(positive, np.where(region, 1.0, V), 0.0)  # (1 on W, 0 off positive, else V)
    y[U] = np.clip(y[U], 0.0, 1.0)
    return todo, depth, y, affected, U, int(np.count_nonzero(todo))


def _rows_q(product: ProductMDP, states: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(len(states), n_actions): the row sums P y of the states' rows, each summed in entry
    order from 0.0 (``rows_matvec``'s floats; one ``warm_sweeps`` call without sweeps when
    the compiled kernels are built)."""
    n_a = product.n_actions
    kernel = growth()
    fits = product.row_ptr.dtype == np.int64 and product.prob.dtype == np.float64
    if kernel is None or not fits or y.dtype != np.float64:
        rows = (states[:, None] * n_a + np.arange(n_a)).ravel()
        return rows_matvec(product)(rows)(y).reshape(-1, n_a)
    q = np.empty(states.size * n_a)
    kernel.warm_sweeps(product.row_ptr, np.ascontiguousarray(product.succ),
                       np.ascontiguousarray(product.prob), n_a, _NO_STATES, y, 0, states,
                       q)  # fmt: skip
    return q.reshape(-1, n_a)


_NO_STATES = np.zeros(0, dtype=np.int64)


def _solve_cone(
    product: ProductMDP,
    y: np.ndarray,
    U: np.ndarray,
    rank: np.ndarray,
    todo: np.ndarray,
    previous_error: float,
    tol: float,
    max_iterations: int,
) -> int | None:
    """Gauss-Seidel on U (the others held), then certified bounds (module docstring): the
    midpoint written on U into ``y`` (product order) and the sweeps used, or None. Three
    runners race (solve/race.py): plain sweeps from the previous values y, monotone ones from
    0 on U (below the fixpoint: they cannot stall above it the way a guess of 1 for states
    that left W can) and policy iteration (``_policy_runner``); the first to certify wins.
    With the compiled kernels the plain runner's head start (``HEAD`` turns alone) is one
    call (``_Cone.head``: the same sweeps and floats), and the race goes on from there."""
    cone = _Cone(product, U, rank, todo, ordered=True)  # (U: _start's, ascending)
    x = cone.vector(y)
    plain: Runner[np.ndarray] | None = None
    head, used = HEAD, 0
    if cone.compiled:  # the plain runner's head start in one call (the same floats and turns)
        shift = max(tol / 2.0, previous_error)
        status, used, threshold, attempts, mid = cone.head(
            x, shift, previous_error, tol / 4.0, ATTEMPTS, min(HEAD, max_iterations)
        )
        if status == 1:
            y[cone.products] = mid[cone.states]
            return used
        head = 0  # (done: the race goes on from the turn it stopped at)
        if status == 0:
            plain = _cone_runner(cone, x, previous_error, tol, monotone=False,
                                 attempts=attempts, threshold=threshold)  # fmt: skip
    else:
        plain = _cone_runner(cone, x, previous_error, tol, monotone=False)
    # (the other runners start from y's values as x did: y is written only when one wins)
    low = cone.vector(y)
    low[cone.states] = 0.0
    exact = cone.vector(y)
    runners = [
        _cone_runner(cone, low, previous_error, tol, monotone=True),
        _policy_runner(cone, exact, previous_error, tol),
    ]
    if plain is not None:
        runners.insert(0, plain)
    won, iterations = race(runners, max_iterations - used, head)
    if won is None:
        return None
    y[cone.products] = won[cone.states]
    return used + iterations


class _Cone:
    """The Bellman operator G on the cone's iterated states U, the other states held at the
    vector's values, for the runners, on vectors of the cone's own space: ``vector(y)``
    (from product-order values), ``states`` (U there), ``held`` (bool: the unaffected
    iterated states there), ``products`` (the product states of ``states``), ``backup(x)``
    (G(x) on ``states``), ``sweeper()`` (a sweep in place, returning max |change|) and the
    rows of U (``row_ptr``, ``succ``, ``prob``; row ``states[i] * n_actions + a``).

    Compiled, when U fits one chunk of the layout: a *local* space, U (in product order)
    then the other successors of its rows, with a CSR copy of U's rows over it (the held
    states get empty rows), so a runner's vector has |U| + |successors| entries instead of
    one per product state, and one ``max_backup`` with ``out`` (a Jacobi backup) per sweep
    -- the layout's "Gauss-Seidel" sweep of one chunk is a Jacobi step too (solve/layout.py
    computes a chunk from the values before it), with the same floats (each row summed in
    entry order from 0.0), so both paths give the same values. Otherwise product order and
    the layout's chunked sweeps (``Iterator.gauss_seidel``)."""

    def __init__(
        self,
        product: ProductMDP,
        U: np.ndarray,
        rank: np.ndarray,
        todo: np.ndarray,
        ordered: bool = False,
    ) -> None:
        """``ordered``: the caller knows U ascending and distinct (else it is checked)."""
        kernel = native.kernels()
        n_a = self.n_actions = product.n_actions
        U = np.asarray(U, dtype=np.int64)
        ok = kernel is not None and 0 < U.size <= MIN_CHUNK and product.row_ptr.dtype == np.int64
        ok = ok and (ordered or bool((U[1:] > U[:-1]).all()))
        self._kernel = kernel if ok else None
        self.layout: Layout | None = None
        if self._kernel is None:  # product order, the layout's sweeps
            order_rank = np.zeros(product.n_states, dtype=np.int64)
            order_rank[U] = rank
            self.layout = make_layout(product, U, order_rank)
            self.states = self.products = self.layout.todo
            self.row_ptr, self.succ, self.prob = product.row_ptr, product.succ, product.prob
            self.held = np.zeros(product.n_states, dtype=bool)
            self.held[todo] = True
            self.held[U] = False
            self._local = None
            return
        m = U.size
        self.states, self.products = np.arange(m, dtype=np.int64), U
        self._out = np.empty(m)
        self._bounds: tuple[np.ndarray, np.ndarray] | None = None
        if self._local_compiled(product, U, todo):
            return
        at, length = entries_of_rows(product.row_ptr, (U[:, None] * n_a + np.arange(n_a)).ravel())
        succ = product.succ[at].astype(np.int64)
        slot = np.minimum(np.searchsorted(U, succ), m - 1)
        inside = U[slot] == succ
        others = np.unique(succ[~inside])
        local = np.empty(succ.size, dtype=np.int64)
        local[inside] = slot[inside]
        local[~inside] = m + np.searchsorted(others, succ[~inside])
        self._local = np.concatenate([U, others])  # local index -> product state
        ptr = np.zeros(self._local.size * n_a + 1, dtype=np.int64)
        np.cumsum(length, out=ptr[1 : m * n_a + 1])
        ptr[m * n_a + 1 :] = ptr[m * n_a]
        self.row_ptr, self.succ, self.prob = ptr, local, product.prob[at]
        self.held = np.zeros(self._local.size, dtype=bool)
        self.held[m:] = todo[others]

    def _local_compiled(self, product: ProductMDP, U: np.ndarray, todo: np.ndarray) -> bool:
        """The local space by one ``cone_local`` call (the same arrays as the numpy lines
        of ``__init__``); False (nothing set) when the arrays are not of its kinds."""
        kernel, n_a = self._kernel, self.n_actions
        if kernel is None or product.prob.dtype != np.float64 or todo.dtype != np.bool_:
            return False
        ptr = product.row_ptr
        e = int((ptr[(U + 1) * n_a] - ptr[U * n_a]).sum())
        m = U.size
        local, held = np.empty(m + e, dtype=np.int64), np.empty(m + e, dtype=bool)
        lptr = np.empty((m + e) * n_a + 1, dtype=np.int64)
        succ, prob = np.empty(e, dtype=np.int64), np.empty(e)
        size = kernel.cone_local(U, ptr, product.succ, product.prob, n_a, todo, local, lptr,
                                 succ, prob, held)  # fmt: skip
        self._local, self.held = local[:size], held[:size]
        self.row_ptr, self.succ, self.prob = lptr[: size * n_a + 1], succ, prob
        return True

    def settled(self, x: np.ndarray, shift: float, previous_error: float) -> np.ndarray | None:
        """One sweep of ``x`` (in place, plain) and the certificate (``_certify``): the
        midpoint or None, in one compiled call (``cone_head`` for one turn, any change)."""
        status, _used, _thr, _att, mid = self.head(x, shift, previous_error, np.inf, 1, 1)
        return mid if status == 1 else None

    @property
    def compiled(self) -> bool:
        """Whether the cone works in its local space with the compiled kernels."""
        return self._kernel is not None

    def head(
        self,
        x: np.ndarray,
        shift: float,
        previous_error: float,
        threshold: float,
        attempts: int,
        turns: int,
        monotone: bool = False,
    ) -> tuple[int, int, float, int, np.ndarray]:
        """Up to ``turns`` turns of ``_cone_runner`` (``monotone`` or plain) from ``x`` (in
        place) in one compiled call (``_kernels.cone_head``: the same sweeps, floats and
        certificates):
        (status, turns made, threshold, attempts left, midpoint); status 1 certified (the
        midpoint, the cone's space), 0 the turns ran out, 2 the runner gave up."""
        assert self._kernel is not None
        n = x.size
        if self._bounds is None or self._bounds[0].size != n:
            self._bounds = (np.empty(n), np.empty(n))  # (lo, hi: scratch of every call)
        mid = np.empty(n)
        status, used, threshold, attempts = self._kernel.cone_head(
            self.states, self.row_ptr, self.succ, self.prob, self.n_actions, self.held, x,
            shift, previous_error, SLACK, threshold, attempts, turns, self._out,
            *self._bounds, mid, monotone,
        )  # fmt: skip
        return int(status), int(used), float(threshold), int(attempts), mid

    def vector(self, y: np.ndarray) -> np.ndarray:
        """The product-order values ``y`` in the cone's space (a float64 copy)."""
        if self._local is None or y.dtype != np.float64:
            return np.array(y if self._local is None else y[self._local], dtype=np.float64)
        return y[self._local]  # (a gather: already a copy)

    def backup(self, x: np.ndarray) -> np.ndarray:
        """G(x) on ``states`` (the compiled path: a buffer the next call overwrites)."""
        if self._kernel is None:
            assert self.layout is not None
            return Iterator(self.layout).jacobi(x, skip=False)[self.states]
        self._kernel.max_backup(self.states, self.row_ptr, self.succ, self.prob,
                                self.n_actions, x, self._out)  # fmt: skip
        return self._out

    def sweeper(self) -> Callable[[np.ndarray, bool], float]:
        """A sweep function ``(x, monotone) -> max |change|`` (in place; ``monotone``: never
        lowers a value). The layout's keeps which chunks changed, so one per runner."""
        if self._kernel is None:
            assert self.layout is not None
            it = Iterator(self.layout)
            return lambda x, monotone: it.gauss_seidel(x, monotone=monotone)
        t = self.states

        def sweep(x: np.ndarray, monotone: bool) -> float:
            vals = self.backup(x)
            old = x[t]
            if monotone:
                np.maximum(vals, old, out=vals)
            change = np.abs(vals - old)
            delta = float(change.max()) if change.size else 0.0
            if delta > 0.0:
                x[t] = vals
            return delta

        return sweep


def _cone_runner(
    cone: _Cone,
    x: np.ndarray,
    previous_error: float,
    tol: float,
    *,
    monotone: bool,
    attempts: int = ATTEMPTS,
    threshold: float | None = None,
) -> Runner[np.ndarray]:
    """Sweeps over U from ``x`` (in place; ``monotone``: never lowered, from below) until
    one moves U by at most the threshold (default ``tol / 4``); then ``x -+ s`` on U (s =
    max(tol/2, e)) and ``x -+ e`` on the held states, certified by one Jacobi step each, give
    the midpoint (product order). ``attempts`` failed certificates, the threshold shrinking
    16-fold each: gives up. (``attempts``, ``threshold``: where ``_Cone.head`` left off.)"""
    shift = max(tol / 2.0, previous_error)  # never below the held states' own error
    threshold = tol / 4.0 if threshold is None else threshold
    if cone.compiled:  # each turn one compiled call (the same sweep and certificate)
        while attempts > 0:
            status, _used, threshold, attempts, won = cone.head(
                x, shift, previous_error, threshold, attempts, 1, monotone
            )
            if status == 1:
                yield won
                return
            yield None
        return
    sweep = cone.sweeper()
    while attempts > 0:
        delta = sweep(x, monotone)
        if delta <= threshold:
            mid = _certify(cone, x, shift, previous_error)
            if mid is not None:
                yield mid
                return
            attempts -= 1
            threshold /= 16.0
        yield None


def _policy_runner(
    cone: _Cone,
    x: np.ndarray,
    previous_error: float,
    tol: float,
    attempts: int | None = None,
    wait: int | None = None,
) -> Runner[np.ndarray]:
    """Policy iteration on U (a solve/race.py runner, in place in ``x``): the greedy policy
    of ``x`` on U, its values by one linear solve (the states outside U held), one
    Gauss-Seidel sweep, then the same certificate as ``_cone_runner``'s. On a nearly closed
    set (a state's mass stays among U and the held states but for an exit of ~1e-4 per
    step) both sweeping runners need 10^4 sweeps (docs/solver.md, "At 300 000 steps"); the
    greedy policy's exact values are the fixpoint once the policy is optimal, a few steps in.
    No policy on U is singular: a set closed under it would be an end component of enabled
    actions outside W.

    Rounding: a state keeps its action unless another beats it by more than ``KEEP`` (a
    quarter of the certificate's slack), and once a policy comes back (two policies whose
    solves each make the other look better by rounding-level gains: the solve of a nearly
    singular chain is accurate only to ~1e-13) it is frozen: later steps only sweep, which
    settles the solve's rounding into the floats the certificate computes (one sweep took the
    worst residual from 1.6e-15 to 1.1e-16 on a captured MiniGrid cone). It waits ``wait``
    turns first (default ``POLICY_WAIT`` = 0: no work, counted as sweeps by the race; 64
    before ties were decided with the unbounded tolerance, shield/rule.py). ``attempts``
    steps (default ``POLICY_STEPS``) without a certificate: gives up."""
    for _ in range(POLICY_WAIT if wait is None else wait):  # the sweeping runners may finish
        yield None
    steps = POLICY_STEPS if attempts is None else attempts
    if cone.compiled:
        yield from _policy_compiled(cone, x, max(tol / 2.0, previous_error), previous_error,
                                    steps)  # fmt: skip
        return
    n_a = cone.n_actions
    t = cone.states[np.argsort(cone.products, kind="stable")]  # U in product order: the
    m = t.size  # chain's band is narrow there (``_solve_chain``), the same in either space
    at, length = entries_of_rows(cone.row_ptr, (t[:, None] * n_a + np.arange(n_a)).ravel())
    succ, prob = cone.succ[at].astype(np.int64), cone.prob[at]
    owner = np.repeat(np.arange(m * n_a), length)  # U's rows, state-major
    slot = np.full(x.size, -1, dtype=np.int64)
    slot[t] = np.arange(m)
    where = slot[succ]  # the successor's position in U, -1 when held
    sweep = cone.sweeper()
    shift = max(tol / 2.0, previous_error)
    every = np.arange(m)
    choice: np.ndarray | None = None
    solved: set[bytes] = set()  # the policies solved so far
    frozen = False  # a policy came back (rounding-level gains): only sweeps from here on
    for _ in range(steps):
        q = np.bincount(owner, prob * x[succ], minlength=m * n_a).reshape(m, n_a)
        best = q.argmax(axis=1)
        if choice is not None:  # the policy stays where no action is better beyond rounding
            best = np.where(q[every, choice] >= q[every, best] - KEEP, choice, best)
        if not frozen and (choice is None or not np.array_equal(best, choice)):
            key = best.tobytes()
            frozen = key in solved
            solved.add(key)
            choice = best  # a new policy: its values (else x is its values but for rounding)
            sel = owner == (every * n_a + choice)[owner // n_a]  # the chosen rows' entries
            row, inside = owner[sel] // n_a, where[sel] >= 0
            p, col = prob[sel], succ[sel]
            b = np.bincount(row[~inside], p[~inside] * x[col[~inside]], minlength=m)
            sol = _solve_chain(m, row[inside], where[sel][inside], p[inside], b)
            if sol is None:
                return  # (cannot happen by the argument above; the sweeping runners go on)
            x[t] = np.clip(sol, 0.0, 1.0)
        sweep(x, False)  # (settles the solve's rounding: the certificate's own floats)
        mid = _certify(cone, x, shift, previous_error)
        if mid is not None:
            yield mid
            return
        yield None


def _policy_compiled(
    cone: _Cone, x: np.ndarray, shift: float, previous_error: float, steps: int
) -> Runner[np.ndarray]:
    """``_policy_runner`` on a compiled cone (its local space: U is 0..m-1, in product
    order) by kernels: ``policy_greedy`` (the greedy step with ``KEEP``), ``policy_chain``
    (the chosen rows' chain solved on its band, as ``_solve_chain``'s band path; scipy's
    solve when the band is too wide or a pivot fails, as there) and ``_Cone.settled`` (the
    sweep and the certificate). The same policies, floats and turns as the numpy runner."""
    kernel = cone._kernel
    assert kernel is not None
    n_a, m = cone.n_actions, cone.states.size
    ptr, succ, prob = cone.row_ptr, cone.succ, cone.prob
    choice, best = np.zeros(m, dtype=np.int64), np.empty(m, dtype=np.int64)
    have = False
    solved: set[bytes] = set()  # the policies solved so far
    frozen = False  # a policy came back (rounding-level gains): only sweeps from here on
    for _ in range(steps):
        changed = kernel.policy_greedy(ptr, succ, prob, n_a, x, choice, have, KEEP, best)
        if not frozen and changed:
            key = best.tobytes()
            frozen = key in solved
            solved.add(key)
            choice[:] = best
            have = True
            if kernel.policy_chain(ptr, succ, prob, n_a, x, choice, float(BAND_WORK)) != 0:
                sol = _chain_of(cone, x, choice)  # (scipy's solve, as _solve_chain's)
                if sol is None:
                    return
                x[:m] = np.clip(sol, 0.0, 1.0)
        mid = cone.settled(x, shift, previous_error)
        if mid is not None:
            yield mid
            return
        yield None


def _chain_of(cone: _Cone, x: np.ndarray, choice: np.ndarray) -> np.ndarray | None:
    """``_solve_chain`` of the policy ``choice`` on a compiled cone (U = 0..m-1): the
    chosen rows' entries inside U as the matrix, the others' ``prob * x`` as b."""
    m, n_a = choice.size, cone.n_actions
    at, length = entries_of_rows(cone.row_ptr, np.arange(m) * n_a + choice)
    col, p = cone.succ[at], cone.prob[at]
    row = np.repeat(np.arange(m), length)
    inside = col < m
    b = np.bincount(row[~inside], p[~inside] * x[col[~inside]], minlength=m)
    return _solve_chain(m, row[inside], col[inside], p[inside], b)


def _solve_chain(
    m: int, row: np.ndarray, col: np.ndarray, prob: np.ndarray, b: np.ndarray
) -> np.ndarray | None:
    """x = P x + b for the m x m substochastic P given by its entries; None if singular.

    With the compiled kernels, ``band_solve`` (ltlshield/_kernels.c): Gaussian elimination
    without pivoting on the band of I - P in the given (product) order, which is narrow on
    the cones met online (MiniGrid LavaCrossingS9N1 at 300 000 steps: kl + ku 17.5 median,
    at most 38 + 23 for 287 states); I - P is a nonsingular M-matrix (no set closed under the
    policy), so the pivots stay positive. Otherwise, or when the band costs more than
    ``BAND_WORK`` multiply-adds or a pivot fails, scipy's sparse LU (``spsolve``:
    single-threaded; numpy's dense solve runs multi-threaded OpenBLAS, 4x the CPU time in
    the MiniGrid run on a busy machine), imported here the first time it is needed (0.3 s)."""
    kernel = native.kernels()
    if kernel is not None and m > 0:
        kl, ku = int((row - col).max(initial=0)), int((col - row).max(initial=0))
        if m * (kl + 1) * (ku + 1) <= BAND_WORK:
            x = np.empty(m)
            if kernel.band_solve(kl, ku, row, col, prob, b, np.empty(m * (kl + ku + 1)), x):
                return x
    from scipy.sparse import csc_matrix, identity
    from scipy.sparse.linalg import spsolve

    with np.errstate(all="ignore"):
        p = csc_matrix((prob, (row, col)), shape=(m, m))
        sol = np.asarray(spsolve((identity(m, format="csc") - p).tocsc(), b))
    return sol if np.isfinite(sol).all() else None


def _certify(cone: _Cone, x: np.ndarray, shift: float, previous_error: float) -> np.ndarray | None:
    """``x -+ shift`` on U and ``x -+ previous_error`` on the held states, certified by one
    Jacobi step each (module docstring): the midpoint (the cone's space), or None."""
    t, held = cone.states, cone.held
    lo, hi = x.copy(), x.copy()
    lo[t] = np.maximum(x[t] - shift, 0.0)
    hi[t] = np.minimum(x[t] + shift, 1.0)
    lo[held] = np.maximum(x[held] - previous_error, 0.0)
    hi[held] = np.minimum(x[held] + previous_error, 1.0)
    if not (_step_ok(cone, lo, True) and _step_ok(cone, hi, False)):
        return None
    mid = x.copy()
    mid[t] = (lo[t] + hi[t]) / 2.0
    return mid


def _step_ok(cone: _Cone, x: np.ndarray, below: bool) -> bool:
    """One full Jacobi step on U: G(x) >= x (x below the fixpoint) or G(x) <= x (above)."""
    t = cone.states
    gx = cone.backup(x)
    return bool((gx >= x[t] - SLACK).all() if below else (gx <= x[t] + SLACK).all())
