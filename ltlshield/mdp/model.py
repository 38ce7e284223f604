"""The abstract MDP as sparse arrays: the form every solver and the product consume.

Rows are state-action pairs ``r = s * n_actions + a`` in CSR layout: the successors of row r
are ``succ[row_ptr[r]:row_ptr[r+1]]`` with probabilities ``prob[...]`` (summing to 1 for a known
row). Rows with no data (``known[r]`` False) have no successors; the product treats them as
violations (unsafe) unless the caller says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class MDP:
    """A finite MDP with labelled states. Arrays are read-only by convention."""

    states: tuple[str, ...]
    actions: tuple[str, ...]
    initial: int
    label_sets: tuple[frozenset[str], ...]  # the distinct labels
    label_of: np.ndarray  # int32[n_states]: index into label_sets
    row_ptr: np.ndarray  # int64[n_states * n_actions + 1]
    succ: np.ndarray  # int32[nnz]
    prob: np.ndarray  # float64[nnz]
    known: np.ndarray  # bool[n_states * n_actions]
    # Robust mode: per-row L1 radius around ``prob`` (None = a point estimate without a
    # confidence set) -- see mdp/confidence.py and mdp/intervals.py.
    l1_radius: np.ndarray | None = None  # float64[n_states * n_actions]

    @property
    def n_states(self) -> int:
        return len(self.states)

    @property
    def n_actions(self) -> int:
        return len(self.actions)

    @property
    def n_transitions(self) -> int:
        return int(self.succ.shape[0])

    def row(self, s: int, a: int) -> int:
        return s * len(self.actions) + a

    def label(self, s: int) -> frozenset[str]:
        return self.label_sets[int(self.label_of[s])]

    def state_index(self, name: str) -> int:
        """Index of a state by name (builds a dict lazily; fine for interactive use)."""
        index: dict[str, int] | None = self.__dict__.get("_state_index")
        if index is None:
            index = {n: i for i, n in enumerate(self.states)}
            object.__setattr__(self, "_state_index", index)
        return index[name]
