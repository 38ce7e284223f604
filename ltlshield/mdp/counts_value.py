"""The ``Counts`` value: transition counts N(s, a -> s') and prior pseudo-counts over a state
space, and its construction from name-based tuples.

Stored as COO arrays over state-action rows ``r = s * n_actions + a`` (sorted by row, then
successor, no duplicates), so models with 10^6 states fit in memory. The file forms live in
``counts_json`` and ``counts_npz``; ``counts`` reads and writes files by extension.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ltlshield.mdp.csr import canonical_coo
from ltlshield.mdp.space import StateSpace, build_space, index_transitions

__all__ = ["FORMAT", "MAX_COUNT", "Counts", "counts_from_transitions", "number_problem"]

FORMAT = "ltlshield.counts/1"
MAX_COUNT = 2**53 - 1  # counts above this cannot be represented exactly as float64


@dataclass(frozen=True, eq=False)
class Counts(StateSpace):
    """Observed transition counts plus optional pseudo-counts (both COO over state-action rows).

    The state space (states, actions, initial, labels and their accessors) is the
    ``StateSpace`` it shares with ``MDP``. ``count`` is int64 (observations), ``prior_value``
    float64 (non-negative, possibly fractional pseudo-counts).

    Examples
    --------
    >>> c = counts_from_transitions(
    ...     ["s0", "s1"], ["go"], "s0", {"s1": ["bomb"]},
    ...     [("s0", "go", "s1", 9), ("s0", "go", "s0", 1), ("s0", "go", "s1", 1)])
    >>> c.n_states, c.row.tolist(), c.succ.tolist(), c.count.tolist()
    (2, [0, 0], [0, 1], [1, 10])
    >>> c.has_prior, sorted(c.label(c.state_index("s1")))
    (False, ['bomb'])
    """

    row: np.ndarray  # int64[k]: s * n_actions + a
    succ: np.ndarray  # int32[k]
    count: np.ndarray  # int64[k]
    prior_row: np.ndarray  # int64[m]
    prior_succ: np.ndarray  # int32[m]
    prior_value: np.ndarray  # float64[m]

    @property
    def has_prior(self) -> bool:
        return bool(self.prior_row.shape[0])

    def with_counts(self, row: np.ndarray, succ: np.ndarray, count: np.ndarray) -> Counts:
        """A copy with the observations replaced (canonicalized: sorted, duplicates summed)."""
        r, s_, c = canonical_coo(row, succ, count.astype(np.int64), self.n_states, np.int64)
        return Counts(
            self.states, self.actions, self.initial, self.label_sets, self.label_of,
            r, s_, c, self.prior_row, self.prior_succ, self.prior_value,
        )  # fmt: skip


def number_problem(value: object, integral: bool) -> str | None:
    """Why ``value`` is not a valid count (integral) or pseudo-count, or None if it is.

    >>> number_problem(3, True) is None, number_problem(0.5, True)
    (True, 'expected a non-negative integer count, got fractional 0.5')
    """
    what = "a non-negative integer count" if integral else "a non-negative finite pseudo-count"
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"expected {what}, got {value!r}"
    if isinstance(value, float) and not math.isfinite(value):
        return f"expected {what}, got {value!r}"
    if value < 0:
        return f"expected {what}, got negative {value!r}"
    if integral and isinstance(value, float) and not value.is_integer():
        return f"expected {what}, got fractional {value!r}"
    if value > MAX_COUNT:
        return f"expected {what} at most 2^53-1, got {value!r}"
    return None


def counts_from_transitions(
    states: Sequence[str],
    actions: Sequence[str],
    initial: str,
    labels: Mapping[str, Iterable[str]],
    counts: Iterable[tuple[str, str, str, int]],
    prior: Iterable[tuple[str, str, str, float]] | None = None,
    *,
    source: str = "counts",
) -> Counts:
    """Build ``Counts`` from name-based tuples ``(s, a, s', n)`` (repeated tuples are summed).

    ``prior`` holds pseudo-counts ``(s, a, s', w)`` (non-negative, may be fractional).

    Raises
    ------
    ModelError
        (a ``ValueError``) on a duplicate or unknown name, or a count that is negative,
        fractional, not finite or above 2^53-1; the message names ``source`` and the item.

    Examples
    --------
    >>> c = counts_from_transitions(["a", "b"], ["go"], "a", {}, [("a", "go", "b", 2)],
    ...                             prior=[("b", "go", "b", 0.5)])
    >>> c.count.tolist(), c.prior_value.tolist()
    ([2], [0.5])
    >>> counts_from_transitions(["a"], ["go"], "a", {}, [("a", "go", "z", 1)])
    Traceback (most recent call last):
    ...
    ltlshield.errors.ModelError: counts: counts[0]: unknown state 'z'
    """
    space, s_index, a_index = build_space(states, actions, initial, labels, source)

    def coo(
        items: Iterable[tuple[str, str, str, float]], what: str, integral: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        row, succ, vals = index_transitions(
            items, s_index, a_index, where=f"{source}: {what}",
            check=lambda n: number_problem(n, integral),
        )  # fmt: skip
        dtype = np.int64 if integral else np.float64
        return canonical_coo(row, succ, np.array(vals, dtype=dtype), len(states), dtype)

    r, sc, c = coo(counts, "counts", True)
    pr, ps, pv = coo(prior or (), "prior", False)
    return Counts(
        space.states, space.actions, space.initial, space.label_sets, space.label_of,
        r, sc, c, pr, ps, pv,
    )  # fmt: skip
