"""The compiled product search (``_kernels.product_rows``) called directly: it refuses bad
input with ValueError/TypeError (never a crash), resumes after a full buffer, and a synthesis
with the kernels gives the numpy paths' product, W, actions and values (the arrays themselves
are compared with the reference construction in test_product_equivalence.py)."""

from __future__ import annotations

import numpy as np
import pytest
from test_product_build import bomb_monitor

from ltlshield.mdp.generate import pit_grid_mdp
from ltlshield.product import build_product, letter_table
from ltlshield.shield.rule import Rule
from ltlshield.shield.synthesis import Synthesizer
from ltlshield.solve import native

_k = native.kernels()
pytestmark = pytest.mark.skipif(_k is None, reason="compiled kernels not built")


def _call_args(mdp, aut, cap_states, cap_entries, restarts=True):  # type: ignore[no-untyped-def]
    """product_rows' arguments for the search from the MDP's initial state, fresh buffers."""
    n_q, n_a = aut.n_states, mdp.n_actions
    table = np.ascontiguousarray(letter_table(aut, mdp, None), dtype=np.int32).reshape(-1)
    index = np.full(mdp.n_states * n_q, -1, dtype=np.int32)
    key = mdp.initial * n_q + aut.initial
    index[key] = 0
    s_of, q_of = np.zeros(cap_states, np.int32), np.zeros(cap_states, np.int32)
    s_of[0], q_of[0] = divmod(key, n_q)
    rows = cap_states * n_a
    state = np.array([0, 1, 1, 0, 0, 0, 0], dtype=np.int64)
    return [
        mdp.row_ptr, mdp.succ, mdp.prob, mdp.known, mdp.label_of, table,
        len(mdp.label_sets), n_q, int(restarts), aut.initial, index, s_of, q_of,
        np.zeros(rows, np.int32), np.zeros(rows, bool), np.zeros(rows + 1, np.int64),
        np.zeros(cap_entries, np.int32), np.zeros(cap_entries), state,
    ]  # fmt: skip


def test_resumes_after_full_buffers_and_matches_build_product():
    mdp, aut = pit_grid_mdp(8, 8, seed=3), bomb_monitor("hazard")
    want = build_product(aut, mdp, restarts=True)
    args = _call_args(mdp, aut, 4, 8)  # far too small: the kernel says what it needs
    calls = 0
    while not _k.product_rows(*args):
        calls += 1
        need = args[-1][4:].tolist()
        assert need[0] > len(args[11]) or need[1] > len(args[13]) or need[2] > len(args[16])
        n_a = mdp.n_actions
        states = max(need[0], need[1] // n_a, len(args[11]))
        for i, size in ((11, states), (12, states), (13, states * n_a), (14, states * n_a),
                        (15, states * n_a + 1), (16, max(need[2], len(args[16]))),
                        (17, max(need[2], len(args[17])))):  # fmt: skip
            grown = np.zeros(size, args[i].dtype)
            grown[: len(args[i])] = args[i]
            args[i] = grown
    assert calls > 3
    n, nnz = int(args[-1][2]), int(args[-1][3])
    assert n == want.n_states and nnz == want.n_transitions
    np.testing.assert_array_equal(args[11][:n], want.s_of)
    np.testing.assert_array_equal(args[12][:n], want.q_of)
    np.testing.assert_array_equal(args[13][: n * mdp.n_actions], want.next_q)
    np.testing.assert_array_equal(args[15][: n * mdp.n_actions + 1], want.row_ptr)
    np.testing.assert_array_equal(args[16][:nnz], want.succ)
    np.testing.assert_array_equal(args[17][:nnz], want.prob)


def test_refuses_bad_input():
    mdp, aut = pit_grid_mdp(5, 5, seed=1), bomb_monitor("hazard")
    big = 4 * mdp.n_states

    def fails(error, match, **changes):  # type: ignore[no-untyped-def]
        args = _call_args(mdp, aut, big, 4 * mdp.n_transitions)
        for i, value in changes.items():
            args[int(i[1:])] = value(args[int(i[1:])]) if callable(value) else value
        with pytest.raises(error, match=match):
            _k.product_rows(*args)

    def corrupt(value, at=0):  # type: ignore[no-untyped-def]
        def change(a):  # type: ignore[no-untyped-def]
            a = a.copy()
            a[at if at >= 0 else a.size + at] = value
            return a

        return change

    fails(ValueError, "out of range", a1=corrupt(mdp.n_states))  # a successor past the MDP
    fails(ValueError, "out of range", a1=corrupt(-1))
    fails(ValueError, "out of range", a4=corrupt(len(mdp.label_sets)))  # a label class
    fails(ValueError, "out of range", a5=corrupt(aut.n_states))  # an automaton state
    fails(ValueError, "out of range", a0=corrupt(10**9, at=1))  # a row pointer past succ
    fails(ValueError, "out of range", a12=corrupt(aut.n_states))  # a start state's q
    fails(ValueError, "inconsistent", a1=lambda a: a[:-1])  # succ and prob differ
    fails(ValueError, "inconsistent", a10=lambda a: a[:-1])  # index of the wrong size
    fails(ValueError, "inconsistent", a7=2**40)  # n_q
    fails(ValueError, "inconsistent", a9=aut.n_states)  # q0
    fails(ValueError, "inconsistent", a15=lambda a: a[:-1])  # out_ptr
    fails(ValueError, "state", a18=lambda a: np.array([0, 2**40, 1, 0, 0, 0, 0]))
    fails(ValueError, "state", a18=lambda a: np.array([0, 1, 1, 5, 0, 0, 0]))
    fails(TypeError, "int32", a10=lambda a: a.astype(np.int64))
    fails(TypeError, "int32", a1=lambda a: a.astype(np.int64))  # succ, label_of, table: int32
    fails(TypeError, "int32", a4=lambda a: a.astype(np.int64))
    fails(TypeError, "int32", a5=lambda a: a.astype(np.int64))
    fails(TypeError, "int64", a0=lambda a: a.astype(np.int32))
    fails(TypeError, "float64", a2=lambda a: a.astype(np.float32))
    fails(TypeError, "writable", a16=lambda a: np.frombuffer(a.tobytes(), np.int32))


def test_start_states_the_index_does_not_mark_cannot_write_past_the_buffers():
    # found by fuzzing: start states listed in s_of but left unseen (-1) in index are met
    # again and numbered past them; the capacity check assumed every key is numbered once
    row_ptr, succ, prob = np.array([0, 2, 4]), np.array([0, 1, 0, 1], np.int32), np.full(4, 0.5)
    s_of, q_of = np.array([0, 1], np.int32), np.zeros(2, np.int32)
    state = np.array([0, 2, 2, 0, 0, 0, 0], dtype=np.int64)
    args = [
        row_ptr, succ, prob, np.ones(2, bool), np.zeros(2, np.int32), np.zeros(1, np.int32),
        1, 1, 0, 0, np.full(2, -1, np.int32), s_of, q_of, np.zeros(2, np.int32),
        np.zeros(2, bool), np.zeros(3, np.int64), np.zeros(100, np.int32), np.zeros(100), state,
    ]  # fmt: skip
    with pytest.raises(ValueError, match="out of range"):
        _k.product_rows(*args)


@pytest.mark.parametrize("horizon", [10, None])
def test_synthesis_with_and_without_kernels_agrees(horizon):
    # ~4300 product states, 76 k transitions: above the solvers' small-product size (the
    # compiled W fixpoint and the policy chain run)

    mdp = pit_grid_mdp(60, 60, seed=2)
    spec = "state hazard, crash\nsafety pit: G !crash & G !(hazard & X hazard & X X hazard)\n"
    runs = []
    for off in (False, True):
        synth = Synthesizer(spec, Rule.max_risk(0.1, horizon=horizon))
        if off:
            with native.disabled():
                synth.run(mdp, warm=False)
        else:
            synth.run(mdp, warm=False)
        runs.append(synth.state)
    a, b = runs
    assert a is not None and b is not None and a.product is not None and b.product is not None
    np.testing.assert_array_equal(a.product.succ, b.product.succ)
    np.testing.assert_array_equal(a.almost_sure, b.almost_sure)
    assert a.action_mask is not None and b.action_mask is not None
    np.testing.assert_array_equal(a.action_mask, b.action_mask)
    np.testing.assert_allclose(a.Q, b.Q, rtol=0, atol=2e-10)
