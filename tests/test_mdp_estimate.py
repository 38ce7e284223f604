"""Estimation by Eq. 7 (counts plus prior), unknown rows, and the L1 confidence radius."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ltlshield.errors import ModelError
from ltlshield.mdp.counts import counts_from_transitions
from ltlshield.mdp.estimate import estimate, mdp_from_transitions
from ltlshield.mdp.intervals import l1_radius
from ltlshield.solve import native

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


_KERNELS = native.kernels()
_needs_kernels = pytest.mark.skipif(_KERNELS is None, reason="compiled kernels not built")
_FIELDS = ("row_ptr", "succ", "prob", "known", "label_of")


def _random_counts(seed: int, prior: bool, zeros: bool):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    states = [f"s{i}" for i in range(40)]
    rows = [(str(rng.choice(states)), str(rng.choice(["go", "stay", "hop"])), str(s2))
            for s2 in rng.choice(states, size=300)]  # fmt: skip
    low = 0 if zeros else 1
    transitions = [(s, a, t, int(rng.integers(low, 20))) for s, a, t in rows]
    pseudo = [(s, a, t, float(rng.random())) for s, a, t in rows[:40]] if prior else None
    return counts_from_transitions(states, ["go", "stay", "hop"], "s0", {"s3": ["goal"]},
                                   transitions, prior=pseudo)  # fmt: skip


@_needs_kernels
@pytest.mark.parametrize("seed", range(6))
def test_compiled_estimate_gives_the_same_mdp(seed: int) -> None:
    counts = _random_counts(seed, prior=seed % 2 == 1, zeros=seed % 3 == 0)
    want, got = estimate(counts), estimate(counts, kernel=_KERNELS)
    for field in _FIELDS:  # bit for bit, NaN of rows whose counts are all zero included
        a, b = getattr(want, field), getattr(got, field)
        assert a.dtype == b.dtype, field
        np.testing.assert_array_equal(a.view(np.uint8), b.view(np.uint8), err_msg=field)


@_needs_kernels
def test_normalize_rows_checks_its_input() -> None:
    row = np.array([0, 0, 2, 5])
    w = np.array([1, 3, 2, 4])
    prob, ptr, known = np.empty(4), np.empty(7, dtype=np.int64), np.empty(6, dtype=bool)
    assert _KERNELS.normalize_rows(row, w, 6, prob, ptr, known)
    assert prob.tolist() == [0.25, 0.75, 1.0, 1.0] and ptr.tolist() == [0, 2, 2, 3, 3, 3, 4]
    assert known.tolist() == [True, False, True, False, False, True]
    assert not _KERNELS.normalize_rows(row[::-1].copy(), w, 6, prob, ptr, known)  # unsorted
    with pytest.raises(ValueError, match="out of range"):
        _KERNELS.normalize_rows(np.array([0, 0, 2, 6]), w, 6, prob, ptr, known)
    with pytest.raises(ValueError, match="out of range"):
        _KERNELS.normalize_rows(np.array([-1, 0, 2, 5]), w, 6, prob, ptr, known)
    with pytest.raises(ValueError, match="inconsistent"):
        _KERNELS.normalize_rows(row, w, 5, prob, ptr, known)
    with pytest.raises(TypeError, match="int64 or float64"):
        _KERNELS.normalize_rows(row, w.astype(np.int32), 6, prob, ptr, known)
    with pytest.raises(TypeError, match="writable"):
        _KERNELS.normalize_rows(row, w, 6, np.frombuffer(prob.tobytes()), ptr, known)


def test_unsorted_rows_keep_the_numpy_path() -> None:
    # a kernel that declines (rows not sorted) leaves the numpy estimate
    class Declines:
        @staticmethod
        def normalize_rows(*args: object) -> bool:
            return False

    counts = _random_counts(1, prior=False, zeros=False)
    want, got = estimate(counts), estimate(counts, kernel=Declines())
    for field in _FIELDS:
        np.testing.assert_array_equal(getattr(want, field), getattr(got, field))
