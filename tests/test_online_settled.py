"""The rows absorbed skips settled are not estimated again by the next re-synthesis
(``settled_rows``: shield/online.py, mdp/estimate_rows.py): in audited online walks every
incremental estimate given settled rows is compared with the same estimate without them --
the same MDP bit for bit and the same rows moved -- and every installed table with a full
synthesis (``audited_walk``'s audit), finite and unbounded rules, kernels on and off."""

from __future__ import annotations

import contextlib
from typing import Any

import numpy as np
import pytest
from test_online_skip import audited_walk

import ltlshield.shield.online as online_module
import ltlshield.shield.resynth as resynth
from ltlshield.solve import native

pytestmark = pytest.mark.filterwarnings("ignore::ltlshield.shield.runtime.ShieldWarning")

_FIELDS = ("row_ptr", "succ", "prob", "known")


@pytest.mark.parametrize("kernels", [True, False])
@pytest.mark.parametrize("finite", [True, False])
def test_settled_rows_give_the_full_estimate(
    finite: bool, kernels: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)
    monkeypatch.setattr(resynth, "MIN_PRODUCT_STATES", 0)
    real = resynth.estimate_rows
    settled_used = 0

    def checked(*args: Any, settled: np.ndarray | None = None, **kwargs: Any) -> Any:
        nonlocal settled_used
        got = real(*args, settled=settled, **kwargs)
        plain = real(*args, **kwargs)
        assert (got is None) == (plain is None)
        if got is not None and plain is not None:
            if settled is not None and len(settled):
                settled_used += 1
            assert np.array_equal(got[1], plain[1])
            for name in _FIELDS:
                a, b = getattr(got[0], name), getattr(plain[0], name)
                assert a.dtype == b.dtype and np.array_equal(a, b), name
        return got

    monkeypatch.setattr(resynth, "estimate_rows", checked)
    with contextlib.nullcontext() if kernels else native.disabled():
        for mode in ("max-risk", "threshold"):
            for seed in range(2):
                shield = audited_walk(seed, mode, finite=finite, steps=1500, audit_resyntheses=True)
                assert shield.lost == 0 and shield.resyntheses_lost == 0
    assert settled_used > 0
