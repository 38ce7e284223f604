"""The fused skip test's estimate and check in one compiled call (``_online.estimate_absorb``,
shield/online_arrays.Estimated, shield/skipfused.fused_skip): every call on audited online
walks gives what ``estimate_pairs`` then ``skip_absorb`` give on copies of its arguments (the
result and every array written, bit for bit), also when the estimates find no room; the
walks skip soundly and log what the walks without the fused call log; bad input is a
ValueError or TypeError, never a crash."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from test_online_skip import audited_walk
from test_skip_fused import _walks_fused_and_not

import ltlshield.shield.online as online_module
import ltlshield.shield.skipbound as skipbound
import ltlshield.shield.skipunbounded as skipunbounded
from ltlshield.shield import online_arrays
from ltlshield.solve.native import online

# skip_absorb's inputs: the test's new rows (estimate_absorb takes them from its estimates)
_ROWS, _OWNER, _NSUCC, _NPROB = 4, 5, 6, 7
_WANT, _EST = 11, (15, 16, 17)


def _kernel() -> Any:
    k = online()
    if k is None or not hasattr(k, "estimate_absorb"):
        pytest.skip("compiled kernels not built")
    return k


def _copied(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.copy()
    if isinstance(x, list):
        return list(x)
    if isinstance(x, tuple):
        return tuple(_copied(y) for y in x)
    return x


def _two_calls(kernel: Any, est: Any, ins: Any, works: Any, params: Any) -> Any:
    """What estimate_absorb gives, by its two kernels one after the other."""
    m, k = kernel.estimate_pairs(*est)
    if k < 0:
        return m, k, None
    full = list(ins)
    full[_ROWS] = est[_WANT]
    for i, e in zip((_OWNER, _NSUCC, _NPROB), _EST, strict=True):
        full[i] = est[e][:k]
    return m, k, kernel.skip_absorb(tuple(full), works, params)


def _same_arrays(a: Any, b: Any) -> None:
    for x, y in zip(a, b, strict=True):
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=True)


class _Spy:
    """The kernels, each estimate_absorb call replayed by the two calls on copies."""

    def __init__(self, kernel: Any) -> None:
        self.kernel, self.calls, self.no_room = kernel, 0, 0

    def __getattr__(self, name: str) -> Any:
        return getattr(self.kernel, name)

    def estimate_absorb(self, est: Any, ins: Any, works: Any, params: Any) -> Any:
        copies = _copied((est, ins, works))
        want = _two_calls(self.kernel, *copies, params)
        got = self.kernel.estimate_absorb(est, ins, works, params)
        assert got == want
        for real, copy in zip((est, ins, works), copies, strict=True):
            _same_arrays(real, copy)
        self.calls += 1
        self.no_room += got[1] < 0
        return got


@pytest.mark.parametrize("no_room", [False, True])
def test_estimate_absorb_equals_its_two_kernels(
    monkeypatch: pytest.MonkeyPatch, no_room: bool
) -> None:
    spy = _Spy(_kernel())
    monkeypatch.setattr(skipunbounded, "online", lambda: spy)
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)
    if no_room:  # (the estimates' work arrays start with room for one entry)
        start = online_arrays.EstimateWork.__init__

        def tiny(self: Any) -> None:
            start(self)
            self._est = online_arrays._empty_triple(1)

        monkeypatch.setattr(online_arrays.EstimateWork, "__init__", tiny)
    skipped = 0
    for seed in range(4):
        shield = audited_walk(seed, "max-risk", finite=True, steps=1500)
        assert shield.lost == 0
        skipped += sum(e.kind == "skipped" for e in shield.log)
    assert spy.calls > 0 and skipped > 0
    assert (spy.no_room > 0) == no_room


def test_walks_log_the_same_with_and_without_the_estimates_made_apart(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``skip_estimates`` (estimates made by the fused call) against ``row_estimates``
    (made before the test): the same log and final table, with the fused call on and off."""
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)
    monkeypatch.setattr(skipbound, "PROBE_MAX", 0)
    _kernel()
    for seed in range(3):
        logs = []
        for apart in (False, True):
            if apart:
                monkeypatch.setattr(online_module.OnlineShield, "skip_estimates",
                                    online_module.OnlineShield.row_estimates)  # fmt: skip
            for shield, _ in _walks_fused_and_not(monkeypatch, seed):
                assert shield.lost == 0 and shield.table is not None
                log = shield.log
                entries = [(e.step, e.kind, e.changed, e.absorbed, e.recomputed) for e in log]
                logs.append((entries, shield.table.entries))
        assert all(log == logs[0] for log in logs)


def test_estimate_absorb_refuses_bad_input() -> None:
    k = _kernel()
    est: list[Any] = [np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0)] * 3
    est += [[], 0, np.zeros(0, np.int64)]
    est += [np.empty(8, np.int64), np.empty(8, np.int64), np.empty(8)] * 2
    ins: list[Any] = [None] * 31
    works: tuple[Any, ...] = tuple(np.empty(4) for _ in range(18))
    params = (1, 2, 0, 5, 0, 0.9, 0.0, 0.0, 1e-9, -1, -1, 10, False)
    for bad in (
        (tuple(est[:17]), tuple(ins), works, params),  # est too short
        (tuple(est), tuple(ins[:30]), works, params),  # ins too short
        (tuple(est), (*ins[:4], np.zeros(1, np.int64), *ins[5:]), works, params),  # rows given
        (tuple(est), tuple(ins), works, params),  # skip_absorb's inputs None
        (tuple(est), tuple(ins), works[:3], params),  # work arrays
    ):
        with pytest.raises((ValueError, TypeError)):
            k.estimate_absorb(*bad)
    odd = list(est)
    odd[9] = [1, 2, 3]  # (an odd number of pair items: estimate_pairs refuses it)
    with pytest.raises(ValueError):
        k.estimate_absorb(tuple(odd), tuple(ins), works, params)
    for bad_types in ((list(est), tuple(ins), works, params), (tuple(est), None, works, params)):
        with pytest.raises(TypeError):
            k.estimate_absorb(*bad_types)
    with pytest.raises(TypeError):
        k.estimate_absorb(tuple(est), tuple(ins), works)
