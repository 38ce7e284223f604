"""From counts to an MDP: Eq. 7 of the report, P(s'|s,a) = N(s,a->s') / N(s,a), with a prior.

Prior pseudo-counts are added to the observed counts before normalizing, so a nominal model
given as pseudo-counts is gradually overridden by data. An (s, a) with neither counts nor
prior is unknown (``known`` False: the product makes it a violation). With ``confidence``
the MDP also carries the confidence set of every row for robust solving (``mdp/confidence.py``:
an L1 radius per row, or with ``support="unknown"`` the worst case itself).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from ltlshield.errors import ModelError
from ltlshield.mdp.confidence import SupportArg, robust_model, support_kind
from ltlshield.mdp.counts import Counts, _check_names, _labels_arrays, _unique_names, canonical_coo
from ltlshield.mdp.csr import row_pointer
from ltlshield.mdp.model import MDP


def estimate(
    counts: Counts, *, confidence: float | None = None, support: SupportArg = "observed"
) -> MDP:
    """The point estimate of Eq. 7 (counts plus prior pseudo-counts), optionally robust.

    ``confidence`` in (0, 1) adds every row's confidence set, built from the real
    observations only (pseudo-counts move the centre, not the radius). ``support`` says what
    is known about the successors: ``"observed"`` (the counts and the prior name all of
    them: the transition graph is known), ``"unknown"`` (unseen successors are possible;
    their mass goes to the absorbing state ``"<unseen>"``, a violation), or a function /
    mapping ``(state, action) -> possible successors``. See ``mdp/confidence.py``.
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
    else:
        row, succ, w = counts.row, counts.succ, counts.count.astype(np.float64)
    total = np.bincount(row, weights=w, minlength=n_rows)
    prob = w / total[row]
    if confidence is not None:
        return robust_model(counts, row, succ, prob, total > 0, confidence, support)
    return MDP(
        states=counts.states,
        actions=counts.actions,
        initial=counts.initial,
        label_sets=counts.label_sets,
        label_of=counts.label_of,
        row_ptr=row_pointer(row, n_rows),
        succ=succ.astype(np.int32),
        prob=prob,
        known=total > 0,
    )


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
    """
    s_index = _unique_names(states, "states", source)
    a_index = _unique_names(actions, "actions", source)
    if initial not in s_index:
        raise ModelError(f"{source}: initial: unknown state {initial!r}")
    n_a = len(actions)
    rows: list[int] = []
    succs: list[int] = []
    probs: list[float] = []
    mentioned: list[int] = []
    for k, (s, a, s2, p) in enumerate(transitions):
        _check_names(s, a, s2, s_index, a_index, f"{source}[{k}]")
        if isinstance(p, bool) or not isinstance(p, int | float) or not 0.0 <= p <= 1.0:
            raise ModelError(f"{source}[{k}]: expected a probability in [0, 1], got {p!r}")
        r = s_index[s] * n_a + a_index[a]
        rows.append(r)
        succs.append(s_index[s2])
        probs.append(float(p))
        mentioned.append(r)
    n_rows = len(states) * n_a
    row, succ, prob = canonical_coo(
        np.array(rows, dtype=np.int64), np.array(succs, dtype=np.int64),
        np.array(probs, dtype=np.float64), len(states), np.float64,
    )  # fmt: skip
    total = np.bincount(row, weights=prob, minlength=n_rows)
    seen = np.zeros(n_rows, dtype=bool)
    seen[np.array(mentioned, dtype=np.int64)] = True
    bad = seen & (np.abs(total - 1.0) > tol)
    if bad.any():
        r = int(np.flatnonzero(bad)[0])
        si, ai = divmod(r, n_a)
        raise ModelError(
            f"{source}: probabilities of ({states[si]!r}, {actions[ai]!r}) sum to "
            f"{total[r]:.12g}, expected 1"
        )
    label_sets, label_of = _labels_arrays(states, labels, source)
    return MDP(
        states=tuple(states),
        actions=tuple(actions),
        initial=s_index[initial],
        label_sets=label_sets,
        label_of=label_of,
        row_ptr=row_pointer(row, n_rows),
        succ=succ.astype(np.int32),
        prob=prob / total[row],
        known=total > 0,
    )
