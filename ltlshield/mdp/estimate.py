"""From counts to an MDP: Eq. 7 of the report, P(s'|s,a) = N(s,a->s') / N(s,a), with a prior.

Prior pseudo-counts are added to the observed counts before normalizing, so a nominal model
given as pseudo-counts is gradually overridden by data. An (s, a) with neither counts nor
prior is unknown (``known`` False: the product makes it a violation). With ``confidence``
the MDP also carries the confidence set of every row for robust solving (``mdp/confidence.py``:
an L1 radius per row, or with ``support="unknown"`` the worst case itself).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from ltlshield.errors import ModelError
from ltlshield.mdp.confidence import SupportArg, robust_model, support_kind
from ltlshield.mdp.counts_value import Counts
from ltlshield.mdp.csr import canonical_coo, row_pointer
from ltlshield.mdp.model import MDP
from ltlshield.mdp.space import build_space, index_transitions


def estimate(
    counts: Counts,
    *,
    confidence: float | None = None,
    support: SupportArg = "observed",
    kernel: Any = None,
) -> MDP:
    """The point estimate of Eq. 7 (counts plus prior pseudo-counts), optionally robust.

    ``confidence`` in (0, 1) adds every row's confidence set, built from the real observations
    only (pseudo-counts move the centre, not the radius). ``support`` says what is known about
    the successors: ``"observed"`` (the counts and the prior name all of them: the transition
    graph is known), ``"unknown"`` (unseen successors are possible; their mass goes to the
    absorbing state ``"<unseen>"``, a violation), or a function / mapping ``(state, action) ->
    possible successors``. See ``mdp/confidence.py``. ``kernel``: the compiled kernel module
    (``solve.native.kernels()``; this layer does not import solve.*) -- its
    ``normalize_rows`` gives the point estimate in one pass, the same floats.

    Raises
    ------
    ValueError
        For ``support=`` without a confidence, or a confidence outside (0, 1).

    Examples
    --------
    >>> from ltlshield.mdp.counts import counts_from_transitions
    >>> c = counts_from_transitions(["s", "t"], ["go"], "s", {},
    ...                             [("s", "go", "t", 3), ("s", "go", "s", 1)])
    >>> mdp = estimate(c)
    >>> mdp.prob.tolist(), mdp.known.tolist()
    ([0.25, 0.75], [True, False])
    """
    kind = support_kind(support)
    if confidence is None and kind != "observed":
        raise ValueError("support= only applies with a confidence (robust mode)")
    n_rows = counts.n_states * counts.n_actions
    if counts.has_prior:
        row, succ, w = canonical_coo(
            np.concatenate([counts.row, counts.prior_row]),
            np.concatenate([counts.succ, counts.prior_succ]),
            np.concatenate([counts.count.astype(np.float64), counts.prior_value]),
            counts.n_states, np.float64,
        )  # fmt: skip
        succ = succ.astype(np.int32, copy=False)  # canonical_coo's own array
    else:  # the counts' arrays are not shared with the MDP (an online model reuses its own)
        row, succ, w = counts.row, counts.succ.astype(np.int32), counts.count
    if confidence is None and kernel is not None:
        mdp = _compiled(counts, row, succ, w, n_rows, kernel)
        if mdp is not None:
            return mdp
    # bincount sums each row's weights in float64 in entry order (int64 counts cast exactly),
    # and the division casts the counts block by block: no float64 copy of them is kept
    # (float64 even without entries: bincount of no weights is int64)
    total = np.bincount(row, weights=w, minlength=n_rows).astype(np.float64, copy=False)
    prob = total[row]
    np.divide(w, prob, out=prob)
    if confidence is not None:
        return robust_model(counts, row, succ, prob, total > 0, confidence, support)
    return MDP(
        states=counts.states,
        actions=counts.actions,
        initial=counts.initial,
        label_sets=counts.label_sets,
        label_of=counts.label_of,
        row_ptr=row_pointer(row, n_rows),
        succ=succ,
        prob=prob,
        known=total > 0,
    )


def _compiled(
    counts: Counts, row: np.ndarray, succ: np.ndarray, w: np.ndarray, n_rows: int, kernel: Any
) -> MDP | None:
    """The point estimate by ``kernel.normalize_rows`` (one pass over the sorted rows: each
    row's total summed in entry order, its entries divided while in cache -- the floats of
    bincount, the gather and the division below); None when the arrays do not fit it (the
    numpy path then)."""
    if row.dtype not in (np.int32, np.int64) or w.dtype not in (np.int64, np.float64):
        return None
    prob = np.empty(row.shape[0], dtype=np.float64)
    ptr, known = np.empty(n_rows + 1, dtype=np.int64), np.empty(n_rows, dtype=bool)
    if not kernel.normalize_rows(
        np.ascontiguousarray(row), np.ascontiguousarray(w), n_rows, prob, ptr, known
    ):
        return None  # rows not sorted
    return MDP(
        states=counts.states, actions=counts.actions, initial=counts.initial,
        label_sets=counts.label_sets, label_of=counts.label_of, row_ptr=ptr, succ=succ,
        prob=prob, known=known,
    )  # fmt: skip


def mdp_from_transitions(
    states: Sequence[str],
    actions: Sequence[str],
    initial: str,
    labels: Mapping[str, Iterable[str]],
    transitions: Iterable[tuple[str, str, str, float]],
    *,
    source: str = "transitions",
    tol: float = 1e-9,
) -> MDP:
    """An MDP given by probabilities ``(s, a, s', p)``; (s, a) never mentioned are unknown.

    Repeated tuples are summed; every mentioned row must sum to 1 within ``tol`` (it is then
    renormalized exactly). Zero-probability entries are dropped.

    Raises
    ------
    ModelError
        (a ``ValueError``) on an unknown or duplicate name, a probability outside [0, 1], or a
        row that does not sum to 1.

    Examples
    --------
    >>> mdp = mdp_from_transitions(["s", "t"], ["go"], "s", {"t": ["goal"]},
    ...                            [("s", "go", "t", 0.9), ("s", "go", "s", 0.1)])
    >>> mdp.n_states, mdp.n_transitions, sorted(mdp.label(1))
    (2, 2, ['goal'])
    >>> mdp_from_transitions(["s"], ["go"], "s", {}, [("s", "go", "s", 0.5)])
    Traceback (most recent call last):
    ...
    ltlshield.errors.ModelError: transitions: probabilities of ('s', 'go') sum to 0.5, expected 1
    """
    space, s_index, a_index = build_space(states, actions, initial, labels, source)
    n_a = len(actions)
    rows, succs, probs = index_transitions(
        transitions, s_index, a_index, where=source, check=_probability_problem
    )
    n_rows = len(states) * n_a
    row, succ, prob = canonical_coo(
        rows, succs, np.array(probs, dtype=np.float64), len(states), np.float64
    )
    total = np.bincount(row, weights=prob, minlength=n_rows)
    seen = np.zeros(n_rows, dtype=bool)
    seen[rows] = True
    bad = seen & (np.abs(total - 1.0) > tol)
    if bad.any():
        r = int(np.flatnonzero(bad)[0])
        si, ai = divmod(r, n_a)
        raise ModelError(
            f"{source}: probabilities of ({states[si]!r}, {actions[ai]!r}) sum to "
            f"{total[r]:.12g}, expected 1"
        )
    return MDP(
        states=space.states,
        actions=space.actions,
        initial=space.initial,
        label_sets=space.label_sets,
        label_of=space.label_of,
        row_ptr=row_pointer(row, n_rows),
        succ=succ.astype(np.int32),
        prob=prob / total[row],
        known=total > 0,
    )


def _probability_problem(p: object) -> str | None:
    if isinstance(p, bool) or not isinstance(p, int | float) or not 0.0 <= p <= 1.0:
        return f"expected a probability in [0, 1], got {p!r}"
    return None
