"""Modified policy iteration inside optimistic value iteration (unbounded, point estimates).

Most of the work of a sweep over all ``n * n_actions`` product rows is spent on actions that
are not the best one. Here most sweeps are Gauss-Seidel sweeps of one *fixed* policy sigma's
operator F_sigma -- one row per iterated state, ~1/n_actions of the transitions -- and only an
occasional *improvement* step looks at every action (the policy becomes greedy again there).

Soundness of the lower bound. F_sigma <= F (the Bellman operator) for every policy, and both
are monotone, so from any x <= V (the value, F's unique fixpoint outside W and the value-0
states) every application of F_sigma or F -- in any order, state by state -- stays <= V:
F_sigma(x) <= F(x) <= F(V) = V. The iteration starts at 0, so the lower bound is sound
whatever the policy (up to floating-point rounding, as every iteration here). The upper bound
is certified as before: u = lower + tol is accepted once one full Bellman step over all
actions, computed with the product's own mat-vec, gives F(u) <= u (then u >= V).

The policy's rows (``PolicyChain``) are a CSR matrix over *internal* columns: the iterated
states in Gauss-Seidel order (BFS layers back from W), then one column holding 1.0 (every W
state) and one holding 0.0 (every state of value 0). Each row starts with a -1 on its own
diagonal. scipy's compiled ``csr_matvec(A, x, y)`` computes ``y_i += sum_j A_ij x_j`` row by
row, reading ``x`` as it goes; called with ``y`` = the first t entries of ``x`` itself, row i
starts from x_i, adds -x_i (exactly 0.0) and then the row's products in the product's entry
order: a whole Gauss-Seidel sweep of the chain in one compiled call, each value the very float
a fresh row sum gives. Rows are padded to the longest action of their state (padding points
at the 0.0 column), so a policy switch rewrites a state's slots in place. The chosen rows are
copied by scipy's compiled row gather on the product's own arrays (``rows.ProductRows``: no
scipy.sparse import); when many states switch at once, their rows are gathered in the
product's order (the reads stream, the writes land in the chain's slots): the same chain.
Over-relaxation of these sweeps was measured and not kept (docs/solver.md: the chain in
layer order is not consistently ordered, omega > 1.1 slows it down).

Improvement steps skip states whose choice cannot have changed: after an improvement at x_0
each state keeps the margin m = Q_sigma - max_{a != sigma} Q_a, and a row's Q moves by at most
|x - x_0|_inf (rows are sub-stochastic), so while the values moved by less than m / 2 the
choice stands and F(x) = F_sigma(x) there; only the other (*contested*) states get all their
rows backed up, and max(F(x) - x) is the chain's residual elsewhere. The margins only steer
the work: the upper bound's certificate is always the full step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ltlshield.mdp.csr import ranges
from ltlshield.mdp.sparsetools import kernel
from ltlshield.product import ProductMDP
from ltlshield.solve import native
from ltlshield.solve.rows import ProductRows

SLACK = 1e-15  # certification checks allow this much floating-point rounding
HEURISTIC_RATE = 0.9  # the first policy is greedy for 0.9 ** (BFS layer from W)
FULL_SWEEPS = 6  # chain sweeps after an improvement over all states
PARTIAL_SWEEPS = 3  # ... after one over the contested states only
MARGINS_BELOW = 1e-2  # margins are kept once an improvement step moved x by less than this
FULL_SHARE = 3  # a full improvement when more than 1 / FULL_SHARE of the states are contested


class PolicyChain:
    """The rows of one policy over internal columns, swept in place (Gauss-Seidel).

    ``order``: the iterated product states in sweep order (t of them); ``colmap[p]``: the
    internal column of product state p (its position in ``order``, t for W, t + 1 for the
    states of value 0). Vectors have t + 2 entries, ``x[t] == 1.0`` and ``x[t + 1] == 0.0``.
    ``native``: the compiled kernels (solve/native.py), which sweep rows without the -1
    diagonal (``lead`` 0: less to read; the same floats), or None (scipy's sweep, ``lead`` 1).
    With the kernels the weights are one-byte codes into a palette of the product's distinct
    probabilities (``codes``; a sweep reads a fifth of the weight bytes, the same floats), until
    a 257th distinct value turns them into float64 (``widen``).
    """

    def __init__(
        self,
        product: ProductMDP,
        order: np.ndarray,
        colmap: np.ndarray,
        kernel: Any,
        rows: ProductRows | None,
        native: Any = None,
    ) -> None:
        t = int(order.size)
        self.product, self.order, self.colmap, self.kernel, self.t = (
            product, order, colmap, kernel, t,
        )  # fmt: skip
        self.native, self.lead = native, 0 if native is not None else 1
        self.rows = rows  # the product's rows (the numpy path's gathers of the chosen ones)
        cap = self._widths(order)
        total = int(cap.sum())
        idt = np.int64 if max(total, t + 2) >= 2**31 - 1 else np.int32
        self.ptr = np.zeros(t + 1, dtype=idt)
        np.cumsum(cap, out=self.ptr[1:])
        self.indices = np.full(total, t + 1, dtype=idt)  # padding reads the 0.0 column
        self.codes: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self.palette: np.ndarray | None = None
        if native is not None:  # (palette, hash slots, entries used): _kernels.c "codes"
            self.palette = np.zeros(256)
            self.codes = (self.palette, np.full(1024, -1, dtype=np.int32), np.zeros(1, np.int64))
        self.data = np.zeros(total, dtype=np.uint8 if self.codes else np.float64)
        if self.lead:
            self.indices[self.ptr[:-1]] = np.arange(t, dtype=idt)
            self.data[self.ptr[:-1]] = -1.0
        self.sigma = np.full(t, -1, dtype=np.int64)  # no row chosen yet: the row is x_i = 0
        self.version = 0  # counts the calls of choose that changed rows

    def _widths(self, order: np.ndarray) -> np.ndarray:
        """Each slot's width: the longest action row of its state (+ the diagonal -1)."""
        p, n_a = self.product, self.product.n_actions
        if self.native is not None:  # one compiled pass in product order (no lengths array
            widths = np.empty(p.n_states, dtype=np.int32)  # of every row), one gather
            self.native.row_widths(p.row_ptr, n_a, None, self.lead, widths)
            return widths[order]
        lengths = np.diff(p.row_ptr)
        longest = lengths[0::n_a].copy()  # in product order (strided, sequential) ...
        for a in range(1, n_a):
            np.maximum(longest, lengths[a::n_a], out=longest)
        return longest[order] + self.lead  # ... then one gather; + the diagonal -1

    def choose(self, states: np.ndarray, actions: np.ndarray, *, fresh: bool = False) -> None:
        """Let internal states ``states`` take ``actions`` (their slots are rewritten;
        ``fresh``: the states had no row yet, their slots are padding already)."""
        if not states.size:
            return
        self.version += 1
        if states.size * 8 > self.t:  # many rows: gather them in the product's order (the
            states, actions = self._product_order(states, actions)  # reads stream)
        self.sigma[states] = actions
        rows = self.order[states] * self.product.n_actions + actions
        first = self.ptr[states].astype(np.int64) + self.lead  # the slots after the diagonal
        room = self.ptr[states + 1] - first
        c = native.kernels()
        if c is not None:  # one compiled pass: copy, map the columns, pad the rest
            p = self.product
            args = (rows, first, room, p.row_ptr, p.succ, p.prob, self.colmap, self.t + 1,
                    self.indices)  # fmt: skip
            if not c.copy_rows(*args, self.data, self.codes):  # the palette ran full
                self.widen()
                c.copy_rows(*args, self.data, None)
            return
        assert self.rows is not None
        length, succ, prob = self.rows.gather(rows)
        short = np.zeros(0, dtype=np.int64) if fresh else np.flatnonzero(length < room)
        if short.size:  # clear what a longer row left behind
            tail = ranges(first[short] + length[short], first[short] + room[short])
            self.indices[tail] = self.t + 1
            self.data[tail] = 0.0
        dst = np.arange(succ.size, dtype=np.int64)
        dst += np.repeat(first - (np.cumsum(length) - length), length)
        self.indices[dst] = self.colmap[succ]
        self.data[dst] = prob

    def greedy(
        self,
        native: Any,
        states: np.ndarray,
        slots: np.ndarray,
        values: np.ndarray,
        best: np.ndarray,
        margin: np.ndarray | None = None,
    ) -> float:
        """The compiled improvement step (``_kernels.greedy``): product states ``states``
        (internal ``slots``) take their greedy action at product-order ``values`` (ties keep
        the current one; a state without a row takes action 0 on ties), switched rows are
        copied into their slots; best (and margin) by slot; returns max(best - values)."""
        p = self.product
        for _ in range(2):  # (a second call once a full palette made the weights float64)
            chain = (self.ptr, self.indices, self.data, self.colmap, self.t + 1, self.lead,
                     self.codes)  # fmt: skip
            out = native.greedy(states, slots, p.row_ptr, p.succ, p.prob, p.n_actions,
                                values, self.sigma, best, margin, chain)  # fmt: skip
            if out is not None:
                break
            self.widen()  # (the states before the full one have their new rows already)
            self.version += 1
        assert out is not None
        top, changed = out
        self.version += 1 if changed else 0
        return float(top)

    def widen(self) -> None:
        """The weights as float64 from now on (the palette ran full)."""
        if self.palette is not None:
            self.data = self.palette[self.data]
            self.codes = self.palette = None

    def weights(self) -> np.ndarray:
        """The chain's weights as float64 (a copy when they are codes)."""
        return self.data if self.palette is None else self.palette[self.data]

    def _product_order(
        self, states: np.ndarray, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The same (state, action) pairs, states sorted by product state (marks, no sort)."""
        mark = np.zeros(self.product.n_states, dtype=bool)
        mark[self.order[states]] = True
        chosen = np.zeros(self.t, dtype=actions.dtype)
        chosen[states] = actions
        inner = self.colmap[np.flatnonzero(mark)].astype(np.int64)
        return inner, chosen[inner]

    def sweep(self, x: np.ndarray) -> None:
        """One Gauss-Seidel sweep of F_sigma, in place, in the chain's row order."""
        self.sweeps(x, 1, np.empty(self.t))

    def sweeps(self, x: np.ndarray, k: int, before: np.ndarray) -> float:
        """k Gauss-Seidel sweeps of F_sigma in place; ``before`` receives x[:t] as it was;
        returns max |x - before| over the t iterated states."""
        t = self.t
        if self.native is not None:  # one compiled call (the rows without their diagonal)
            args = (self.ptr, self.indices, self.data, x, k, before, self.palette)
            return float(self.native.chain_sweeps(*args))
        np.copyto(before[:t], x[:t])
        for _ in range(k):
            self.kernel(t, t + 2, self.ptr, self.indices, self.data, x, x[:t])
        change = x[:t] - before[:t]
        return max(float(change.max(initial=0.0)), -float(change.min(initial=0.0)))

    def residual(self, x: np.ndarray, out: np.ndarray) -> np.ndarray:
        """``out = F_sigma(x) - x`` on the t iterated states (one Jacobi step)."""
        if self.native is not None:
            self.native.chain_residual(self.ptr, self.indices, self.data, x, out, self.palette)
            return out
        out.fill(0.0)
        self.kernel(self.t, self.t + 2, self.ptr, self.indices, self.data, x, out)
        return out


@dataclass(frozen=True, eq=False)
class PolicyBounds:
    """Product-order bounds of the unbounded value: ``lower`` always sound; ``upper`` the
    certified ``lower + tol`` when ``certified`` (``fixpoint``: lower is F's fixpoint, the
    value itself), else the cold upper bound (the caller goes on with interval iteration)."""

    lower: np.ndarray
    upper: np.ndarray
    iterations: int
    certified: bool
    fixpoint: bool


def _best_and_margin(
    q: np.ndarray, sigma: np.ndarray, margin: bool = True
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray]:
    """For Q by action (n_a, k; contiguous rows) and the current choices sigma: the greedy
    choice (sigma kept on ties, else the last best action), max_a Q, its margin over the
    second best action (>= 1 with a single action; None unless ``margin``) and the positions
    whose choice changed (those where sigma is below the best). ``q`` is changed (the chosen
    entries lowered by 2)."""
    n_a, k = q.shape
    flat = q.ravel()
    best = q.max(axis=0)
    pos = sigma * k
    pos += np.arange(k, dtype=np.int64)  # flat position of each state's chosen Q
    worse = np.flatnonzero(flat[pos] < best)  # sigma stays on ties
    choice = sigma.copy()
    if 4 * worse.size <= k:  # few switches: look at those states only
        sub, top = q[:, worse], best[worse]
        pick = np.zeros(worse.size, dtype=np.int64)
        for a in range(1, n_a):  # the last action reaching the maximum
            pick[sub[a] == top] = a
        choice[worse] = pick
        pos[worse] = pick * k + worse
    else:
        pick = np.zeros(k, dtype=np.int64)
        for a in range(1, n_a):  # (arithmetic over all states: no masks)
            np.maximum(pick, (q[a] == best) * a, out=pick)
        choice[worse] = pick[worse]
        pos[worse] = pick[worse] * k + worse
    if not margin:
        return choice, best, None, worse
    flat[pos] -= 2.0  # Q values lie in [0, 1]: the chosen one drops below the others
    second = q.max(axis=0)
    return choice, best, np.subtract(best, second, out=second), worse


class _Iteration:
    """State of one solve: the internal vector, the chain, the margins (see the module)."""

    def __init__(
        self, product: ProductMDP, region: np.ndarray, order: np.ndarray, kernel: Any
    ) -> None:
        n, t = product.n_states, int(order.size)
        self.product, self.region, self.order, self.t = product, region, order, t
        idt = np.int64 if t + 2 >= 2**31 - 1 else np.int32
        self.colmap: np.ndarray = np.full(n, t + 1, dtype=idt)
        self.colmap[order] = np.arange(t, dtype=idt)
        self.colmap[region] = t
        self.native = native.kernels()
        self.rows = None if self.native else ProductRows(product, kernel)  # (numpy path's)
        self.chain = PolicyChain(product, order, self.colmap, kernel, self.rows, self.native)
        self.x = np.zeros(t + 2)
        self.x[t] = 1.0
        # margin + 2 * moved at the last look (-inf: unknown), by slot on the numpy path and by
        # position in product order with the kernels (``by_product``: contested rows stream)
        self.key = np.full(t, -np.inf)
        self.moved = 0.0  # bound on how far x moved since the start (sum of max changes)
        self.buffer = np.zeros(t)
        self.last_delta = np.inf  # max(F(x) - x) at the last improvement step
        self.current = region.astype(np.float64)  # values_now's buffer
        self.kernel = kernel
        if self.native is None:  # the Q buffers of the numpy path
            self.qflat = np.zeros(n * product.n_actions)
            self.q_by_state = np.zeros((t, product.n_actions))
            self.q_by_action = np.zeros((product.n_actions, t))
        else:  # the iterated states in product order (the compiled passes stream the rows)
            self.by_product = np.flatnonzero(self.colmap < t)  # (colmap: t, t + 1 elsewhere)
            self.slot_of = self.colmap[self.by_product]
            self.best, self.margin = np.empty(t), np.empty(t)

    def values_now(self) -> np.ndarray:
        """x in product order, in a buffer reused by every call (W 1, value-0 states 0)."""
        self.current[self.order] = self.x[: self.t]
        return self.current

    def product_vector(self, inner: np.ndarray) -> np.ndarray:
        """An internal vector (t entries) in product order (W 1, value-0 states 0)."""
        out = self.region.astype(np.float64)
        out[self.order] = inner
        return out

    def q_all(self, values: np.ndarray) -> np.ndarray:
        """Q of every action of every iterated state from product-order ``values``, by
        action: (n_a, t), contiguous rows (one compiled mat-vec over all product rows)."""
        n_a = self.product.n_actions
        assert self.rows is not None
        self.rows.matvec(values, self.qflat)  # reused buffers: no fresh pages
        np.take(self.qflat.reshape(-1, n_a), self.order, axis=0, out=self.q_by_state, mode="clip")
        np.copyto(self.q_by_action, self.q_by_state.T)
        return self.q_by_action

    def start(self, layers: np.ndarray, positive: np.ndarray) -> None:
        """The first policy: greedy for the guess 0.9 ** layer (near W is better)."""
        rate = HEURISTIC_RATE ** np.arange(int(layers.max(initial=0)) + 2, dtype=np.float64)
        rate[-1] = 0.0  # layer -1 (value 0)
        guess = rate[layers]
        if self.native is not None:  # (no row yet: ties take action 0, as below)
            self.chain.greedy(self.native, self.by_product, self.slot_of, guess, self.best)
            return
        q = self.q_all(guess)
        choice, _, _, _ = _best_and_margin(q, np.zeros(self.t, dtype=np.int64), margin=False)
        self.chain.choose(np.arange(self.t), choice, fresh=True)

    def _greedy(self, look: np.ndarray | None, margin: bool) -> tuple[float, np.ndarray]:
        """The compiled improvement of the states at product-order positions ``look`` (None:
        all of them): the policy made greedy in place; max(best - x) and best by slot."""
        assert self.native is not None
        states, slots = (
            (self.by_product, self.slot_of)
            if look is None
            else (self.by_product[look], self.slot_of[look])
        )
        out = self.margin if margin else None
        top = self.chain.greedy(self.native, states, slots, self.values_now(), self.best, out)
        return top, self.best if look is None else self.best[slots]

    def sweeps(self, k: int) -> None:
        self.moved += self.chain.sweeps(self.x, k, self.buffer)

    def improve(self, force_full: bool = False) -> tuple[float, bool]:
        """One improvement step: max(F(x) - x) over the iterated states (exact when all
        states were backed up: the second value True), the policy made greedy, x raised to
        F(x) where that is larger."""
        contested = np.flatnonzero(self.key <= 2.0 * self.moved + 1e-12)  # key positions
        full = force_full or contested.size * FULL_SHARE > self.t
        x, t = self.x, self.t
        sel: slice | np.ndarray  # the slots looked at (a slice: no fancy indexing)
        if full:
            sel, delta_rest = slice(0, t), -np.inf
        else:
            sel = contested if self.native is None else self.slot_of[contested]
            r = self.chain.residual(x, self.buffer)
            r[sel] = -np.inf
            delta_rest = float(r.max(initial=-np.inf))
        # margins pay only once the values settle (else every state is contested anyway)
        with_margin = not full or self.last_delta < MARGINS_BELOW
        margin: np.ndarray | None = None
        if self.native is not None:  # (key by product position: margins gathered to it)
            top, best = self._greedy(None if full else contested, with_margin)
            margin = self.margin[self.slot_of if full else sel] if with_margin else None
        else:
            q = self.q_all(self.values_now()) if full else self._rows_q(contested)
            choice, best, margin, changed = _best_and_margin(q, self.chain.sigma[sel], with_margin)
            self.chain.choose(changed if full else contested[changed], choice[changed])
            top = float((best - x[sel]).max(initial=-np.inf))
        mine = x[sel]
        if top > 0.0:
            np.maximum(mine, best, out=mine)
            if not full:  # (a slice's view is x itself)
                x[sel] = mine
            self.moved += top
        self.key[slice(0, t) if full else contested] = (
            -np.inf if margin is None else margin + 2.0 * self.moved
        )
        self.last_delta = max(top, delta_rest)
        return self.last_delta, full

    def _rows_q(self, states: np.ndarray) -> np.ndarray:
        """Q of every action of internal states ``states`` by action (n_a, k), from x."""
        n_a = self.product.n_actions
        rows = (self.order[states][:, None] * n_a + np.arange(n_a)).ravel()
        assert self.rows is not None
        length, succ, prob = self.rows.gather(rows)
        ptr = np.zeros(rows.size + 1, dtype=succ.dtype)
        np.cumsum(length, out=ptr[1:])
        q = np.zeros(rows.size)
        values = self.values_now()
        self.kernel(rows.size, values.size, ptr, succ, prob, values, q)
        return np.ascontiguousarray(q.reshape(-1, n_a).T)

    def promising(self, tol: float) -> bool:
        """Is the guess ``x + tol`` likely to pass? F_sigma(u) <= u for u = x + tol on the
        iterated states (not capped at 1; one pass over the chain: F(u) = F_sigma(u) where
        the policy is greedy, so this is the certificate's check to first order)."""
        u = self.x.copy()
        u[: self.t] += tol
        return bool(self.chain.residual(u, self.buffer).max(initial=-np.inf) <= SLACK)

    def certify(self, tol: float) -> np.ndarray | None:
        """``u = x + tol`` (capped at 1) in product order if F(u) <= u, else None."""
        u = np.minimum(self.x[: self.t] + tol, 1.0)
        up = self.product_vector(u)
        if self.native is not None:  # F(u) by one compiled pass in product order
            p, out = self.product, self.best
            self.native.max_backup(self.by_product, p.row_ptr, p.succ, p.prob, p.n_actions, up, out)
            return up if bool((out <= up[self.by_product] + SLACK).all()) else None
        return up if bool((self.q_all(up).max(axis=0) <= u + SLACK).all()) else None


def policy_bounds(
    product: ProductMDP,
    region: np.ndarray,
    positive: np.ndarray,
    layers: np.ndarray,
    tol: float,
    max_iterations: int,
    attempts: int = 24,
) -> PolicyBounds | None:
    """Optimistic value iteration whose lower bound is driven by modified policy iteration
    (module docstring); None if scipy's compiled kernel is missing.

    ``region`` W, ``positive`` the states of positive value, ``layers`` their BFS layers back
    from W (the sweep order). Iterations count chain sweeps and improvement steps. After
    ``attempts`` failed guesses the bounds come back uncertified (``upper`` = the cold one).
    """
    matvec = kernel("csr_matvec")  # None: the layout sweeps of solve/layout.py
    if matvec is None:  # pragma: no cover - other scipy layouts
        return None
    todo = np.flatnonzero(positive & ~region)
    key = layers[todo]
    if key.size and int(key.max()) < 2**15:
        key = key.astype(np.int16)  # numpy sorts 16-bit keys stably by radix sort
    order = todo[np.argsort(key, kind="stable")]
    it = _Iteration(product, region, order, matvec)
    it.start(layers, positive)
    iterations, threshold, full, force = 0, tol, True, False
    while iterations < max_iterations and attempts > 0:
        k = min(FULL_SWEEPS if full else PARTIAL_SWEEPS, max(1, max_iterations - iterations - 1))
        moved = it.moved
        it.sweeps(k)
        delta, full = it.improve(force)
        iterations += k + 1
        force = not full and (delta <= 0.0 or it.moved == moved)  # settled: look at all states
        if full and delta <= 0.0:  # F(x) <= x: x is F's fixpoint (the value), up to rounding
            lower = it.product_vector(it.x[: it.t])
            return PolicyBounds(lower, lower.copy(), iterations, True, True)
        if delta <= threshold and it.promising(tol):
            upper = it.certify(tol)
            iterations += 1
            if upper is not None:
                return PolicyBounds(it.product_vector(it.x[: it.t]), upper, iterations, True, False)
            attempts -= 1
            threshold /= 4.0
    lower = it.product_vector(it.x[: it.t])
    return PolicyBounds(lower, positive.astype(np.float64), iterations, False, False)
