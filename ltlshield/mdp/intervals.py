"""Confidence sets for learned transition rows: how far the truth may be from the counts.

Two bounds, both holding for *all rows at once* with probability at least ``confidence``
(the failure probability ``1 - c`` is split evenly over the m rows with observations, a
union bound; rows without observations need no share, their set is "anything"):

* ``l1_radius`` -- Weissman et al. (2003): for n samples from a distribution p on k outcomes,
  ``Pr(||p_hat - p||_1 >= eps) <= (2^k - 2) exp(-n eps^2 / 2)``, so
  ``eps = sqrt(2/n * (ln(2^k - 2) + ln(m / (1 - c))))``. k must be the number of outcomes
  the true distribution may have (the known or user-given set of possible successors), not
  the number seen: with k = seen, a successor never seen would have probability 0 for sure.
* ``unseen_lower_bound`` -- for an unknown, possibly unbounded set of outcomes: a lower bound
  L(N) on the probability of every outcome seen N times out of n, such that with probability
  at least ``1 - delta`` *every* outcome (seen or not) has ``p(x) >= L(N(x))``. The mass
  ``1 - sum_x L(N(x))`` is then an upper bound on everything not accounted for -- the missing
  mass of never-seen outcomes included -- and a robust solver gives it to the worst successor.

The second bound is a probability-weighted union bound. Let
``L(N) = inf {q : P(Bin(n, q) >= N) > delta * q}``. L is non-decreasing in N, so for an
outcome of probability q the bad event ``L(N(x)) > q`` is ``N(x) >= N*`` for the least N* with
``L(N*) > q``, and by the definition of the infimum ``P(Bin(n, q) >= N*) <= delta * q``.
Summing over all outcomes, ``P(some x has p(x) < L(N(x))) <= delta * sum_x p(x) = delta``:
no union over a number of outcomes, so it holds when their number is unknown or infinite.
``g(q) = P(Bin(n, q) >= N) / q`` is the running average of a unimodal Beta-shaped density, so it
rises then falls, and ``g(1) = 1 > delta``: ``{q : g(q) > delta}`` is an interval (L, 1] and
bisection finds L. An outcome seen all n times gets ``L = delta^(1 / (n - 1))``; one seen once
gets 0 (a single sight proves nothing at this level). Compare the Good--Turing estimate of
the missing mass (N_1 / n) with the McAllester--Schapire or Berend--Kontorovich deviation term:
that term is of order sqrt(ln(1/delta) / n) (above 0.25 for n < 1000 at delta = 0.05), while
the dominant successor of a learned row -- the usual case in an abstraction -- gets a bound of
order ln(1/delta) / n here.

Both bounds take n as fixed: they are statements about a data set whose per-row sample sizes
do not depend on the outcomes of that row (see docs/solver.md, "What the robust bound
guarantees").
"""

from __future__ import annotations

import numpy as np


def _check_confidence(confidence: float) -> None:
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")


def row_delta(n: np.ndarray, confidence: float) -> float:
    """The failure probability of each row with data: ``(1 - c) / m`` (union over m rows)."""
    _check_confidence(confidence)
    m = max(int(np.count_nonzero(np.asarray(n) > 0)), 1)
    return (1.0 - confidence) / m


def l1_radius(n: np.ndarray, support: np.ndarray, confidence: float) -> np.ndarray:
    """Per-row Weissman L1 radius (float64, capped at 2) for ``n`` samples on ``support`` outcomes.

    ``support`` is the number of outcomes the row's true distribution may have. Rows with
    ``n == 0`` get radius 2 (nothing is known); rows with ``support <= 1`` get 0.

    Examples
    --------
    >>> import numpy as np
    >>> l1_radius(np.array([0, 10, 100]), np.array([2, 2, 3]), 0.95).round(3).tolist()
    [2.0, 0.936, 0.331]
    """
    n = np.asarray(n, dtype=np.float64)
    k = np.asarray(support, dtype=np.float64)
    log_terms = -np.log(row_delta(n, confidence))
    k2 = np.maximum(k, 2.0)
    log_outcomes = k2 * np.log(2.0) + np.log1p(-(2.0 ** (1.0 - k2)))  # ln(2^k - 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        eps = np.sqrt(2.0 / n * (log_outcomes + log_terms))
    eps = np.where(n > 0, np.minimum(eps, 2.0), 2.0)
    return np.where((k <= 1) & (n > 0), 0.0, eps)


def unseen_lower_bound(
    count: np.ndarray, n: np.ndarray, delta: float | np.ndarray, iterations: int = 60
) -> np.ndarray:
    """``L(N) = inf {q : P(Bin(n, q) >= N) > delta q}`` per entry (float64, vectorized).

    ``count`` (N) and ``n`` are integer arrays of the same shape (``0 <= N <= n``); ``delta``
    in (0, 1) is the row's failure probability (a scalar or one per entry). Bisection keeps
    the lower end of the bracket, so the result is never above the exact infimum; it is also
    capped at N / n (it is below it anyway whenever ``delta < 1/2``, as P(Bin(n, N/n) >= N)
    is at least 1/2).
    """
    k = np.asarray(count, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    d = np.broadcast_to(np.asarray(delta, dtype=np.float64), k.shape)
    if ((k < 0) | (k > n)).any():
        raise ValueError("unseen_lower_bound: counts must satisfy 0 <= N <= n")
    if ((d <= 0) | (d >= 1)).any():
        raise ValueError("unseen_lower_bound: delta must be in (0, 1)")
    active = k >= 2  # N = 0 or 1: g(q) >= 1 > delta for every q, so L = 0
    lo = np.zeros(k.shape)
    if active.any():
        from scipy.special import betainc  # lazy: scipy.special costs ~0.5 s to import

        ka, na, da = k[active], n[active], d[active]
        a, b = np.zeros(ka.shape), ka / na
        for _ in range(iterations):
            mid = (a + b) / 2.0
            above = betainc(ka, na - ka + 1.0, mid) > da * mid  # P(Bin(n, mid) >= N) > delta mid
            b = np.where(above, mid, b)
            a = np.where(above, a, mid)
        lo[active] = a
    return np.minimum(lo, np.where(n > 0, k / np.maximum(n, 1.0), 0.0))
