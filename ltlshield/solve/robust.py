"""The robust Bellman backup: the worst distribution in an L1 ball around each row's estimate.

Within the ball ``||p - p_hat||_1 <= eps`` on the row's support, the minimizer of ``p · v``
moves mass ``min(eps/2, 1 - p_hat(low))`` onto the successor ``low`` of least value, taking it
from the successors of highest value first (Strehl & Littman 2008; UCRL2's inner problem).
Vectorized: entries are sorted by (row, value descending) with ``np.lexsort`` and the greedy
removal is a segmented cumulative sum.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ltlshield.mdp.csr import entries_of_rows


@dataclass(frozen=True, eq=False)
class RobustRows:
    """A CSR block of rows with their L1 radii (the rows a robust backup evaluates)."""

    row_ptr: np.ndarray  # int64[m + 1]
    succ: np.ndarray  # int32[k]
    prob: np.ndarray  # float64[k]
    radius: np.ndarray  # float64[m]
    row_of_entry: np.ndarray  # int64[k]

    @staticmethod
    def select(
        row_ptr: np.ndarray,
        succ: np.ndarray,
        prob: np.ndarray,
        radius: np.ndarray,
        rows: np.ndarray,
    ) -> RobustRows:
        """The sub-block of the given rows (in that order)."""
        idx, length = entries_of_rows(row_ptr, rows)
        ptr = np.zeros(rows.size + 1, dtype=np.int64)
        np.cumsum(length, out=ptr[1:])
        return RobustRows(
            ptr, succ[idx], prob[idx], radius[rows],
            np.repeat(np.arange(rows.size, dtype=np.int64), length),
        )  # fmt: skip

    def backup(self, values: np.ndarray) -> np.ndarray:
        """min over the ball of Σ p(s') values[s'] for every row (0 for empty rows)."""
        m = self.row_ptr.shape[0] - 1
        v = values[self.succ]
        nominal = np.bincount(self.row_of_entry, weights=self.prob * v, minlength=m)
        if not v.size:
            return nominal
        order = np.lexsort((-v, self.row_of_entry))
        ps, vs = self.prob[order], v[order]
        nonempty = self.row_ptr[1:] > self.row_ptr[:-1]
        first = self.row_ptr[:-1][nonempty]
        last = self.row_ptr[1:][nonempty] - 1
        before = np.cumsum(ps) - ps  # mass before each entry, from the global start
        excl = before - np.repeat(before[first], last - first + 1)  # ... from its row's start
        budget = np.zeros(m)
        budget[nonempty] = np.minimum(self.radius[nonempty] / 2.0, 1.0 - ps[last])
        low = np.zeros(m)
        low[nonempty] = vs[last]
        rows = self.row_of_entry  # entries stay grouped by row after the lexsort
        removed = np.clip(budget[rows] - excl, 0.0, ps)
        removed[last] = 0.0
        loss = np.bincount(rows, weights=removed * (vs - low[rows]), minlength=m)
        return np.maximum(nominal - loss, 0.0)
