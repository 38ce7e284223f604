"""The abstract MDP as sparse arrays: the form every solver and the product consume.

Rows are state-action pairs ``r = s * n_actions + a`` in CSR layout: the successors of row r
are ``succ[row_ptr[r]:row_ptr[r+1]]`` with probabilities ``prob[...]`` (summing to 1 for a known
row). Rows with no data (``known[r]`` False) have no successors; the product treats them as
violations (unsafe) unless the caller says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ltlshield.mdp.space import StateSpace

__all__ = ["MDP"]


@dataclass(frozen=True, eq=False)
class MDP(StateSpace):
    """A finite MDP with labelled states. Arrays are read-only by convention.

    The state space (states, actions, initial, labels and their accessors ``n_states``,
    ``label(s)``, ``labels_dict()``, ``state_index(name)``) is the ``StateSpace`` it shares
    with ``Counts``; the transitions are CSR arrays over the state-action rows.

    Examples
    --------
    >>> from ltlshield.mdp.estimate import mdp_from_transitions
    >>> mdp = mdp_from_transitions(["s0", "s1"], ["go"], "s0", {"s1": ["bomb"]},
    ...                            [("s0", "go", "s1", 0.25), ("s0", "go", "s0", 0.75)])
    >>> mdp.n_states, mdp.n_transitions, mdp.known.tolist()
    (2, 2, [True, False])
    >>> r = mdp.row(0, 0)
    >>> mdp.succ[mdp.row_ptr[r]:mdp.row_ptr[r + 1]].tolist(), mdp.prob[:2].tolist()
    ([0, 1], [0.75, 0.25])
    """

    row_ptr: np.ndarray  # int64[n_states * n_actions + 1]
    succ: np.ndarray  # int32[nnz]
    prob: np.ndarray  # float64[nnz]
    known: np.ndarray  # bool[n_states * n_actions]
    # Robust mode: per-row L1 radius around ``prob`` (None = a point estimate without a
    # confidence set) -- see mdp/confidence.py and mdp/intervals.py.
    l1_radius: np.ndarray | None = None  # float64[n_states * n_actions]

    @property
    def n_transitions(self) -> int:
        return int(self.succ.shape[0])

    def row(self, s: int, a: int) -> int:
        """The row index of (state ``s``, action ``a``): ``s * n_actions + a``."""
        return s * len(self.actions) + a
