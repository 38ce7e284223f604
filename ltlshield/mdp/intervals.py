"""Confidence regions for learned transition rows: an L1 ball per (s, a) (Weissman et al. 2003).

For a row with n samples from a distribution p on k outcomes, Weissman et al. show
``Pr(||p_hat - p||_1 >= eps) <= (2^k - 2) exp(-n eps^2 / 2)``. Splitting the failure
probability ``1 - c`` evenly over the m known rows (union bound) gives the per-row radius
``eps = sqrt(2/n * (ln(2^k - 2) + ln(m / (1 - c))))``, so *with probability at least c all rows
hold their true distribution inside their ball at once*. k is the size of the row's observed
support (the adversary moves mass only among successors seen in the counts or the prior);
a row with a single successor is then exact (eps = 0).
"""

from __future__ import annotations

import numpy as np


def l1_radius(n: np.ndarray, support: np.ndarray, confidence: float) -> np.ndarray:
    """Per-row L1 radius (float64, capped at 2) for ``n`` samples over ``support`` outcomes.

    Rows with ``n == 0`` get radius 2 (nothing is known); rows with ``support <= 1`` get 0.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    n = np.asarray(n, dtype=np.float64)
    k = np.asarray(support, dtype=np.float64)
    m = max(int(np.count_nonzero(n > 0)), 1)
    log_terms = np.log(m / (1.0 - confidence))
    k2 = np.maximum(k, 2.0)
    log_outcomes = k2 * np.log(2.0) + np.log1p(-(2.0 ** (1.0 - k2)))  # ln(2^k - 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        eps = np.sqrt(2.0 / n * (log_outcomes + log_terms))
    eps = np.where(n > 0, np.minimum(eps, 2.0), 2.0)
    return np.where((k <= 1) & (n > 0), 0.0, eps)
