"""Estimation by Eq. 7 (counts plus prior), unknown rows, and the L1 confidence radius."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ltlshield.errors import ModelError
from ltlshield.mdp.counts import counts_from_transitions
from ltlshield.mdp.estimate import estimate, mdp_from_transitions
from ltlshield.mdp.intervals import l1_radius

STATES = ["a", "b", "c"]


def _row(mdp, s: str, a: str) -> dict[str, float]:  # type: ignore[no-untyped-def]
    r = mdp.row(mdp.state_index(s), mdp.actions.index(a))
    lo, hi = int(mdp.row_ptr[r]), int(mdp.row_ptr[r + 1])
    return {mdp.states[j]: float(p) for j, p in zip(mdp.succ[lo:hi], mdp.prob[lo:hi], strict=True)}


def test_eq7_point_estimate_and_prior() -> None:
    c = counts_from_transitions(
        STATES, ["go", "stay"], "a", {"c": ["goal"]},
        [("a", "go", "b", 3), ("a", "go", "c", 1), ("b", "go", "c", 2)],
        prior=[("a", "go", "a", 1.0), ("c", "stay", "c", 0.5)],
    )  # fmt: skip
    m = estimate(c)
    assert _row(m, "a", "go") == {"a": 0.2, "b": 0.6, "c": 0.2}  # (1 + 3 + 1) samples
    assert _row(m, "b", "go") == {"c": 1.0}
    assert _row(m, "c", "stay") == {"c": 1.0}  # prior alone makes a row known
    known = {(m.states[r // 2], m.actions[r % 2]) for r in np.flatnonzero(m.known)}
    assert known == {("a", "go"), ("b", "go"), ("c", "stay")}
    assert m.label(2) == frozenset({"goal"}) and m.l1_radius is None
    np.testing.assert_allclose(np.add.reduceat(m.prob, m.row_ptr[:-1][m.known]), 1.0)


def test_confidence_radius_is_weissman_with_union_bound() -> None:
    c = counts_from_transitions(
        STATES, ["go"], "a", {}, [("a", "go", "b", 30), ("a", "go", "c", 10), ("b", "go", "b", 5)]
    )
    m = estimate(c, confidence=0.95)
    assert m.l1_radius is not None
    rows = 2  # two known rows share the failure probability 0.05
    expected = math.sqrt(2 / 40 * (math.log(2**2 - 2) + math.log(rows / 0.05)))
    assert m.l1_radius[0] == pytest.approx(expected)
    assert m.l1_radius[1] == 0.0  # a single observed successor: the row is exact
    assert m.l1_radius[2] == 2.0  # unknown row: nothing is known


def test_radius_monotone_in_confidence_and_samples() -> None:
    n = np.array([10.0, 100.0, 1000.0, 10000.0])
    k = np.full(4, 3)
    r90, r99 = l1_radius(n, k, 0.9), l1_radius(n, k, 0.99)
    assert (r99 >= r90).all() and (np.diff(r90) < 0).all() and r90[-1] < 0.05


def test_mdp_from_transitions() -> None:
    m = mdp_from_transitions(
        STATES, ["go"], "b", {"a": ["x"]},
        [("a", "go", "b", 0.5), ("a", "go", "c", 0.5), ("b", "go", "b", 1.0),
         ("c", "go", "a", 0.0), ("c", "go", "c", 1.0)],
    )  # fmt: skip
    assert m.initial == 1 and _row(m, "a", "go") == {"b": 0.5, "c": 0.5}
    assert _row(m, "c", "go") == {"c": 1.0}  # zero entries dropped
    assert m.known.all()


@pytest.mark.parametrize(
    ("transitions", "fragment"),
    [
        ([("a", "go", "b", 0.5)], "sum to 0.5"),
        ([("a", "go", "b", 1.5)], "probability in [0, 1]"),
        ([("a", "go", "z", 1.0)], "unknown state 'z'"),
        ([("a", "fly", "b", 1.0)], "unknown action 'fly'"),
        ([("a", "go", "b", float("nan"))], "probability in [0, 1]"),
    ],
)
def test_mdp_from_transitions_errors(transitions, fragment) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ModelError) as info:
        mdp_from_transitions(STATES, ["go"], "a", {}, transitions)
    assert fragment in str(info.value)


def test_estimate_of_counts_without_entries_is_all_unknown() -> None:
    """No observations and no prior: every row unknown (bincount of no weights is int64; the
    in-place division must still be float64)."""
    import numpy as np

    from ltlshield.mdp.counts_value import Counts
    from ltlshield.mdp.estimate import estimate

    z = np.zeros(0, dtype=np.int64)
    counts = Counts(("a", "b"), ("go",), 0, (frozenset(),), np.zeros(2, np.int32), z,
                    z.astype(np.int32), z, z, z.astype(np.int32), z.astype(np.float64))  # fmt: skip
    mdp = estimate(counts)
    assert not mdp.known.any() and mdp.prob.dtype == np.float64 and mdp.prob.size == 0
