"""resynth.table_update's compiled path (``_growth.table_rows``: the previous values
copied, the rewritten states' rows clipped, rounded and ranked in one call) gives the numpy
path's table arrays bit for bit: values (the same floats, rounding ties and the clip's ends
included), ranked lists and their indexes, on random tables, Q and allowed sets; bad input
is a ValueError."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from ltlshield.shield.resynth import table_update
from ltlshield.shield.table import DECIMALS, Decision, Table, ranked_patterns
from ltlshield.solve import native


def random_case(seed: int) -> tuple[SimpleNamespace, SimpleNamespace, SimpleNamespace, Any]:
    rng = np.random.default_rng(seed)
    n_a = int(rng.integers(1, 6))
    n_old = int(rng.integers(1, 60))
    n = n_old + int(rng.integers(0, 10))
    actions = tuple(f"a{i}" for i in range(n_a))
    Q = rng.random((n, n_a))
    # ties, the clip's ends and values on a rounding step's half
    pick = rng.random((n, n_a))
    Q[pick < 0.15] = Q[0, 0]
    Q[(pick > 0.15) & (pick < 0.2)] = rng.choice([-0.25, 0.0, 1.0, 1.5])
    half = (np.floor(rng.random((n, n_a)) * 1e6) + 0.5) / 10.0**DECIMALS
    Q[(pick > 0.2) & (pick < 0.3)] = half[(pick > 0.2) & (pick < 0.3)]
    prev_values = np.round(np.clip(rng.random((n_old, n_a)), 0, 1), DECIMALS)
    patterns, pattern_of = ranked_patterns(prev_values, rng.random((n_old, n_a)) < 0.7, actions)
    previous = Table(actions, tuple(f"s{i}" for i in range(n)), np.arange(n), np.zeros(n),
                     prev_values, patterns, pattern_of, np.zeros(n_old, bool))  # fmt: skip
    allowed = rng.random((n, n_a)) < 0.6
    allowed[np.arange(n), rng.integers(0, n_a, size=n)] = True
    decision = Decision(allowed, np.zeros(n, bool))
    redo = rng.random(n) < rng.random()
    redo[n_old:] = True
    states = np.flatnonzero(redo)
    mdp = SimpleNamespace(actions=actions, states=previous.state_names, label_of=None,
                          label_sets=())  # fmt: skip
    product = SimpleNamespace(s_of=previous.s_of, q_of=previous.q_of)
    return SimpleNamespace(table=previous), mdp, product, (Q, decision, states)


@pytest.mark.parametrize("seed", range(60))
def test_table_rows_compiled_equal_numpy(seed: int) -> None:
    if native.growth() is None:
        pytest.skip("compiled kernels not built")
    prev, mdp, product, (Q, decision, states) = random_case(seed)
    got = table_update(prev, mdp, product, Q, decision, states)  # type: ignore[arg-type]
    with native.disabled():
        want = table_update(prev, mdp, product, Q, decision, states)  # type: ignore[arg-type]
    assert got is not None and want is not None
    assert got.values.shape == want.values.shape
    assert np.array_equal(got.values.view(np.int64), want.values.view(np.int64))
    assert got.patterns == want.patterns
    assert np.array_equal(got.pattern_of, want.pattern_of)
    assert got.pattern_of.dtype == want.pattern_of.dtype


def test_table_rows_refuses_bad_input() -> None:
    kernel = native.growth()
    if kernel is None:
        pytest.skip("compiled kernels not built")
    q = np.zeros(6)
    ok = np.ones(6, bool)
    out, keys = np.zeros(6), np.zeros(2, np.int64)
    s = np.array([0, 1], np.int64)
    kernel.table_rows(q[:3], q, s, ok, 3, 1e12, out, keys)  # (fine)
    for bad in (
        (q[:3], q, np.array([0, 2]), ok, 3, 1e12, out, keys),  # a state out of range
        (q[:3], q, np.array([-1, 0]), ok, 3, 1e12, out, keys),
        (q[:4], q, s, ok, 3, 1e12, out, keys),  # not whole rows
        (q, q, s, ok[:3], 3, 1e12, out, keys),  # allowed too short
        (q, q, s, ok, 9, 1e12, out, keys),  # too many actions
        (q, q, s, ok, 3, 1e12, out, keys[:1]),  # keys too short
        (np.zeros(9), q, s, ok, 3, 1e12, out, keys),  # prev longer than q
    ):
        with pytest.raises(ValueError):
            kernel.table_rows(*bad)
    with pytest.raises(TypeError):
        kernel.table_rows(q, q, s, ok, 3, 1e12, out.astype(np.float32), keys)


@pytest.mark.parametrize("seed", range(20))
def test_table_update_numbers_new_lists_as_the_dict_does(seed: int) -> None:
    """``_growth.key_codes`` (the pattern numbers from the keys) against the Python
    numbering, with previous lists the keys cannot name (an unknown action, a list longer
    than the actions: the Python path) and previous lists in any order."""
    if native.growth() is None:
        pytest.skip("compiled kernels not built")
    prev, mdp, product, (Q, decision, states) = random_case(seed)
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(prev.table.patterns))
    patterns = [prev.table.patterns[i] for i in order]
    remap = np.argsort(order)
    for odd in ([], [["zz"]], [list(mdp.actions) * 2]):
        table = replace(prev.table, patterns=patterns + odd,
                        pattern_of=remap[prev.table.pattern_of])  # fmt: skip
        got = table_update(SimpleNamespace(table=table), mdp, product, Q, decision, states)  # type: ignore[arg-type]
        with native.disabled():
            want = table_update(SimpleNamespace(table=table), mdp, product, Q, decision, states)  # type: ignore[arg-type]
        assert got is not None and want is not None
        assert got.patterns == want.patterns
        assert np.array_equal(got.pattern_of, want.pattern_of)


def test_key_codes_refuses_bad_input() -> None:
    kernel = native.growth()
    if kernel is None:
        pytest.skip("compiled kernels not built")
    i64 = np.int64
    keys, s = np.array([3, 1], i64), np.array([0, 2], i64)
    code_of, fresh, out = np.full(4, -1, i64), np.empty(4, i64), np.zeros(3, i64)
    code_of[1] = 0
    assert kernel.key_codes(keys, s, code_of, fresh, out) == 1
    assert out.tolist() == [1, 0, 0] and fresh[0] == 3 and code_of.tolist() == [-1, 0, -1, 1]
    code_of = np.full(4, -1, i64)
    for bad in (
        (np.array([4, 1], i64), s, code_of, fresh, out),  # a key out of range
        (np.array([-1, 1], i64), s, code_of, fresh, out),
        (keys, np.array([0, 3], i64), code_of, fresh, out),  # a state out of range
        (keys, s[:1], code_of, fresh, out),  # states of another length
        (keys, s, code_of, fresh[:3], out),  # new_keys of another length
        (keys, s, np.full(4, -3, i64), fresh, out),  # a code below -1
        (keys.astype(np.int32), s, code_of, fresh, out),  # int32 keys
        (keys, s, code_of, fresh, out.astype(np.int32)),
    ):
        with pytest.raises(ValueError):
            kernel.key_codes(*bad)
        assert np.array_equal(code_of, np.full(4, -1, i64))  # (nothing written)
    with pytest.raises(TypeError):
        kernel.key_codes(keys, s, code_of, fresh, out.astype(float))
