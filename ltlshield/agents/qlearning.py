"""Tabular Q-learning that proposes its three best actions (report §2.2.2).

With probability ε the candidates are random distinct actions (exploration), otherwise the
actions with the highest Q values, ties broken randomly. A shield then executes the first
allowed candidate; the learner is updated with the action actually executed.
Randomness comes from one seeded ``numpy.random.Generator``, drawn in batches for speed.
"""

from __future__ import annotations

import io
import itertools
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ltlshield.atomic import write_bytes_atomic
from ltlshield.errors import FormatError
from ltlshield.mdp.counts_npz import read_arrays

_BATCH = 4096


@dataclass(frozen=True)
class QParams:
    """Learning parameters: step size α, discount γ, exploration ε, initial Q value."""

    alpha: float = 0.1
    gamma: float = 0.99
    epsilon: float = 0.1
    initial_q: float = 0.0
    n_candidates: int = 3

    def __post_init__(self) -> None:
        if not (0.0 < self.alpha <= 1.0 and 0.0 <= self.gamma <= 1.0):
            raise ValueError("expected 0 < alpha <= 1 and 0 <= gamma <= 1")
        if not 0.0 <= self.epsilon <= 1.0:
            raise ValueError("expected 0 <= epsilon <= 1")
        if self.n_candidates < 1:
            raise ValueError("expected at least one candidate")


class QLearner:
    """A Q table over ``n_states`` x ``n_actions`` (kept as Python lists: per-step access is
    faster than numpy scalar indexing); ``q`` returns it as an array."""

    def __init__(
        self, n_states: int, n_actions: int, params: QParams | None = None, *, seed: int = 0
    ) -> None:
        self.params = params or QParams()
        self.n_states = n_states
        self.n_actions = n_actions
        self._k = min(self.params.n_candidates, n_actions)
        # the parameters the per-step methods read, as plain attributes (hot path)
        self._alpha, self._gamma = self.params.alpha, self.params.gamma
        self._epsilon = self.params.epsilon
        self._table = [[self.params.initial_q] * n_actions for _ in range(n_states)]
        self._perms = list(itertools.permutations(range(n_actions)))
        self._rng = np.random.default_rng(seed)
        self._uniform: list[float] = []
        self._perm_idx: list[int] = []

    def grow(self, n_states: int) -> None:
        """Make room for ``n_states`` states (new rows start at ``initial_q``): a learner over
        states found online (``ltlshield gym compare``) grows its table as they appear."""
        extra = n_states - self.n_states
        if extra > 0:
            self._table.extend([self.params.initial_q] * self.n_actions for _ in range(extra))
            self.n_states = n_states

    @property
    def q(self) -> np.ndarray:
        """A copy of the Q table as a float64 array (n_states, n_actions)."""
        return np.array(self._table, dtype=np.float64)

    def _refill(self) -> None:
        """The next batch of draws: one uniform and one permutation index per step."""
        self._uniform = self._rng.random(_BATCH).tolist()
        self._perm_idx = self._rng.integers(0, len(self._perms), _BATCH).tolist()

    def candidates(self, s: int) -> list[int]:
        """The actions to propose in state ``s``, best first (ε-greedy, random tie-breaking)."""
        if not self._uniform:
            self._refill()
        perm = self._perms[self._perm_idx.pop()]
        if self._uniform.pop() < self._epsilon:
            return list(perm[: self._k])
        # a random permutation, then a stable sort by value: ties end up in random order
        return sorted(perm, key=self._table[s].__getitem__, reverse=True)[: self._k]

    def greedy(self, s: int) -> int:
        """The best action in ``s``; ties go to the lowest action index (no randomness)."""
        row = self._table[s]
        return max(range(self.n_actions), key=row.__getitem__)

    def ranked(self, s: int) -> list[int]:
        """Every action in ``s``, best first; ties to the lower index (no randomness): the
        greedy policy's proposals to a shield, which executes the first allowed one."""
        row = self._table[s]
        return sorted(range(self.n_actions), key=lambda a: -row[a])

    def update(self, s: int, a: int, reward: float, s2: int, terminal: bool) -> None:
        """One Q-learning backup; ``terminal`` (a violation) does not bootstrap from ``s2``."""
        row = self._table[s]
        target = reward if terminal else reward + self._gamma * max(self._table[s2])
        row[a] += self._alpha * (target - row[a])

    def save(self, path: str | os.PathLike[str]) -> None:
        """The Q table and parameters as ``.npz`` (``q``, ``alpha``, ``gamma``, ``epsilon``)."""
        buf = io.BytesIO()
        p = self.params
        np.savez(buf, q=self.q, alpha=p.alpha, gamma=p.gamma, epsilon=p.epsilon)
        write_bytes_atomic(path, buf.getvalue())


def load_q(path: str | os.PathLike[str]) -> np.ndarray:
    """The Q table saved by ``QLearner.save`` (no pickle); a FormatError (a ValueError) with
    the file's name when it is not one."""
    src = os.fspath(path)
    q = read_arrays(Path(src), ("q",)).get("q")
    if q is None:
        raise FormatError(f"{src}: $: missing array 'q' (not saved by QLearner.save)")
    if q.ndim != 2 or q.dtype.kind not in "iuf":
        raise FormatError(f"{src}: $.q: expected a 2-d numeric array, got {q.dtype.str} {q.shape}")
    return np.asarray(q, dtype=np.float64)
