"""The value check's base per row index (shield/online.py ``_set_table``): with a plain
``CellCounts`` store whose every change came through ``record`` the base of the rows a
re-synthesis takes is read from the kept observation arrays in one vectorized pass
(``OnlineModel._kept_samples``), and equals the store's ``samples`` row by row; the online
log, the base (in its saved order) and the final table are those of the by-name loop; any
other store, or a change past ``record``, takes the by-name loop."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from test_online_kept_arrays import CountedStore
from test_online_recorded import make, run
from test_online_skip import random_walk

import ltlshield.shield.online as online_module
from ltlshield.shield.online import OnlineShield
from ltlshield.shield.online_base import row_totals
from ltlshield.shield.online_model import OnlineModel


@pytest.fixture(autouse=True)
def _skip_test_on_small_products(monkeypatch: pytest.MonkeyPatch) -> None:
    """These products are small: run the skip test anyway (online.SKIP_MIN_PRODUCT_STATES)."""
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)


def spy_rebase(mp: pytest.MonkeyPatch, used: list[bool]) -> None:
    """After every ``_set_table``: each taken row's base is the store's ``samples`` now;
    ``used`` gets whether the kept arrays answered."""
    real_kept, real_set = OnlineModel._kept_samples, OnlineShield._set_table

    def kept(self: OnlineModel, rows: np.ndarray) -> Any:
        out = real_kept(self, rows)
        used.append(out is not None)
        return out

    def set_table(self: OnlineShield, table: Any, rows: np.ndarray) -> None:
        real_set(self, table, rows)
        n_a = len(self.actions)
        assert len(self._base) == len(self._states) * n_a  # (grown with the states)
        for r in rows.tolist():
            want = self.store.samples(self._states[r // n_a], self.actions[r % n_a])
            assert self._base[r] == want

    mp.setattr(OnlineModel, "_kept_samples", kept)
    mp.setattr(OnlineShield, "_set_table", set_table)


@pytest.mark.parametrize("on", [True, False])
@pytest.mark.parametrize("seed", range(3))
def test_base_from_the_kept_arrays_equals_the_by_name_loop(seed: int, on: bool) -> None:
    used: list[bool] = []
    with pytest.MonkeyPatch.context() as mp:
        spy_rebase(mp, used)
        log, table, shield = run(seed, 1500, on)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(OnlineModel, "_kept_samples", lambda self, rows: None)
        log0, table0, shield0 = run(seed, 1500, on)
    assert log == log0 and table == table0
    assert shield._base == shield0._base
    assert any(e.kind == "skipped" for e in shield.log)
    assert sum(used) >= len(shield.log) - sum(e.kind == "skipped" for e in shield.log) - 1


def test_other_stores_and_changes_past_record_use_the_by_name_loop() -> None:
    used: list[bool] = []
    with pytest.MonkeyPatch.context() as mp:
        spy_rebase(mp, used)
        mdp, shield = make(2, store=CountedStore())
        random_walk(shield, mdp, np.random.default_rng(2), 600)
        assert used and not any(used)  # (a CellCounts subclass: no mark)
        used.clear()
        mdp, shield = make(3)
        rng = np.random.default_rng(3)

        def poke(t: int) -> None:
            if t == 300:  # a change the model did not see through ``record``
                shield.store.record(mdp.states[0], mdp.actions[0], mdp.states[1])

        random_walk(shield, mdp, rng, 900, after_step=poke)
        # (before the change, and again once counts() re-read the rows by name; every
        # base was checked against the store by the spy)
        assert any(used)


def test_row_totals() -> None:
    r = np.array([0, 0, 2, 5, 5, 5], dtype=np.int64)
    w = np.array([1.0, 2.0, 4.0, 1.0, 1.0, 3.0])
    j = np.zeros(6, dtype=np.int32)
    at = np.array([5, 1, 0, 2, 7], dtype=np.int64)
    assert row_totals((r, j, w), at, 8).tolist() == [5, 0, 3, 4, 0]
    assert row_totals((r[:0], j[:0], w[:0]), at, 8).tolist() == [0] * 5
    assert row_totals((r, j, w), at[:0], 8).tolist() == []
