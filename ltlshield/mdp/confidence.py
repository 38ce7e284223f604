"""Robust models from counts: each row's confidence set under one of three support assumptions.

``estimate(counts, confidence=c, support=...)`` delegates here. The confidence set of a row is
built from its *observations only*; prior pseudo-counts shape the point estimate (the centre)
but are not samples, so they never shrink the set (docs/solver.md, "What the robust bound
guarantees"):

* ``support="observed"`` -- the transition graph is known: the true successors of a row are
  those seen in its counts or named by its prior. L1 ball (Weissman) with k = that number,
  radius from the n observations plus the L1 distance between the prior-shaped centre and
  the empirical frequencies (so a wrong prior widens the ball instead of breaking it).
* ``support=<possible successors>`` -- a callable ``(state, action) -> iterable of state
  names`` or a mapping ``{(state, action): names}`` (e.g. an abstraction's neighbours): the
  same ball with k = the number of possible successors; those never seen enter the row with
  probability 0, so the worst case may move mass onto them.
* ``support="unknown"`` -- nothing is known about the successors: every outcome seen N times
  in n gets the lower bound L(N) of ``mdp/intervals.unseen_lower_bound`` and the rest of the
  row's mass goes to an extra absorbing state ``UNSEEN`` with no known rows (a violation).
  The sink has the least value for every value vector, so this one MDP *is* the worst case:
  its l1_radius is 0 and plain and robust solving agree on it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from typing import Union

import numpy as np

from ltlshield.errors import ModelError
from ltlshield.mdp.counts import Counts
from ltlshield.mdp.csr import row_pointer
from ltlshield.mdp.intervals import l1_radius, row_delta, unseen_lower_bound
from ltlshield.mdp.model import MDP

UNSEEN = "<unseen>"  # the absorbing MDP state of support="unknown": where unseen mass goes
SUPPORTS = ("observed", "unknown")

PossibleSuccessors = Union[  # noqa: UP007 (a runtime alias, kept readable)
    Callable[[str, str], Iterable[str]], Mapping[tuple[str, str], Iterable[str]]
]
SupportArg = Union[str, PossibleSuccessors]  # noqa: UP007


def support_kind(support: object) -> str:
    """ "observed", "unknown" or "possible" (a callable or mapping); ValueError otherwise."""
    if isinstance(support, str):
        if support not in SUPPORTS:
            raise ValueError(
                f"support must be 'observed', 'unknown' or a function/mapping of possible "
                f"successors, got {support!r}"
            )
        return support
    if callable(support) or isinstance(support, Mapping):
        return "possible"
    raise TypeError(
        f"support must be 'observed', 'unknown' or a function/mapping (state, action) -> "
        f"possible successors, got {type(support).__name__}"
    )


def observations(counts: Counts) -> np.ndarray:
    """float64 per MDP row: the number of real observations (pseudo-counts excluded)."""
    n_rows = counts.n_states * counts.n_actions
    return np.bincount(counts.row, weights=counts.count.astype(np.float64), minlength=n_rows)


def _keys(row: np.ndarray, succ: np.ndarray, n_states: int) -> np.ndarray:
    return np.asarray(row, dtype=np.int64) * max(n_states, 1) + np.asarray(succ, dtype=np.int64)


def robust_model(
    counts: Counts,
    row: np.ndarray,
    succ: np.ndarray,
    prob: np.ndarray,
    known: np.ndarray,
    confidence: float,
    support: SupportArg,
) -> MDP:
    """The MDP with the confidence set of every row (COO point estimate ``row, succ, prob``)."""
    kind = support_kind(support)
    if kind == "unknown":
        return _unseen_model(counts, confidence)
    if kind == "possible":
        row, succ, prob = _with_possible(counts, row, succ, prob, known, support)  # type: ignore[arg-type]
    n_rows = counts.n_states * counts.n_actions
    row_ptr = row_pointer(row, n_rows)
    n_obs = observations(counts)
    eps = l1_radius(n_obs, np.diff(row_ptr), confidence)
    radius = np.where(
        n_obs > 0, np.minimum(eps + _prior_shift(counts, row, succ, prob, n_obs), 2.0), 2.0
    )
    return _mdp(counts, row_ptr, succ, prob, known, radius)


def _mdp(
    counts: Counts,
    row_ptr: np.ndarray,
    succ: np.ndarray,
    prob: np.ndarray,
    known: np.ndarray,
    radius: np.ndarray,
    states: tuple[str, ...] | None = None,
    label_sets: tuple[frozenset[str], ...] | None = None,
    label_of: np.ndarray | None = None,
) -> MDP:
    return MDP(
        states=counts.states if states is None else states,
        actions=counts.actions,
        initial=counts.initial,
        label_sets=counts.label_sets if label_sets is None else label_sets,
        label_of=counts.label_of if label_of is None else label_of,
        row_ptr=row_ptr,
        succ=np.asarray(succ, dtype=np.int32),
        prob=prob,
        known=known,
        l1_radius=radius,
    )


def _prior_shift(
    counts: Counts, row: np.ndarray, succ: np.ndarray, prob: np.ndarray, n_obs: np.ndarray
) -> np.ndarray:
    """Per row, ||centre - empirical||_1: how far the prior moved the point estimate."""
    n_rows = n_obs.shape[0]
    if not counts.has_prior:
        return np.zeros(n_rows)
    key = _keys(row, succ, counts.n_states)
    pos = np.searchsorted(key, _keys(counts.row, counts.succ, counts.n_states))
    empirical = np.zeros(prob.shape)
    empirical[pos] = counts.count / n_obs[counts.row]
    return np.bincount(row, weights=np.abs(prob - empirical), minlength=n_rows)


def _possible_names(support: PossibleSuccessors, s: str, a: str) -> Iterable[str]:
    if isinstance(support, Mapping):
        return support.get((s, a), ())
    return support(s, a)


def _with_possible(
    counts: Counts,
    row: np.ndarray,
    succ: np.ndarray,
    prob: np.ndarray,
    known: np.ndarray,
    support: PossibleSuccessors,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The known rows extended by their possible successors (probability 0 where unseen).

    A successor seen in the counts or the prior but not declared possible is a ModelError:
    the user's claim is contradicted by the data.
    """
    index = {name: i for i, name in enumerate(counts.states)}
    n_a = counts.n_actions
    add_row: list[int] = []
    add_succ: list[int] = []
    for r in np.flatnonzero(known).tolist():
        s, a = counts.states[r // n_a], counts.actions[r % n_a]
        for name in _possible_names(support, s, a):
            j = index.get(str(name))
            if j is None:
                raise ModelError(
                    f"support: possible successor {name!r} of ({s!r}, {a!r}) is not an MDP state"
                )
            add_row.append(r)
            add_succ.append(j)
    n_s = counts.n_states
    key = _keys(row, succ, n_s)
    extra = _keys(np.array(add_row, dtype=np.int64), np.array(add_succ, dtype=np.int64), n_s)
    declared = np.unique(extra)
    outside = ~np.isin(key, declared)
    if outside.any():
        e = int(np.flatnonzero(outside)[0])
        si, ai = divmod(int(row[e]), n_a)
        raise ModelError(
            f"support: ({counts.states[si]!r}, {counts.actions[ai]!r}) led to "
            f"{counts.states[int(succ[e])]!r}, which is not among its possible successors"
        )
    all_keys = np.union1d(key, declared)
    new_prob = np.zeros(all_keys.shape)
    new_prob[np.searchsorted(all_keys, key)] = prob
    return all_keys // max(n_s, 1), all_keys % max(n_s, 1), new_prob


def _unseen_model(counts: Counts, confidence: float) -> MDP:
    """support="unknown": lower bounds on the observed successors, the rest to ``UNSEEN``."""
    if UNSEEN in counts.states:
        raise ModelError(f"support='unknown' adds a state {UNSEEN!r}; the model already has one")
    n_s, n_a = counts.n_states, counts.n_actions
    n_rows = n_s * n_a
    n_obs = observations(counts)
    row = counts.row.astype(np.int64)
    lower = unseen_lower_bound(counts.count, n_obs[row], row_delta(n_obs, confidence))
    rest = np.maximum(1.0 - np.bincount(row, weights=lower, minlength=n_rows), 0.0)
    # rows known only from the prior carry no evidence: all their mass is unseen
    has_data = (n_obs > 0) | np.isin(np.arange(n_rows), counts.prior_row)
    sink_rows = np.flatnonzero(has_data & (rest > 0))
    keep = lower > 0
    all_row = np.concatenate([row[keep], sink_rows])
    all_succ = np.concatenate([counts.succ[keep].astype(np.int64), np.full(sink_rows.size, n_s)])
    all_prob = np.concatenate([lower[keep], rest[sink_rows]])
    order = np.lexsort((all_succ, all_row))
    row_ptr = row_pointer(all_row[order], n_rows + n_a)  # the sink's rows are empty (unknown)
    known = np.zeros(n_rows + n_a, dtype=bool)
    known[:n_rows] = has_data
    label_sets = counts.label_sets
    if frozenset() in label_sets:
        empty = label_sets.index(frozenset())
    else:
        empty, label_sets = len(label_sets), (*label_sets, frozenset())
    label_of = np.concatenate([counts.label_of, np.array([empty], dtype=np.int32)])
    return _mdp(
        counts, row_ptr, all_succ[order], all_prob[order], known, np.zeros(n_rows + n_a),
        (*counts.states, UNSEEN), label_sets, label_of,
    )  # fmt: skip


_ASSUMES = {
    "observed": "every successor of positive probability was seen in the counts or named by "
    "the prior (the transition graph is known)",
    "possible": "the true successors of each row are among the possible successors given",
    "unknown": "nothing about unseen successors (their mass counts as a violation)",
}


def guarantee_text(
    confidence: float | None, support: str | None, horizon: int | None, delta: float | None
) -> list[str]:
    """What a shield's values mean, in lines for ``ltlshield show`` (docs/solver.md)."""
    steps = "the unbounded horizon" if horizon is None else f"the next {horizon} steps"
    if confidence is None:
        return [
            "guarantee: none beyond the model -- values are safety probabilities of the point "
            "estimate (exact only if the model is the true one)"
        ]
    kind = support or "observed"
    lines = [
        f"guarantee: with probability >= {confidence:g} over the counts, every value is a lower "
        f"bound of the true probability of no violation in {steps} (all states and actions "
        "at once: union bound over the rows with observations)",
        f"  assumes: independent samples per (state, action), sample sizes not chosen from "
        f"their outcomes, and {_ASSUMES.get(kind, kind)}",
        "  per synthesis and per step: a value is that of the action taken now followed by "
        "the robust-best actions; it is not a bound on a whole episode (docs/solver.md, "
        "'What the robust bound guarantees')",
    ]
    if delta is not None:
        lines[-1] = (
            "  per synthesis and per step: in a state that is not a fallback, an allowed action "
            f"keeps the spec for {steps} with probability >= {1 - delta:g} if the robust-best "
            "actions follow; not a bound on a whole episode (docs/solver.md, 'What the robust "
            "bound guarantees')"
        )
    return lines
