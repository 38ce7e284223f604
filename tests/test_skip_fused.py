"""The fused skip test (shield/skipfused.py, ``_online.skip_absorb``) gives what the stages
give: on chains of count updates on random models, a skipper whose tests go through the
fused call and one whose tests go through the stages (``_changed_product_rows``,
``_exact_compiled``, ``apply_rows``, ``absorb_deferred``) end each test with the same check
and bit-for-bit the same solver state and held work; online walks with both give the same
log and tables; bad input to the kernel is a ValueError / TypeError."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest
from test_online_skip import audited_walk
from test_skip_absorb import chain_start
from test_solve_warm import add_counts

import ltlshield.shield.online as online_module
import ltlshield.shield.skipbound as skipbound
import ltlshield.shield.skipunbounded as skipunbounded
from ltlshield.mdp.estimate import estimate
from ltlshield.shield.replaced import replaced
from ltlshield.shield.skipbound import rows_of
from ltlshield.shield.skipunbounded import OnlineSkipper
from ltlshield.shield.synthesis import SolverState
from ltlshield.solve.native import online

pytestmark = [
    pytest.mark.filterwarnings("ignore::ltlshield.shield.runtime.ShieldWarning"),
    pytest.mark.skipif(online() is None, reason="compiled kernels not built"),
]


def _arrays(state: SolverState) -> dict[str, Any]:
    p = state.product
    assert p is not None
    out = {
        "V": state.V, "Q": state.Q, "W": state.almost_sure, "ptr": p.row_ptr, "succ": p.succ,
        "prob": p.prob, "mdp_ptr": p.mdp.row_ptr, "mdp_succ": p.mdp.succ, "mdp_prob": p.mdp.prob,
    }  # fmt: skip
    if state.action_mask is not None:
        out["actions"] = state.action_mask
    if state.reverse is not None:
        out["rev_ptr"], out["rev_rows"] = state.reverse
    return out


def _same_state(a: SolverState, b: SolverState) -> None:
    got, want = _arrays(a), _arrays(b)
    assert got.keys() == want.keys()
    for key in want:
        x, y = np.asarray(got[key]), np.asarray(want[key])
        assert x.shape == y.shape and x.dtype == y.dtype, key
        assert np.array_equal(x.view(np.uint8), y.view(np.uint8)), key  # bit for bit
    assert (a.table is None) == (b.table is None) and (a.shielded is None) == (b.shielded is None)
    assert a.error == b.error


def _same_check(a: Any, b: Any) -> None:
    for field in ("fixed", "cone", "reason", "exact", "absorbed"):
        assert getattr(a, field) == getattr(b, field), field
    assert a.bound == b.bound or (np.isnan(a.bound) and np.isnan(b.bound))
    for field in ("states", "q"):
        x, y = getattr(a, field), getattr(b, field)
        assert (x is None) == (y is None)
        if x is not None:
            assert np.array_equal(x, y), field


RETABLED = [0]  # (lockstep: failed tests re-tabled from the absorbed values, counted)


class Counting(OnlineSkipper):
    """An ``OnlineSkipper`` counting the tests its fused call answered (``fused``: on)."""

    def __init__(self, fused: bool) -> None:
        super().__init__()
        self.use_fused, self.answered = fused, 0

    def _fused(self, synth: Any, new: Any) -> Any:
        if not self.use_fused:
            return None
        check = super()._fused(synth, new)
        self.answered += check is not None
        return check


def lockstep(seed: int, steps: int = 8, settle_share: float = 1.0, finish: bool = False) -> int:
    """A chain of count updates tested by a fused and a staged skipper side by side (each
    with its own synthesizer); every test compared; the fused answers. ``settle_share``: the
    share of the skipped tests after which the states are compared and ``settled`` runs
    (reading a fused skip's state builds it: its held buffers made plain CSR in place,
    ``skipfused.Pending``); with a small share the fused skips run one after the other on
    rows moved past the entries in use (``Held.ends``), and the last ones are compared.
    ``finish``: tests run with ``check_rows(finish=True)``, and a failed test absorbed all
    the same is re-tabled by both (``retabled``: the tables and states compared)."""
    rng, _rule, counts, make, _, _ = chain_start(seed, True)
    when = np.random.default_rng(seed + 1000)
    synths = [make(), make()]
    for s in synths:
        s.run(counts)
    skippers = [Counting(True), Counting(False)]
    for step in range(steps):
        counts, rows = add_counts(counts, rng, int(rng.integers(1, 4)))
        new = rows_of(estimate(counts), np.array(sorted(rows)))
        checks = [
            k.check_rows(s, new, finish=finish) for k, s in zip(skippers, synths, strict=True)
        ]
        _same_check(*checks)
        if not checks[0].fixed and checks[0].absorbed:  # (finish: the failed test's table)
            done = [k.retabled(s) for k, s in zip(skippers, synths, strict=True)]
            assert (done[0] is None) == (done[1] is None)
            if done[0] is not None and done[1] is not None:
                assert np.array_equal(done[0][1], done[1][1])
                assert done[0][0].entries == done[1][0].entries
                _same_state(synths[0].state, synths[1].state)  # type: ignore[arg-type]
                RETABLED[0] += 1
                continue
        if checks[0].fixed and step < steps - 1 and when.random() >= settle_share:
            continue  # (the fused skipper's state not read: the next skip moves rows again)
        _same_state(synths[0].state, synths[1].state)  # type: ignore[arg-type]
        held = [k._held for k in skippers]
        assert (held[0] is None) == (held[1] is None)
        if held[0] is not None and held[1] is not None:
            assert np.array_equal(held[0].states, held[1].states)
            assert np.array_equal(held[0].grown, held[1].grown)
            assert len(held[0].added) == len(held[1].added)
            for x, y in zip(held[0].added, held[1].added, strict=True):
                assert np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1])
        states = [k.settled(s) for k, s in zip(skippers, synths, strict=True)]
        assert states[0] is not None and states[1] is not None
        for name in ("shielded", "allowed"):  # what settle gives from the held work
            x, y = getattr(states[0], name), getattr(states[1], name)
            assert (x is None) == (y is None) and (x is None or np.array_equal(x, y)), name
        if not checks[0].fixed:  # re-synthesize both (as OnlineShield does)
            for k, s in zip(skippers, synths, strict=True):
                k.settle(s)
                s.run(counts, changed_rows=sorted(range(len(counts.states) * len(counts.actions))))
    return skippers[0].answered


def test_fused_tests_equal_the_stages() -> None:
    answered = sum(lockstep(seed) for seed in range(40))
    assert answered > 20  # the fused call answered many of them


def test_fused_chains_with_moved_rows_equal_the_stages(monkeypatch: pytest.MonkeyPatch) -> None:
    """Fused skips one after the other on buffers with gaps (rows that grew moved past the
    entries in use, ``Held.ends``; the fused skipper's state read and settled only now and
    then), with room for a few moves only (``absorb.ROOM``: out of room, the stages run on
    the state built), equal the stages bit for bit; the states read in between are built
    plain CSR (``skipfused.Pending``)."""
    kernel: Any = online()
    on_gaps = [0]

    class Spy:
        def __getattr__(self, name: str) -> Any:
            return getattr(kernel, name)

        def skip_absorb(self, ins: Any, work: Any, params: Any) -> Any:
            pointers = (ins[0], ins[14], ins[19])
            on_gaps[0] += any(not np.array_equal(e, p[1:]) for e, p in zip(
                ins[28:31], pointers, strict=True))  # fmt: skip
            return kernel.skip_absorb(ins, work, params)

    monkeypatch.setattr(skipunbounded, "online", lambda: Spy())
    answered = sum(lockstep(seed, steps=14, settle_share=0.2) for seed in range(40))
    assert answered > 40 and on_gaps[0] > 50  # (fused skips on rows moved by earlier ones)


def test_failed_fused_tests_finish_as_the_stages() -> None:
    """``check_rows(finish=True)``: a fused test whose decisions change gives the stages'
    failed check, and absorbs it all the same when finishable (the kernel resumes from its
    work arrays); ``retabled`` then gives the stages' table and state, bit for bit, with
    and without moved rows."""
    RETABLED[0] = 0
    answered = sum(lockstep(seed, steps=10, finish=True) for seed in range(30))
    answered += sum(lockstep(seed, steps=10, settle_share=0.2, finish=True) for seed in range(30))
    assert answered > 40 and RETABLED[0] > 5


def _walks_fused_and_not(
    monkeypatch: pytest.MonkeyPatch, seed: int
) -> list[tuple[Any, list[Counting]]]:
    """The audited walk of ``seed`` with the fused call on, then off: each shield and the
    skippers it made."""
    walks = []
    for fused in (True, False):
        made: list[Counting] = []

        def skipper(*a: Any, _fused: bool = fused, _made: list = made, **k: Any) -> Any:
            _made.append(Counting(_fused))
            return _made[-1]

        monkeypatch.setattr(online_module, "OnlineSkipper", skipper)
        walks.append((audited_walk(seed, "max-risk", finite=True, steps=1500), made))
    return walks


def test_online_walks_equal_with_and_without_the_fused_call(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Online walks give the same log and final table with the fused call on and off; no
    decision lost. The stages' probe of the unsafe state is off (the fused call runs none,
    also on these small products: its failed checks give the cone instead)."""
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)
    monkeypatch.setattr(skipbound, "PROBE_MAX", 0)
    answered = 0
    for seed in range(4):
        logs = []
        for shield, made in _walks_fused_and_not(monkeypatch, seed):
            assert shield.lost == 0
            answered += sum(k.answered for k in made)
            entries = [(e.step, e.kind, e.changed, e.absorbed, e.recomputed, e.not_skipped)
                       for e in shield.log]  # fmt: skip
            assert shield.table is not None
            logs.append((entries, shield.table.entries))
        assert logs[0] == logs[1]
    assert answered > 0


def test_small_products_take_the_fused_call_with_the_stages_skips(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """On products of at most ``PROBE_MAX`` states, where the stages probe the unsafe state
    first, the fused call answers the tests all the same: the same tests skip as with the
    stages and their probe, and no skip loses a decision (audited by full syntheses)."""
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)
    answered = 0
    for seed in range(4):
        skipped = []
        walks = _walks_fused_and_not(monkeypatch, seed)
        answered += sum(k.answered for k in walks[0][1])  # (the fused walk's skippers)
        for shield, _ in walks:
            assert shield.lost == 0 and shield.checked > 0
            skipped.append([e.step for e in shield.log if e.kind == "skipped"])
        assert skipped[0] == skipped[1]
    assert answered > 0


def test_replaced_equals_dataclasses_replace() -> None:
    *_, synth, _ = chain_start(3, True)
    state = synth.state
    assert state is not None and state.product is not None
    for value, changes in (
        (state, {"V": state.V.copy(), "table": None}),
        (state.product, {"prob": state.product.prob.copy()}),
        (state.product.mdp, {"succ": state.product.mdp.succ[:1]}),
    ):
        got, want = replaced(value, **changes), dataclasses.replace(value, **changes)
        assert type(got) is type(want) and vars(got).keys() == vars(want).keys()
        assert all(vars(got)[k] is vars(want)[k] for k in vars(want))
    with pytest.raises(TypeError):
        replaced(state, no_such_field=1)


def _kernel_call(seed: int = 1) -> tuple[Any, Any, Any]:
    """One skip_absorb call's arguments from a chain (the state held by the skipper)."""
    rng, _, counts, _, synth, _ = chain_start(seed, True)
    skipper = OnlineSkipper()
    calls: list[tuple[Any, Any, Any]] = []
    kernel: Any = online()
    real = kernel.skip_absorb

    class Spy:
        def __getattr__(self, name: str) -> Any:
            return getattr(kernel, name)

        def skip_absorb(self, ins: Any, work: Any, params: Any) -> Any:
            calls.append((tuple(np.copy(x) if x is not None else None for x in ins),
                          tuple(np.copy(x) for x in work), params))  # fmt: skip
            return real(ins, work, params)

    import ltlshield.shield.skipunbounded as su

    original = su.online
    su.online = lambda: Spy()  # type: ignore[assignment,return-value]
    try:
        for _ in range(12):
            counts, rows = add_counts(counts, rng, 2)
            new = rows_of(estimate(counts), np.array(sorted(rows)))
            if not skipper.check_rows(synth, new).fixed:
                skipper.settle(synth)
                synth.run(counts, changed_rows=sorted(range(len(counts.states) * 4)))
            if calls:
                break
    finally:
        su.online = original
    assert calls
    return calls[0]


# the state's entry arrays, the buffers they are the beginnings of and the row pointers
# whose last items are their lengths (skip_absorb's inputs; fused_skip passes them as None)
_VIEWS = ((1, 21, 0), (2, 22, 0), (15, 23, 14), (16, 24, 14), (20, 25, 19))


def _with_views(a: list[Any]) -> list[Any]:
    """``a`` with the entry arrays given as views of its buffers (the explicit form)."""
    for view, buf, ptr in _VIEWS:
        a[view] = a[buf][: int(a[ptr][-1])]
    return a


def test_skip_absorb_refuses_bad_input() -> None:
    kernel: Any = online()
    ins, work, params = _kernel_call()

    def call(
        i: int | None = None, x: Any = None, w: int | None = None, y: Any = None, views: bool = True
    ) -> Any:
        a: list[Any] = [v.copy() if v is not None else None for v in ins]
        if views:  # (the views again, of the copied buffers; else None as fused_skip's)
            a = _with_views(a)
        b = [v.copy() for v in work]
        if i is not None:
            a[i] = x
        if w is not None:
            b[w] = y
        return kernel.skip_absorb(tuple(a), tuple(b), params)

    assert all(ins[view] is None for view, _, _ in _VIEWS)  # (fused_skip's form)
    assert call()[0] in (0, 1, 2, 10, 11, 12, 13, 14, 20, 21, 22, 30)
    assert call() == call(views=False)  # (None: the same entries, cut by the kernel)
    for _, buf, ptr in _VIEWS:  # None, and the row pointer's last item past its buffer
        past = ins[ptr].copy()
        past[-1] = ins[buf].size + 1
        with pytest.raises(ValueError, match="last item"):
            call(ptr, past, views=False)
        past[-1] = -1
        with pytest.raises(ValueError, match="last item"):
            call(ptr, past, views=False)
    bad = [
        (11, ins[11][:-1]),  # V too short
        (0, ins[0].astype(np.int32)),  # the MDP's row pointer not int64
        (21, ins[21].copy()),  # not the buffer the state's entries lie in
        (4, np.full_like(ins[4], 10**9)),  # a row out of range
        (14, np.full_like(ins[14], 10**6)),  # the product's row pointer out of range
        (19, np.full_like(ins[19], -3)),  # the reverse graph's pointer out of range
        (12, ins[12].astype(np.int64)),  # Q not float64
    ]
    for i, x in bad:
        with pytest.raises((ValueError, TypeError)):
            call(i, x)
    assert call(6, np.full_like(ins[6], -1))[0] == 2  # a successor not in the product
    with pytest.raises((ValueError, TypeError)):
        call(w=8, y=np.zeros(3, bool))  # changed: not one per product row
    with pytest.raises((ValueError, TypeError)):
        call(w=12, y=np.zeros(ins[11].size, np.int32))  # the cone not int64
    with pytest.raises(ValueError):
        kernel.skip_absorb(ins[:-1], work, params)
    with pytest.raises(TypeError):
        kernel.skip_absorb(ins, work, params[:-1])


def test_skip_absorb_refuses_bad_row_ends() -> None:
    kernel: Any = online()
    ins, work, params = _kernel_call()

    def call(i: int, x: Any) -> Any:
        a = _with_views([v.copy() if v is not None else None for v in ins])
        a[i] = x
        return kernel.skip_absorb(tuple(a), tuple(v.copy() for v in work), params)

    assert len(ins) == 31
    for i, x in (
        (28, ins[28][:-1]),  # the MDP's row ends: not one per row
        (29, ins[29].astype(np.int32)),  # the product's: not int64
        (30, ins[30][:-1]),  # the reverse graph's: not one per state
        (28, np.full_like(ins[28], 10**9)),  # past the entries in use
        (29, np.full_like(ins[29], -5)),  # before a row's start
        (0, np.concatenate([ins[0][:-1], ins[0][-1:] + 1])),  # entries in use != len(succ)
    ):
        with pytest.raises((ValueError, TypeError)):
            call(i, x)


def _gapped(rng: np.random.Generator, lengths: np.ndarray, dtype: Any) -> tuple[Any, ...]:
    """Rows of these lengths laid out in a random order with random gaps (skip_absorb's
    layout): (start with the entries in use last, end, succ, prob) and the plain CSR."""
    n = lengths.size
    ptr = np.zeros(n + 1, np.int64)
    np.cumsum(lengths, out=ptr[1:])
    succ = rng.integers(0, 50, int(ptr[-1])).astype(dtype)
    prob = rng.random(int(ptr[-1]))
    extra = int(rng.integers(0, 3 * n + 2))
    gaps = rng.multinomial(extra, np.full(n + 1, 1.0 / (n + 1)))
    size = int(ptr[-1]) + extra
    g_succ, g_prob = np.full(size, -7, dtype), np.full(size, np.nan)
    start, end, at = np.zeros(n + 1, np.int64), np.zeros(n, np.int64), 0
    for i, r in enumerate(rng.permutation(n)):
        at += int(gaps[i])
        lo, hi = int(ptr[r]), int(ptr[r + 1])
        start[r], end[r] = at, at + hi - lo
        g_succ[at : at + hi - lo], g_prob[at : at + hi - lo] = succ[lo:hi], prob[lo:hi]
        at += hi - lo
    start[n] = size
    return start, end, g_succ, g_prob, ptr, succ, prob


def _assert_compacts(
    kernel: Any, gapped: tuple[np.ndarray, ...], ptr: np.ndarray, succ: Any, prob: Any
) -> None:
    """``gap_compact`` of copies of ``gapped`` (start, end, succ, prob), with and without the
    probabilities, gives the plain rows (``ptr``, ``succ``, ``prob``)."""
    for with_prob in (True, False):
        s, e, x, p = (a.copy() for a in gapped)
        m = kernel.gap_compact(s, e, x, p if with_prob else None)
        assert m == int(ptr[-1]) and np.array_equal(s, ptr) and np.array_equal(e, ptr[1:])
        assert np.array_equal(x[:m], succ)
        if with_prob:
            assert np.array_equal(p[:m], prob)


def test_gap_compact_of_rows_moved_past_the_end() -> None:
    """The fused skips' own layout at scale: rows in order, the grown ones moved past the
    entries in use (some twice: a hole there too), their old places left as holes; more
    rows aside and runs than the kernel's lists first hold. Compacted, equal to the plain
    rows, with and without probabilities."""
    kernel: Any = online()
    rng = np.random.default_rng(11)
    for trial in range(8):
        n = 3000 + trial
        lengths = rng.integers(0, 4, n)
        grown = rng.random(n) < (0.02, 0.1, 0.3, 0.9)[trial % 4]
        new_len = lengths + grown * rng.integers(1, 4, n)
        ptr = np.zeros(n + 1, np.int64)
        np.cumsum(new_len, out=ptr[1:])
        want = rng.integers(0, 99, int(ptr[-1])).astype(np.int32)
        want_p = rng.random(int(ptr[-1]))
        start, end = np.zeros(n + 1, np.int64), np.zeros(n, np.int64)
        at = int(lengths.sum())
        size = at + 2 * int(new_len.sum()) + 8
        succ, prob = np.full(size, -7, np.int32), np.full(size, np.nan)
        start[:n] = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        end[:] = start[:n] + lengths
        for r in np.flatnonzero(~grown):  # in place, as they lay
            lo, w = int(start[r]), int(ptr[r])
            succ[lo : lo + lengths[r]], prob[lo : lo + lengths[r]] = (
                want[w : ptr[r + 1]],
                want_p[w : ptr[r + 1]],
            )
        for r in rng.permutation(np.flatnonzero(grown)):  # past the entries in use
            at += int(rng.integers(0, 2)) * int(new_len[r])  # (an earlier move's hole)
            w, k = int(ptr[r]), int(new_len[r])
            succ[at : at + k], prob[at : at + k] = want[w : w + k], want_p[w : w + k]
            start[r], end[r] = at, at + k
            at += k
        start[n] = at
        _assert_compacts(kernel, (start, end, succ, prob), ptr, want, want_p)


def test_gap_compact_gives_plain_rows() -> None:
    """``gap_compact`` makes any layout with gaps (rows in a random order, random gaps,
    room past the entries in use) plain CSR where it lies, equal to the rows in order."""
    kernel: Any = online()
    rng = np.random.default_rng(5)
    for trial in range(300):
        n = int(rng.integers(0, 30))
        dtype = np.int32 if trial % 2 else np.int64
        start, end, succ, prob, ptr, want_succ, want_prob = _gapped(
            rng, rng.integers(0, 5, n), dtype
        )
        room = int(rng.integers(0, 4))
        succ = np.concatenate([succ, np.zeros(room, dtype)])
        prob = np.concatenate([prob, np.zeros(room)])
        _assert_compacts(kernel, (start, end, succ, prob), ptr, want_succ, want_prob)
    start, end = np.array([0, 2, 4], np.int64), np.array([2, 4], np.int64)
    succ, prob = np.arange(5, dtype=np.int64), np.ones(5)
    assert kernel.gap_compact(start.copy(), end.copy(), succ.copy(), prob.copy()) == 4
    for bad in (
        (start, np.array([2, 5], np.int64), succ, prob),  # past the entries in use
        (np.array([3, 2, 4], np.int64), end, succ, prob),  # a row ending before it starts
        (np.array([0, 0, 4], np.int64), np.array([4, 4], np.int64), succ, prob),  # overlap
        (start[:-1], end, succ, prob),  # ptr not one longer than end
        (np.array([0, 2, 6], np.int64), end, succ, prob),  # more in use than succ holds
        (start, end, succ, prob[:-1]),  # prob not as long as succ
        (start.astype(np.int32), end, succ, prob),  # pointers not int64
    ):
        with pytest.raises((ValueError, TypeError)):
            kernel.gap_compact(*(x.copy() for x in bad))


def test_skip_absorb_gives_the_same_after_any_call_before() -> None:
    """skip_absorb keeps its scratch from one call to the next (the cone search's depths
    kept at -1 on every state, so only the states it reached are cleared): a call gives the
    same outputs bit for bit first, after itself, after a call that failed part way (its
    reverse graph out of range: the depths left dirty) and after calls on other products."""
    kernel: Any = online()
    calls = [_kernel_call(seed) for seed in (1, 4, 5)]

    def run(call: tuple[Any, Any, Any], rows: int | None = None) -> tuple[Any, list[Any]]:
        ins, work, params = call
        a = _with_views([v.copy() if v is not None else None for v in ins])
        if rows is not None:
            a[25][:] = rows  # (the reverse graph's rows, through the buffer its view is of)
        b = [v.copy() for v in work]
        out = kernel.skip_absorb(tuple(a), tuple(b), params)
        return out, [*a, *b]

    assert len({call[0][17].size for call in calls}) > 1  # (products of different sizes)
    firsts = [run(call) for call in calls]
    assert firsts[0][0][0] == 0 and firsts[0][0][3]  # (a cone searched: it fails below)
    for i, call in enumerate(calls):
        for before in (calls[i], calls[i - 1], None):
            if before is None:
                with pytest.raises(ValueError):
                    run(calls[0], rows=10**9)
            else:
                run(before)
            out, arrays = run(call)
            assert out == firsts[i][0]
            for x, y in zip(arrays, firsts[i][1], strict=True):
                if x is not None:
                    assert np.array_equal(x, y, equal_nan=True)
