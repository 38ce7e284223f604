"""``_online.cone_rows``: the affected states' Q rows, V and graph-fixed rows after the cone
solve in one call (solve/incremental._finish), pinned to the numpy lines it replaces
(``_rows_q``, the max, skipunbounded._widths' ``row_leaves`` path), and its refusals."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from test_incremental_cone import updates

import ltlshield.solve.incremental as incremental
from ltlshield.shield.skipbound import EPS
from ltlshield.shield.skipunbounded import UNBOUNDED_TOL, _widths
from ltlshield.solve import native
from ltlshield.solve.qualitative import positive_region
from ltlshield.solve.rows import reverse_graph

needs_kernels = pytest.mark.skipif(native.online() is None, reason="compiled kernels not built")


@needs_kernels
@pytest.mark.parametrize("seed", range(8))
def test_finish_is_the_numpy_one(seed: int) -> None:
    """``_finish`` by ``cone_rows``: the numpy path's Q rows and V bit for bit (also with
    NaN, negative and > 1 values, and masks that are not W and its positive region), and
    widths from its ``loose`` flags equal to ``_widths``' own."""
    rng = np.random.default_rng(900 + seed)
    for new, region, vals, _r_prev, _changed in updates(seed, 4):
        positive = np.asarray(positive_region(new, region, reverse_graph(new)), dtype=bool)
        y = np.asarray(vals.V, dtype=np.float64) * rng.random(new.n_states)
        odd = rng.random(new.n_states) < 0.05
        y[odd] = rng.choice([np.nan, -0.5, 1.5, -0.0], int(odd.sum()))
        cases = [
            (region, positive),
            (rng.random(new.n_states) < 0.3, rng.random(new.n_states) < 0.7),
        ]
        for w, pos in cases:
            states = np.flatnonzero(rng.random(new.n_states) < 0.5).astype(np.int64)
            q, v, loose = incremental._finish(new, states, y, w, pos)
            with native.disabled():
                q0, v0, loose0 = incremental._finish(new, states, y, w, pos)
            assert loose0 is None and loose is not None
            assert np.array_equal(q, q0, equal_nan=True) and np.array_equal(v, v0, equal_nan=True)
            assert np.array_equal(np.signbit(v), np.signbit(v0))
            with native.disabled():
                want = _widths(new, states, w, pos, 3e-11)
            assert np.array_equal(_widths(new, states, w, pos, 3e-11, loose), want)
            assert (want[want != EPS] == 3e-11 + UNBOUNDED_TOL + EPS).all()
        empty = incremental._finish(new, np.zeros(0, np.int64), y, region, positive)
        assert empty[0].shape == (0, new.n_actions) and empty[1].size == 0


@needs_kernels
def test_cone_rows_refuses_bad_input() -> None:
    online = native.online()
    assert online is not None
    ptr = np.array([0, 1, 2, 2], dtype=np.int64)  # 3 states x 1 action: 0 -> 1, 1 -> 2
    succ, prob = np.array([1, 2], dtype=np.int64), np.array([1.0, 1.0])
    y, mask = np.full(3, 0.5), np.ones(3, dtype=bool)

    def call(states: Any = (0, 1), *, n_a: int = 1, **kw: Any) -> Any:
        k = len(states)
        outs = {"q": np.empty(k * n_a), "v": np.empty(k), "loose": np.empty(k * n_a, bool)}
        outs.update({name: kw[name] for name in outs if name in kw})
        return online.cone_rows(kw.get("ptr", ptr), kw.get("succ", succ), kw.get("prob", prob),
                                n_a, np.asarray(states, dtype=np.int64), kw.get("y", y),
                                ~mask, kw.get("positive", mask), outs["q"], outs["v"],
                                outs["loose"])  # fmt: skip

    assert call() is None
    both = np.empty(4)
    ro = np.empty(2)
    ro.flags.writeable = False
    refused: list[tuple[Any, dict[str, Any], type[Exception], str]] = [
        ((0, 1), {"n_a": 0}, ValueError, "n_actions"),
        ((0, 1), {"ptr": ptr[:-1]}, ValueError, "len"),
        ((0, 1), {"q": np.empty(1)}, ValueError, "len"),
        ((0, 1), {"positive": mask[:2]}, ValueError, "len"),
        ((0, 3), {}, ValueError, "range"),
        ((-1,), {}, ValueError, "range"),
        ((0, 1), {"succ": np.array([1, 7], dtype=np.int64)}, ValueError, "range"),
        ((0, 1), {"ptr": np.array([0, 2, 1, 2], dtype=np.int64)}, ValueError, "range"),
        ((0, 1), {"q": y[:2]}, ValueError, "shares memory"),
        ((0, 1), {"q": both[:2], "v": both[1:3]}, ValueError, "shares memory"),
        ((0, 1), {"ptr": ptr.astype(np.int32)}, TypeError, "int64"),
        ((0, 1), {"y": np.ones(3, np.float32)}, TypeError, "float64"),
        ((0, 1), {"loose": np.empty(2)}, TypeError, "bool"),
        ((0, 1), {"q": ro}, TypeError, "writable"),
    ]
    for states, kw, error, match in refused:
        with pytest.raises(error, match=match):
            call(states, **kw)
