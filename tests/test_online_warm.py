"""The online shield's warm-started re-syntheses on the Fig. 2 case study equal from-scratch
syntheses on the same counts: allowed sets and values of every product state."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from test_online_shield import OPTS, feed_true_samples, new_online

from ltlshield.online import OnlineShield
from ltlshield.shield.synthesis import synthesize

SPECS = Path(__file__).resolve().parents[1] / "specs"


def from_scratch(online: OnlineShield):
    return synthesize(
        online.automaton, online.counts(), initial_states=online.initial_states,
        on_unknown="monitor", **online.options,
    )  # fmt: skip


def assert_same_shield(warm, cold) -> None:
    assert warm.product_states() == cold.product_states()
    for s, q in cold.product_states():
        assert warm.allowed_in(s, q) == cold.allowed_in(s, q)
        assert warm.values_in(s, q) == cold.values_in(s, q)  # floats compared exactly
    assert warm.stats["unsafe_states"] == cold.stats["unsafe_states"]
    assert warm.stats["fallback_states"] == cold.stats["fallback_states"]


def test_manual_resyntheses_equal_from_scratch(spec, fig2, free_cells):
    online = new_online(spec, fig2, free_cells)
    n_product = online.shield.stats["product_states"]
    for seed, (cell, action, n) in enumerate(
        [("1,3", "down", 3), ("6,3", "down", 4), ("1,4", "down", 5), ("6,4", "up", 6)]
    ):
        for _ in range(n):
            online.record(cell, action, cell)  # the move failed
        online.resynthesize()
        entry = online.log[-1]
        assert entry.warm and 0 < entry.recomputed < n_product
        assert_same_shield(online.shield, from_scratch(online))
        feed_true_samples(online, fig2, 2, seed=seed)  # every row changes
        online.resynthesize()
        assert_same_shield(online.shield, from_scratch(online))
    assert OPTS["horizon"] == 5


def test_resyntheses_during_training_equal_from_scratch(spec, fig2, monkeypatch):
    from ltlshield.experiments.config import TrainConfig
    from ltlshield.experiments.train import train

    original = OnlineShield._resynthesize
    checked: list[int] = []

    def resynthesize_and_compare(self, *args):
        done = original(self, *args)
        cold = from_scratch(self)
        if done:
            assert_same_shield(self.shield, cold)
        else:  # skipped (shield/skipbound.py): a full synthesis has the same allowed sets
            assert self.log[-1].kind == "skipped"
            assert self.shield.product_states() == cold.product_states()
            for s, q in cold.product_states():
                assert set(self.shield.allowed_in(s, q)) == set(cold.allowed_in(s, q))
        checked.append(self.log[-1].recomputed)
        return done

    monkeypatch.setattr(OnlineShield, "_resynthesize", resynthesize_and_compare)
    result = train(fig2, spec, TrainConfig(shield="online", steps=40_000, seed=0))
    assert result.resyntheses == len(checked) >= 5
    assert np.mean(checked) > 0
