"""Bellman sweeps that skip converged states: once few values still change, only the
predecessors of the states that changed are recomputed.

V_{k+1}(p) can differ from V_k(p) only if some successor of p changed in sweep k, so when the
changed set is small (a few percent of the states) the next sweep gathers those states'
predecessor rows over the reverse graph and recomputes just them. The arithmetic (the same
products summed in the same order as scipy's CSR mat-vec) gives the same floating-point
values as a full sweep.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ltlshield.mdp.csr import distinct, entries_of_rows
from ltlshield.product import ProductMDP
from ltlshield.solve.rows import gather, reverse_graph


class Sweeper:
    """Jacobi sweeps ``values -> step(values)`` over the states ``todo`` (others stay fixed).

    ``step`` is the full update; ``local=False`` (robust backups) always uses it.
    """

    def __init__(
        self,
        product: ProductMDP,
        todo: np.ndarray,
        step: Callable[[np.ndarray], np.ndarray],
        *,
        local: bool = True,
        max_fraction: float = 0.04,
        reverse: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        self.product = product
        self.step = step
        self.local = local
        self.max_fraction = max_fraction
        self.is_todo = np.zeros(product.n_states, dtype=bool)
        self.is_todo[todo] = True
        self.changed: np.ndarray | None = None  # states changed by the last sweep
        self._reverse = reverse

    def __call__(self, values: np.ndarray, *, monotone: bool = False) -> np.ndarray:
        """The next iterate (a new array); ``monotone`` keeps max(step(values), values)."""
        states = self._affected()
        if states is None:
            new = self.step(values)
            if monotone:
                np.maximum(new, values, out=new)
            self.changed = np.flatnonzero(new != values)
            return new
        vals = self._update(states, values)
        if monotone:
            np.maximum(vals, values[states], out=vals)
        diff = vals != values[states]
        self.changed = states[diff]
        new = values.copy()
        new[self.changed] = vals[diff]
        return new

    def _affected(self) -> np.ndarray | None:
        """States whose value may change in the next sweep, or None for a full sweep."""
        p = self.product
        changed = self.changed
        if not self.local or changed is None or changed.size > self.max_fraction * p.n_states:
            return None
        if self._reverse is None:
            self._reverse = reverse_graph(p)
        rows = gather(self._reverse[0], self._reverse[1], changed)
        if rows.size > 2 * self.max_fraction * p.n_states * p.n_actions:
            return None
        states = distinct(rows // p.n_actions)
        return states[self.is_todo[states]]

    def _update(self, states: np.ndarray, values: np.ndarray) -> np.ndarray:
        p = self.product
        n_a = p.n_actions
        rows = (states.astype(np.int64)[:, None] * n_a + np.arange(n_a)).ravel()
        pos, length = entries_of_rows(p.row_ptr, rows)
        contrib = p.prob[pos] * values[p.succ[pos]]
        owner = np.repeat(np.arange(rows.size, dtype=np.int64), length)
        q = np.bincount(owner, weights=contrib, minlength=rows.size).astype(np.float64, copy=False)
        out = q[0::n_a].copy()
        for a in range(1, n_a):
            np.maximum(out, q[a::n_a], out=out)
        return out
