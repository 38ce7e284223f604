"""A certified guess of the unbounded value by policy iteration on the ranked solver layout.

Value iteration on a model where graph analysis decides little converges slowly: a value is
the chance of reaching the almost-sure region W without a violation, and each sweep adds
paths with one more slip, so 1e-10 takes some 40 Gauss-Seidel sweeps over *all* actions.
The greedy policy settles much sooner (on the hard grid of ``benchmarks/bench_hard.py``
after about 12 sweeps it differs from the optimal one in under 0.1 % of the states). So:

1. ``warmup`` Gauss-Seidel sweeps from below over all actions (a sound lower bound, as in
   optimistic value iteration);
2. the greedy policy sigma of that vector, and its Markov chain P_sigma -- one row per state,
   a fifth of the transitions on a five-action model -- swept by Gauss-Seidel (in the same
   BFS-layer order) until it barely moves: the value of sigma, approximately;
3. one backup over all actions at that vector x gives every Q and hence, by linearity, the
   Bellman images of ``x - eps`` and ``x + eps`` (eps = 0.99 tol; with ``shift`` = eps P 1
   over the iterated states): if F(x - eps) >= x - eps and F(x + eps) <= x + eps, both are
   certified bounds (W's states and the states of value 0 are fixed, no end component of
   non-violating actions lies outside W, so F has a unique fixpoint there and F(l) >= l
   implies l <= V, F(u) <= u implies u >= V -- the same checks as the warm start and
   optimistic value iteration in solve/values.py); else sigma switches where some action is
   better by more than 1e-3 eps (the chain's rows rewritten in place when they fit) and step
   2 repeats, with a tighter threshold if the policy did not change -- at most ``ROUNDS``
   times, then the last iterate goes back to the caller as a warm start.

Nothing here has to be right for the result to be sound: a wrong policy or an inexact
evaluation only makes the certification fail, and then the caller goes on with plain
Gauss-Seidel sweeps from the iterate (certified the same way) and, failing that, optimistic
value iteration from the lower bound of step 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ltlshield.mdp.csr import entries_of_rows
from ltlshield.solve.layout import Iterator, Layout
from ltlshield.solve.rows import SMALL

SLACK = 1e-15  # certification checks allow this much floating-point rounding (as values.py)
WARMUP = 12  # Gauss-Seidel sweeps over all actions before the first policy
LOOSE = 0.01  # an evaluation stops at max(tol / 8, LOOSE * the last improvement)
ROUNDS = 3  # policy evaluations before handing the iterate to plain sweeps (values.py)


@dataclass(frozen=True, eq=False)
class PolicyResult:
    """Internal-order bounds; ``certified``: ``lower``/``upper`` passed the checks, else
    ``lower`` is the (sound) lower bound of the warm-up sweeps and ``upper`` the cold one.
    ``sweeps``: Gauss-Seidel sweeps over all actions plus sweeps over policy chains."""

    lower: np.ndarray
    upper: np.ndarray
    sweeps: int
    certified: bool
    guess: np.ndarray | None = None  # uncertified: the last iterate (a warm start to go on)


def policy_layout(layout: Layout, sigma: np.ndarray) -> Layout:
    """The rows ``n_actions * i + sigma[i]`` of a ranked layout as a one-action layout (same
    positions, chunks and columns): the Markov chain of the policy sigma."""
    t = layout.todo.size
    rows = np.arange(t, dtype=np.int64) * layout.n_actions + sigma
    if layout.indices.size <= SMALL:
        pos, length = entries_of_rows(layout.indptr, rows)
        indptr = np.zeros(t + 1, dtype=layout.indptr.dtype)
        np.cumsum(length, out=indptr[1:])
        indices, data = layout.indices[pos], layout.data[pos]
    else:
        import scipy.sparse as sp

        shape = (int(layout.indptr.size) - 1, layout.n_states)
        sub = sp.csr_matrix((layout.data, layout.indices, layout.indptr), shape=shape)[rows]
        indptr, indices, data = sub.indptr.astype(layout.indptr.dtype), sub.indices, sub.data
    return Layout(layout.order, layout.n_states, 1, layout.chunks, layout.fixed, indptr,
                  indices, data, layout.todo)  # fmt: skip


def patch_chain(
    chain: Layout, layout: Layout, states: np.ndarray, sigma: np.ndarray
) -> Layout | None:
    """``chain`` with the rows of the positions ``states`` switched to the actions
    ``sigma[states]`` in place -- each new row written over the old one, the rest of the old
    row's slots zeroed (a ``0.0 * x`` term leaves a row sum unchanged) -- or None when some
    new row is longer than the old one (then rebuild with ``policy_layout``). A new Layout
    object: an Iterator's record of which chunks read which must be made afresh."""
    n_a = layout.n_actions
    rows = states * n_a + sigma[states]
    start = chain.indptr[states].astype(np.int64)
    if (layout.indptr[rows + 1] - layout.indptr[rows] > chain.indptr[states + 1] - start).any():
        return None
    old, _ = entries_of_rows(chain.indptr, states)
    chain.data[old] = 0.0  # the old columns stay: valid indices, now read with weight 0
    src, length = entries_of_rows(layout.indptr, rows)
    offsets = np.cumsum(length) - length
    dst = np.arange(src.size, dtype=np.int64) + np.repeat(start - offsets, length)
    chain.indices[dst] = layout.indices[src]
    chain.data[dst] = layout.data[src]
    return Layout(chain.order, chain.n_states, 1, chain.chunks, chain.fixed, chain.indptr,
                  chain.indices, chain.data, chain.todo)  # fmt: skip


def _max_over(q: np.ndarray, n_a: int) -> np.ndarray:
    """max over each position's n_a consecutive entries of a flat array (strided)."""
    out = q[0::n_a].copy()
    for a in range(1, n_a):
        np.maximum(out, q[a::n_a], out=out)
    return out


def _improve(q: np.ndarray, n_a: int, sigma: np.ndarray, margin: float) -> tuple[np.ndarray, float]:
    """sigma switched to a maximizing action wherever one is better by more than ``margin``
    (smaller gains are rounding noise or too small to matter for the checks), and the largest
    gain (0.0: no switch)."""
    best = _max_over(q, n_a)
    current = q[np.arange(sigma.size) * n_a + sigma]
    better = best > current + margin
    if not better.any():
        return sigma, 0.0
    arg = np.argmax(q.reshape(-1, n_a)[better], axis=1)
    sigma = sigma.copy()
    sigma[better] = arg
    return sigma, float((best - current).max())


def policy_bounds(
    layout: Layout,
    lower: np.ndarray,
    upper: np.ndarray,
    tol: float,
    max_iterations: int,
    warmup: int | None = None,
    rounds: int = ROUNDS,
) -> PolicyResult:
    """Certified bounds ``|upper - lower| <= 2 tol`` on the iterated states of a ranked
    layout, from the cold ``lower``/``upper`` (product order, fixed states already at their
    values); see the module docstring."""
    n_a = layout.n_actions
    todo = layout.todo
    it = Iterator(layout)
    x = lower.copy()
    sweeps = 0
    for _ in range(min(WARMUP if warmup is None else warmup, max_iterations)):
        delta = it.gauss_seidel(x, monotone=True)
        sweeps += 1
        if delta == 0.0:  # a fixpoint from below: the (unique) value, up to rounding
            return PolicyResult(x, x.copy(), sweeps, True)
    below = x.copy()  # sound lower bound, kept for the fallback
    inside = np.zeros_like(x)
    inside[todo] = 1.0
    eps = 0.99 * tol  # bounds x -+ eps: 2 eps <= 2 tol after rounding
    shift = it.q_values(inside)  # P 1_T per row: Q(x -+ eps on T) = Q(x) -+ eps * shift
    shift *= eps
    q = it.q_values(x)  # a reused buffer (10^6 states: 48 MB)
    sigma = np.argmax(q.reshape(-1, n_a), axis=1)
    gain = float((_max_over(q, n_a) - x[todo]).max())  # how far x is from a fixpoint
    threshold = tol / 8.0
    chain_layout = policy_layout(layout, sigma)
    chain: Iterator | None = None
    for _ in range(rounds):
        if chain is None:
            chain = Iterator(chain_layout)
        while sweeps < max_iterations:
            delta = chain.gauss_seidel(x)
            sweeps += 1
            if delta <= max(threshold, LOOSE * gain):
                break
        it.q_values(x, out=q)
        xt = x[todo]
        q += shift  # Q(x + eps on the iterated states), in place (no second buffer)
        hi_ok = (_max_over(q, n_a) <= xt + eps + SLACK).all()
        q -= shift
        q -= shift  # Q(x - eps on the iterated states)
        lo_ok = (_max_over(q, n_a) >= xt - eps - SLACK).all()
        q += shift  # Q(x) again up to rounding (3 ulps: within SLACK); only _improve reads it
        if hi_ok and lo_ok:
            lo, hi = x.copy(), x.copy()
            lo[todo] = np.maximum(xt - eps, below[todo])
            hi[todo] = np.minimum(xt + eps, upper[todo])
            return PolicyResult(lo, hi, sweeps, True)
        if sweeps >= max_iterations:
            break
        new_sigma, gain = _improve(q, n_a, sigma, 1e-3 * eps)
        if gain > 0.0:
            changed = np.flatnonzero(new_sigma != sigma)
            patched = patch_chain(chain_layout, layout, changed, new_sigma)
            chain_layout = policy_layout(layout, new_sigma) if patched is None else patched
            sigma, chain = new_sigma, None
        else:
            threshold /= 16.0  # same policy: evaluate it more precisely
    return PolicyResult(below, upper, sweeps, False, x)
