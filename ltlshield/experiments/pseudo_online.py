"""An ``OnlineShield`` whose observations come from a pseudo-count store.

The store (``mdp.pseudocounts.KernelPseudoCounts``) receives every recorded transition and
answers each row with float pseudo-counts; they replace the plain observation counts in the
estimate (Eq. 7: prior + pseudo-counts) used by re-synthesis and by the value check. Rows the
store reports as changed (a whole kernel neighbourhood per observation) count as new data.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ltlshield.errors import ModelError
from ltlshield.mdp.counts import Counts
from ltlshield.online import OnlineShield


class PseudoCountShield(OnlineShield):
    """``OnlineShield`` with ``store`` in place of its plain counts (see the module doc)."""

    store: Any

    def record(self, s: str, a: str, s2: str) -> None:
        if s not in self._s_index or s2 not in self._s_index or a not in self._a_index:
            raise ModelError(f"record: unknown state or action in {(s, a, s2)!r}")
        self.store.record(s, a, s2)
        n_a = len(self.actions)
        for s_row, a_row in self.store.take_changed():
            i = self._s_index.get(s_row)
            if i is None:
                continue
            r = i * n_a + self._a_index[a_row]
            self._dirty.add(r)
        r0 = self._s_index[s] * n_a + self._a_index[a]
        self._since[r0] += 1
        self.observations += 1

    def _row_weights(self, r: int) -> dict[int, float]:
        weights = dict(self._prior_rows[r])
        n_a = len(self.actions)
        s, a = self.states[r // n_a], self.actions[r % n_a]
        for s2, w in self.store.row(s, a).items():
            j = self._s_index.get(s2)
            if j is not None and w > 0:
                weights[j] = weights.get(j, 0.0) + w
        return weights

    def counts(self) -> Counts:
        """Prior and pseudo-counts together as the ``prior`` of a ``Counts`` value (they are
        floats); the observation arrays stay empty."""
        from ltlshield.mdp.counts import canonical_coo

        n_s = len(self.states)
        items = [
            (r, j, w) for r in range(len(self._prior_rows)) for j, w in self._row_weights(r).items()
        ]
        e = np.zeros(0, dtype=np.int64)
        if items:
            rr, jj, vv = zip(*items, strict=True)
            pr, pj, pv = canonical_coo(
                np.array(rr, np.int64),
                np.array(jj, np.int64),
                np.array(vv, np.float64),
                n_s,
                np.float64,
            )
        else:
            pr, pj, pv = e, e.astype(np.int32), np.zeros(0)
        p = self.prior
        return Counts(
            p.states,
            p.actions,
            p.initial,
            p.label_sets,
            p.label_of,
            e,
            e.astype(np.int32),
            e.copy(),
            pr,
            pj.astype(np.int32),
            pv,
        )


def pseudo_count_shield(spec: Any, prior: Counts, store: Any, **kw: Any) -> OnlineShield:
    """An online shield learning from ``store``'s pseudo-counts (``OnlineShield``'s keywords)."""
    cls = PseudoCountShield
    shield = cls.__new__(cls)
    shield.store = store
    OnlineShield.__init__(shield, spec, prior, **kw)
    return shield
