"""The online skip test's path of the incremental unbounded solve (solve/incremental.py):
``incremental_cone`` (the recomputed states' values only) against ``incremental_unbounded``
(the same floats, and V/Q unchanged off the states it returns: what lets an absorption
write only those rows), and the compiled head start of the plain runner
(``_kernels.cone_head``, ``_Cone.head``) against the Python runner turn for turn, on
random models; the kernel's input checks."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from test_product_build import action_monitor, bomb_monitor
from test_solve_warm import add_counts, base_counts

import ltlshield.solve.incremental as incremental
from ltlshield.mdp.estimate import estimate
from ltlshield.product import build_product
from ltlshield.solve import almost_sure_region, native, safety_values
from ltlshield.solve.qualitative import positive_region
from ltlshield.solve.rows import reverse_graph
from ltlshield.solve.warm import carry

kernels = native.kernels()
needs_kernels = pytest.mark.skipif(kernels is None, reason="compiled kernels not built")


def updates(seed: int, steps: int = 6) -> Any:
    """(new product, region, previous V/Q/error/region, changed states) along count updates
    that keep the product's states (the skip test's case), each solved in full after."""
    rng = np.random.default_rng(seed)
    aut = bomb_monitor() if seed % 2 else action_monitor()
    counts = base_counts(int(rng.integers(5, 60)), int(rng.integers(1, 4)), seed, 0.1)
    starts = list(range(len(counts.states)))
    prev = build_product(aut, estimate(counts), initial_states=starts)
    r_prev = almost_sure_region(prev)
    vals = safety_values(prev, None, region=r_prev)
    for _ in range(steps):
        counts, _rows = add_counts(counts, rng, int(rng.integers(1, 5)))
        new = build_product(aut, estimate(counts), initial_states=starts)
        region = almost_sure_region(new)
        carried = carry(new, prev, vals.V, vals.Q, region, r_prev)
        if carried is not None and carried[3] is None:  # the same product states
            yield new, region, vals, r_prev, carried[0]
        vals = safety_values(new, None, region=region)
        prev, r_prev = new, region


def cones(seed: int, steps: int, *, leavers: bool = False) -> Any:
    """(new, vals, U, depth, todo, y) for each of ``updates``' steps whose cone is not empty:
    the cone U of the states ``changed`` (with ``leavers``: also those whose positivity
    changed) reach backward inside todo = positive \\ region, their depths, and y = the
    previous V with the region at 1 and the non-positive states at 0 (U's entries for the
    caller to set)."""
    from ltlshield.solve.qualitative import affected_depth

    for new, region, vals, _r_prev, changed in updates(seed, steps):
        reverse = reverse_graph(new)
        positive = np.asarray(positive_region(new, region, reverse), dtype=bool)
        todo = positive & ~region
        seeds = changed | ((np.asarray(vals.V) > 0) != positive) if leavers else changed
        depth = affected_depth(reverse, new.n_actions, seeds, todo)
        U = np.flatnonzero((depth >= 0) & todo)
        if not U.size:
            continue
        y = np.array(vals.V, dtype=np.float64)
        y[region], y[~positive] = 1.0, 0.0
        yield new, vals, U, depth, todo, y


def assert_lockstep(ra: Any, rb: Any, xa: np.ndarray, xb: np.ndarray) -> None:
    """Two runners stepped together: the same vectors after every turn, the same result at
    the same turn, and both stop together."""
    for out_a in ra:
        out_b = next(rb)
        assert np.array_equal(xa, xb)
        assert (out_a is None) == (out_b is None)
        if out_a is not None:
            assert np.array_equal(out_a, out_b)
            return
    with pytest.raises(StopIteration):
        next(rb)


@pytest.mark.parametrize("seed", range(24))
def test_incremental_cone_is_incremental_unbounded_on_its_states(seed: int) -> None:
    seen = 0
    for new, region, vals, r_prev, changed in updates(seed):
        reverse = reverse_graph(new)
        positive = np.asarray(positive_region(new, region, reverse), dtype=bool)
        full = incremental.incremental_unbounded(
            new, new, vals.V, vals.Q, vals.error, region=region, previous_region=r_prev,
            known=(new.n_states, changed.copy()), reverse=reverse, positive=positive,
        )  # fmt: skip
        cone = incremental.incremental_cone(
            new, vals.V, vals.error, region=region, previous_region=r_prev,
            changed=changed.copy(), reverse=reverse, positive=positive,
        )  # fmt: skip
        assert (full is None) == (cone is None)
        if full is None or cone is None:
            continue
        seen += 1
        states = cone.states
        assert full.affected_states is not None
        assert np.array_equal(states, full.affected_states)
        n_a = new.n_actions
        q_full = np.asarray(full.values.Q).reshape(-1, n_a)
        assert np.array_equal(cone.Q, q_full[states])
        assert np.array_equal(cone.V, np.asarray(full.values.V)[states])
        assert cone.error == full.values.error and cone.iterated == full.iterated
        assert cone.iterations == full.values.iterations
        assert np.array_equal(cone.positive, positive)
        # off the recomputed states the values are the previous ones, bit for bit
        off = np.ones(new.n_states, dtype=bool)
        off[states] = False
        assert np.array_equal(np.asarray(full.values.V)[off], np.asarray(vals.V)[off])
        q_prev = np.asarray(vals.Q).reshape(-1, n_a)
        assert np.array_equal(q_full[off], q_prev[off])
        # what absorb writes from the cone alone (V: the best Q, 1 on W) is the full V
        V = np.array(vals.V, dtype=np.float64)
        V[states] = cone.Q.max(axis=1, initial=0.0)
        V[states[region[states]]] = 1.0
        assert np.array_equal(V, np.asarray(full.values.V))
        assert cone_of_matches(full, cone)
    assert seen >= 2


def cone_of_matches(full: Any, cone: Any) -> bool:
    conv = incremental.cone_of(full)
    assert conv is not None
    return bool(
        np.array_equal(conv.states, cone.states)
        and np.array_equal(conv.Q, cone.Q)
        and np.array_equal(conv.V, cone.V)
        and conv.error == cone.error
    )


def test_incremental_cone_checks_its_lengths() -> None:
    new, region, vals, r_prev, changed = next(iter(updates(1)))
    with pytest.raises(ValueError, match="one entry per state"):
        incremental.incremental_cone(
            new, vals.V[:-1], vals.error, region=region, previous_region=r_prev,
            changed=changed, reverse=reverse_graph(new),
        )  # fmt: skip


def python_cone(cone: Any) -> Any:
    """``cone`` with the compiled head start switched off (the Python runner alone)."""

    class Plain(type(cone)):  # type: ignore[misc]
        compiled = False

    cone.__class__ = Plain
    return cone


@needs_kernels
@pytest.mark.parametrize("seed", range(16))
def test_compiled_head_is_the_python_runner(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """_solve_cone with and without the compiled head start: the same values, bit for bit,
    and the same sweep count; the cone's first turns stepped by ``_Cone.head`` with a few
    turns at a time, then continued by the Python runner, give the Python runner's result
    at the same turn (certified or given up), also with a tolerance that makes certificates
    fail (threshold / attempts carried over)."""
    rng = np.random.default_rng(100 + seed)
    for new, vals, U, depth, todo, y in cones(seed, 4, leavers=True):
        y[U] = np.clip(y[U] + rng.normal(0, 0.05, U.size), 0.0, 1.0)  # a poor guess too
        for tol, pe in ((1e-10, float(vals.error)), (1e-16, 0.0)):
            for head in (incremental.HEAD, 3, 1, 0):  # (short ones: the race goes on after it)
                a, b = y.copy(), y.copy()
                monkeypatch.setattr(incremental, "HEAD", head)
                got = incremental._solve_cone(new, a, U, depth[U], todo, pe, tol, 100_000)
                cone_b = python_cone(incremental._Cone(new, U, depth[U], todo))
                assert not cone_b.compiled
                want = solve_with(cone_b, b, pe, tol, head)
                assert got == want
                assert np.array_equal(a, b)
            for turns in (1, 2, 3, 5, 31):
                stepped(new, U, depth[U], todo, y, pe, tol, turns)
            # a loose first threshold: certificates of poor values fail, attempts run out
            for thr0, att0 in ((0.5, 2), (0.5, 1), (1e-3, 3)):
                for turns in (1, 2, 7):
                    stepped(new, U, depth[U], todo, y, pe, tol, turns, thr0, att0)


def solve_with(cone: Any, y: np.ndarray, pe: float, tol: float, head: int) -> int | None:
    """``_solve_cone``'s race on a given cone (the Python head), the values into ``y``."""
    x = cone.vector(y)
    low = x.copy()
    low[cone.states] = 0.0
    runners = [
        incremental._cone_runner(cone, x, pe, tol, monotone=False),
        incremental._cone_runner(cone, low, pe, tol, monotone=True),
        incremental._policy_runner(cone, x.copy(), pe, tol),
    ]
    won, iterations = incremental.race(runners, 100_000, head)
    if won is None:
        return None
    y[cone.products] = won[cone.states]
    return iterations


def stepped(
    new: Any,
    U: Any,
    rank: Any,
    todo: Any,
    y: Any,
    pe: float,
    tol: float,
    k: int,
    thr0: float | None = None,
    att0: int = incremental.ATTEMPTS,
) -> None:
    """The plain runner alone, in Python, against ``_Cone.head`` ``k`` turns at a time
    (from the threshold ``thr0``, default tol / 4, and ``att0`` attempts)."""
    ref_cone = incremental._Cone(new, U, rank, todo)
    x_ref = ref_cone.vector(y)
    runner = incremental._cone_runner(ref_cone, x_ref, pe, tol, monotone=False, attempts=att0,
                                      threshold=thr0)  # fmt: skip
    ref_turns, ref_out = 0, None
    for out in runner:
        ref_turns += 1
        if out is not None:
            ref_out = out
            break
    cone = incremental._Cone(new, U, rank, todo)
    x = cone.vector(y)
    shift = max(tol / 2.0, pe)
    threshold = tol / 4.0 if thr0 is None else thr0
    attempts, turns, out = att0, 0, None
    while True:
        status, used, threshold, attempts, mid = cone.head(x, shift, pe, threshold, attempts, k)
        turns += used
        assert used <= k
        if status == 1:
            out = mid
            break
        if status == 2:
            break
        assert status == 0 and used == k
    assert turns == ref_turns and (out is None) == (ref_out is None)
    if out is not None and ref_out is not None:
        assert np.array_equal(out, ref_out)
    assert np.array_equal(x, x_ref)


@needs_kernels
def test_cone_head_refuses_bad_input() -> None:
    assert kernels is not None
    order = np.arange(2, dtype=np.int64)
    ptr = np.array([0, 1, 2, 2, 2], dtype=np.int64)  # 4 states x 1 action: 0 -> 2, 1 -> 3
    succ = np.array([2, 3], dtype=np.int64)
    prob = np.array([0.5, 0.5])
    held = np.zeros(4, dtype=bool)

    def call(**kw: Any) -> Any:
        args: dict[str, Any] = dict(
            order=order, ptr=ptr, succ=succ, prob=prob, n_a=1, held=held, x=np.ones(4),
            out=np.empty(2), lo=np.empty(4), hi=np.empty(4), mid=np.empty(4),
        )  # fmt: skip
        args.update(kw)
        return kernels.cone_head(
            args["order"], args["ptr"], args["succ"], args["prob"], args["n_a"], args["held"],
            args["x"], 1e-10, 0.0, 1e-15, 1e-10, 8, 32, args["out"], args["lo"], args["hi"],
            args["mid"],
        )  # fmt: skip

    status, used, _thr, _att = call()
    assert status == 1 and used >= 1
    with pytest.raises(ValueError, match="out of range"):
        call(succ=np.array([2, 4], dtype=np.int64))
    with pytest.raises(ValueError, match="out of range"):
        call(succ=np.array([2, -1], dtype=np.int64))
    with pytest.raises(ValueError, match="out of range"):
        call(order=np.array([0, 4], dtype=np.int64))
    with pytest.raises(ValueError, match="out of range"):
        call(ptr=np.array([0, 1, 3, 2, 2], dtype=np.int64))  # a row past the entries
    with pytest.raises(ValueError, match="len"):
        call(ptr=ptr[:-1])
    with pytest.raises(ValueError, match="len"):
        call(held=np.zeros(3, dtype=bool))
    with pytest.raises(ValueError, match="len"):
        call(out=np.empty(1))
    with pytest.raises(ValueError, match="len"):
        call(mid=np.empty(5))
    with pytest.raises(ValueError, match="len"):
        call(n_a=0)
    with pytest.raises(TypeError, match="int64"):
        call(succ=succ.astype(np.int32))
    with pytest.raises(TypeError, match="float64"):
        call(prob=prob.astype(np.float32))
    with pytest.raises(TypeError, match="writable"):
        ro = np.ones(4)
        ro.flags.writeable = False
        call(x=ro)


@needs_kernels
@pytest.mark.parametrize("seed", range(12))
def test_compiled_policy_runner_is_the_numpy_one(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``_policy_runner`` on a compiled cone (``policy_greedy``, ``policy_chain``,
    ``_Cone.settled``) against its numpy steps on the same cone: the same x after every
    step and the same result at the same step, from poor guesses; with ``BAND_WORK`` = 0
    both solve every chain by scipy's LU."""
    pytest.importorskip("scipy")
    rng = np.random.default_rng(200 + seed)
    for band_work in (incremental.BAND_WORK, 0):
        monkeypatch.setattr(incremental, "BAND_WORK", band_work)
        for new, vals, U, depth, todo, y in cones(seed, 6):
            y[U] = rng.random(U.size)
            pe = float(vals.error)
            a_cone = incremental._Cone(new, U, depth[U], todo)
            b_cone = python_cone(incremental._Cone(new, U, depth[U], todo))
            assert a_cone.compiled and not b_cone.compiled
            xa, xb = a_cone.vector(y), b_cone.vector(y)
            ra = incremental._policy_runner(a_cone, xa, pe, 1e-10)
            rb = incremental._policy_runner(b_cone, xb, pe, 1e-10)
            assert_lockstep(ra, rb, xa, xb)


@needs_kernels
def test_policy_kernels_refuse_bad_input() -> None:
    assert kernels is not None
    ptr = np.array([0, 1, 2, 2, 2], dtype=np.int64)  # local rows: 2 states x 2 actions
    succ = np.array([1, 2], dtype=np.int64)
    prob = np.array([0.5, 0.5])
    x, choice, best = np.ones(3), np.zeros(2, dtype=np.int64), np.empty(2, dtype=np.int64)
    assert kernels.policy_greedy(ptr, succ, prob, 2, x, choice, False, 0.0, best)
    assert best.tolist() == [0, 0]
    assert not kernels.policy_greedy(ptr, succ, prob, 2, x, choice, True, 0.0, best)
    assert kernels.policy_chain(ptr, succ, prob, 2, x.copy(), choice, 1e9) == 0
    assert kernels.policy_chain(ptr, succ, prob, 2, x.copy(), choice, 0.0) == 1  # too wide
    loop = np.array([0, 1, 1, 2, 2], dtype=np.int64)  # 0 <-> 1 with weight 1: singular
    ones = np.ones(2)
    y = x.copy()
    assert kernels.policy_chain(loop, np.array([1, 0], dtype=np.int64), ones, 2, y, choice,
                                1e9) == 2  # fmt: skip
    assert np.array_equal(y, x)  # (not written)
    for fn in (kernels.policy_greedy, kernels.policy_chain):
        extra: tuple[Any, ...] = (False, 0.0, best) if fn is kernels.policy_greedy else (1e9,)
        with pytest.raises(ValueError, match="out of range"):
            fn(ptr, np.array([1, 3], dtype=np.int64), prob, 2, x, choice, *extra)
        with pytest.raises(ValueError, match="out of range"):
            fn(ptr, np.array([1, -2], dtype=np.int64), prob, 2, x, choice, *extra)
        with pytest.raises(ValueError, match="out of range"):
            fn(np.array([0, 1, 3, 2, 2], dtype=np.int64), succ, prob, 2, x, choice, *extra)
        with pytest.raises(ValueError, match="len"):
            fn(ptr[:3], succ, prob, 2, x, choice, *extra)
        with pytest.raises(ValueError, match="len"):
            fn(ptr, succ, prob[:1], 2, x, choice, *extra)
        with pytest.raises(ValueError, match="n_actions"):
            fn(ptr, succ, prob, 0, x, choice, *extra)
        with pytest.raises(TypeError, match="int64"):
            fn(ptr, succ.astype(np.int32), prob, 2, x, choice, *extra)
    with pytest.raises(ValueError, match="out of range"):  # a choice past the actions
        kernels.policy_greedy(ptr, succ, prob, 2, x, np.array([0, 2]), True, 0.0, best)
    with pytest.raises(ValueError, match="out of range"):
        kernels.policy_chain(ptr, succ, prob, 2, x, np.array([0, -1]), 1e9)
    with pytest.raises(ValueError, match="len"):
        kernels.policy_greedy(ptr, succ, prob, 2, x, choice[:1], False, 0.0, best)
    with pytest.raises(TypeError, match="writable"):
        ro = np.ones(3)
        ro.flags.writeable = False
        kernels.policy_chain(ptr, succ, prob, 2, ro, choice, 1e9)


@needs_kernels
@pytest.mark.parametrize("seed", range(8))
def test_compiled_local_space_is_the_numpy_one(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """``_Cone``'s local space by ``cone_local`` against its numpy lines: the same arrays
    (local states, row pointers, entries, held marks) on random cones of random products,
    with int32 and int64 successors."""
    from ltlshield.automata.translate import translate
    from ltlshield.mdp.generate import random_mdp

    rng = np.random.default_rng(300 + seed)
    mdp = random_mdp(int(rng.integers(5, 80)), int(rng.integers(1, 4)), seed=seed,
                     props=("bad",), label_density=0.2)  # fmt: skip
    product = build_product(translate("G !(bad & X bad)"), mdp)
    for share in (0.05, 0.3, 1.0):
        U = np.flatnonzero(rng.random(product.n_states) < share)
        if not U.size:
            continue
        rank = rng.integers(0, 5, size=U.size)
        todo = rng.random(product.n_states) < 0.7
        got = incremental._Cone(product, U, rank, todo)
        monkeypatch.setattr(incremental._Cone, "_local_compiled", lambda *a: False)
        want = incremental._Cone(product, U, rank, todo)
        monkeypatch.undo()
        for name in ("_local", "row_ptr", "succ", "prob", "held", "states", "products"):
            a, b = getattr(got, name), getattr(want, name)
            assert a.dtype == b.dtype and np.array_equal(a, b), name
        wide = product.succ.astype(np.int64)
        assert kernels is not None
        m, e = U.size, got.succ.size
        n_a = product.n_actions
        out = [np.empty(m + e, np.int64), np.empty((m + e) * n_a + 1, np.int64),
               np.empty(e, np.int64), np.empty(e), np.empty(m + e, bool)]  # fmt: skip
        size = kernels.cone_local(U, product.row_ptr, wide, product.prob, n_a, todo, *out)
        assert size == got._local.size and np.array_equal(out[2], got.succ)


@needs_kernels
def test_cone_local_refuses_bad_input() -> None:
    assert kernels is not None
    ptr = np.array([0, 1, 2, 2], dtype=np.int64)  # 3 states x 1 action: 0 -> 1, 1 -> 2
    succ = np.array([1, 2], dtype=np.int64)
    prob = np.ones(2)
    todo = np.ones(3, dtype=bool)

    def call(U: Any, ptr: Any = ptr, succ: Any = succ, room: int = 0, **kw: Any) -> Any:
        k = 8 + room
        bufs = [np.empty(k, np.int64), np.empty(k + 1, np.int64), np.empty(k, np.int64),
                np.empty(k), np.empty(k, bool)]  # fmt: skip
        bufs = [b[: max(0, b.size + room - 8)] if room < 0 else b for b in bufs]
        return kernels.cone_local(np.asarray(U, np.int64), ptr, succ, kw.get("prob", prob), 1,
                                  kw.get("todo", todo), *bufs)  # fmt: skip

    assert call([0]) == 2 and call([0, 1]) == 3 and call([]) == 0
    with pytest.raises(ValueError, match="ascending"):
        call([1, 0])
    with pytest.raises(ValueError, match="ascending"):
        call([0, 0])
    with pytest.raises(ValueError, match="ascending"):
        call([3])
    with pytest.raises(ValueError, match="ascending"):
        call([-1])
    with pytest.raises(ValueError, match="range"):
        call([0], ptr=np.array([0, 3, 2, 2], dtype=np.int64))
    with pytest.raises(ValueError, match="successor"):
        call([0], succ=np.array([3, 2], dtype=np.int64))
    with pytest.raises(ValueError, match="successor"):
        call([1], succ=np.array([1, -1], dtype=np.int32))
    with pytest.raises(ValueError, match="too short"):
        call([0, 1], room=-7)
    with pytest.raises(ValueError, match="len"):
        call([0], ptr=ptr[:-1])
    with pytest.raises(ValueError, match="len"):
        call([0], prob=np.ones(1))
    with pytest.raises(TypeError, match="bool"):
        call([0], todo=np.ones(3))


@needs_kernels
@pytest.mark.parametrize("seed", range(8))
def test_compiled_positive_region_and_rows(seed: int) -> None:
    """``positive_region`` with the reverse graph (one compiled backward search) is its
    numpy frontier rounds' set, and ``_rows_q`` (one ``warm_sweeps`` call) is
    ``rows_matvec``'s floats, with the kernels on and off."""
    from ltlshield.solve.rows import rows_matvec

    rng = np.random.default_rng(400 + seed)
    for new, region, vals, _r_prev, _changed in updates(seed, 3):
        reverse = reverse_graph(new)
        other = rng.random(new.n_states) < 0.1  # any set, not only W
        with native.disabled():
            want = np.asarray(positive_region(new, region, reverse), dtype=bool)
            want_other = np.asarray(positive_region(new, other, None), dtype=bool)
        assert np.array_equal(positive_region(new, region, reverse), want)
        assert np.array_equal(positive_region(new, region), want)  # (no reverse: numpy)
        assert np.array_equal(positive_region(new, other, reverse), want_other)
        states = np.flatnonzero(rng.random(new.n_states) < 0.4)
        y = np.asarray(vals.V, dtype=np.float64) * rng.random(new.n_states)
        n_a = new.n_actions
        rows = (states[:, None] * n_a + np.arange(n_a)).ravel()
        ref = rows_matvec(new)(rows)(y).reshape(-1, n_a)
        assert np.array_equal(incremental._rows_q(new, states, y), ref)
        with native.disabled():
            assert np.array_equal(incremental._rows_q(new, states, y), ref)


@pytest.mark.parametrize("seed", range(6))
def test_widths_with_and_without_kernels(seed: int) -> None:
    """skipunbounded._widths (``row_leaves`` with the kernels): the same widths as numpy."""
    from ltlshield.shield.skipbound import EPS
    from ltlshield.shield.skipunbounded import UNBOUNDED_TOL, _widths

    rng = np.random.default_rng(500 + seed)
    for new, region, _vals, _r_prev, _changed in updates(seed, 3):
        positive = np.asarray(positive_region(new, region, reverse_graph(new)), dtype=bool)
        states = np.flatnonzero(rng.random(new.n_states) < 0.5)
        got = _widths(new, states, region, positive, 3e-11)
        with native.disabled():
            want = _widths(new, states, region, positive, 3e-11)
        assert np.array_equal(got, want)
        assert (got[got != EPS] == 3e-11 + UNBOUNDED_TOL + EPS).all()
        assert (_widths(new, states, region, None, 3e-11) == 3e-11 + UNBOUNDED_TOL + EPS).all()


@needs_kernels
@pytest.mark.parametrize("seed", range(8))
def test_compiled_sweeping_turns_are_the_python_ones(seed: int) -> None:
    """``_cone_runner`` on a compiled cone (each turn one ``cone_head`` call, plain or
    monotone) against the Python runner on the same cone: the same x after every turn and
    the same result at the same turn, also from loose thresholds (failed certificates)."""
    rng = np.random.default_rng(600 + seed)
    for new, _vals, U, depth, todo, y in cones(seed, 4):
        y[U] = rng.random(U.size)
        for monotone in (False, True):
            for threshold, attempts in ((None, 8), (0.5, 2), (1e-3, 1)):
                a_cone = incremental._Cone(new, U, depth[U], todo)
                b_cone = python_cone(incremental._Cone(new, U, depth[U], todo))
                xa, xb = a_cone.vector(y), b_cone.vector(y)
                if monotone:
                    xa[a_cone.states] = xb[b_cone.states] = 0.0
                kw: dict[str, Any] = dict(monotone=monotone, attempts=attempts, threshold=threshold)
                ra = incremental._cone_runner(a_cone, xa, 1e-12, 1e-10, **kw)
                rb = incremental._cone_runner(b_cone, xb, 1e-12, 1e-10, **kw)
                assert_lockstep(ra, rb, xa, xb)


@needs_kernels
@pytest.mark.parametrize("seed", range(8))
def test_compiled_cone_start_is_the_numpy_one(seed: int) -> None:
    """``_online.cone_start`` (``_cone_values``' masks, backward search and start vector in
    one call) gives ``_start``'s arrays bit for bit, the seeds written alike, also with
    random values, seeds and sets that are not W (and NaN, negative or > 1 values)."""
    rng = np.random.default_rng(500 + seed)
    for new, region, vals, r_prev, changed in updates(seed, 4):
        reverse = reverse_graph(new)
        positive = np.asarray(positive_region(new, region, reverse), dtype=bool)
        V = np.array(vals.V, dtype=np.float64)
        odd = rng.random(new.n_states) < 0.1
        V[odd] = rng.choice([np.nan, -0.5, 1.5, -0.0, 0.0, 1.0], int(odd.sum()))
        cases = [(changed | (r_prev != region), region, positive)]
        cases.append((rng.random(new.n_states) < 0.05, rng.random(new.n_states) < 0.3,
                      rng.random(new.n_states) < 0.7))  # fmt: skip
        for seeds, w, pos in cases:
            a, b = seeds.copy(), seeds.copy()
            got = incremental._start(V, a, w, pos, reverse, new.n_actions)
            with native.disabled():
                want = incremental._start(V, b, w, pos, reverse, new.n_actions)
            assert np.array_equal(a, b)
            for x, y in zip(got[:5], want[:5], strict=True):
                assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f")
                if x.dtype.kind == "f":
                    assert np.array_equal(np.signbit(x), np.signbit(y))
            assert got[5] == want[5]


@needs_kernels
def test_cone_start_refuses_bad_input() -> None:
    online = native.online()
    assert online is not None
    rev_ptr = np.array([0, 0, 1, 2], dtype=np.int64)  # 3 states x 1 action: 1 <- 0, 2 <- 1
    rev_rows = np.array([0, 1], dtype=np.int64)
    V, mask = np.full(3, 0.5), np.ones(3, dtype=bool)

    def call(*, n: int = 3, n_a: int = 1, **kw: Any) -> Any:
        outs = [np.empty(n, bool), np.empty(n, np.int64), np.empty(n), np.empty(n, np.int64),
                np.empty(n, np.int64)]  # fmt: skip
        for i, name in enumerate(("todo", "depth", "y", "affected", "cone")):
            outs[i] = kw.get(name, outs[i])
        return online.cone_start(kw.get("V", V), kw.get("seeds", mask.copy()), ~mask, mask,
                                 kw.get("rev_ptr", rev_ptr), kw.get("rev_rows", rev_rows), n_a,
                                 *outs)  # fmt: skip

    assert call() == (3, 3, 3)
    with pytest.raises(ValueError, match="len"):
        call(n=2)
    with pytest.raises(ValueError, match="len"):
        call(rev_ptr=rev_ptr[:-1])
    with pytest.raises(ValueError, match="n_actions"):
        call(n_a=0)
    with pytest.raises(ValueError, match="range"):
        call(rev_rows=np.array([0, 7], dtype=np.int64))
    with pytest.raises(ValueError, match="range"):
        call(rev_ptr=np.array([0, 3, 1, 2], dtype=np.int64))
    with pytest.raises(TypeError, match="int64"):
        call(depth=np.empty(3, np.int32))
    with pytest.raises(TypeError, match="float64"):
        call(V=np.ones(3, np.float32))
    with pytest.raises(TypeError, match="bool"):
        call(seeds=np.ones(3))
    with pytest.raises(TypeError, match="writable"):
        ro = np.empty(3)
        ro.flags.writeable = False
        call(y=ro)
