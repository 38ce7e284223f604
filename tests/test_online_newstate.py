"""New-state re-syntheses of an online shield (states found online, a new component per
episode, like MiniGrid's new layouts) equal full syntheses from the same counts: every
table the incremental path installs has the allowed sets and values of a from-scratch
synthesis, with the counts' recorded rows (mdp/counts_lineage.py) and without them, on the
compiled and the numpy paths."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from ltlshield.mdp import estimate_rows as estimate_module
from ltlshield.mdp.generate import random_mdp
from ltlshield.shield import reach, resynth
from ltlshield.shield.online import OnlineShield
from ltlshield.shield.synthesis import Synthesizer
from ltlshield.solve import native

SPEC = "state bad\nsafety s: G !(bad & X bad)"


class Rooms:
    """``rooms`` disjoint random MDPs (states "k/s"); the prior of a state's rows is its
    room's true row, so learning a state brings in its whole room (a new layout)."""

    def __init__(self, seed: int, rooms: int = 5, size: int = 14) -> None:
        self.mdps = [random_mdp(size, 3, seed=seed * 10 + k, props=("bad",), label_density=0.2,
                                unknown=0.05) for k in range(rooms)]  # fmt: skip
        self.actions = list(self.mdps[0].actions)

    def split(self, name: str) -> tuple[Any, int]:
        k, s = name.split("/")
        mdp = self.mdps[int(k)]
        return mdp, mdp.states.index(s)

    def prior(self, name: str, action: str) -> dict[str, float]:
        mdp, s = self.split(name)
        k = name.split("/")[0]
        r = s * mdp.n_actions + self.actions.index(action)
        lo, hi = int(mdp.row_ptr[r]), int(mdp.row_ptr[r + 1])
        return {f"{k}/{mdp.states[int(j)]}": 2.0 * float(p)
                for j, p in zip(mdp.succ[lo:hi], mdp.prob[lo:hi], strict=True)}  # fmt: skip

    def labels(self, name: str) -> set[str]:
        mdp, s = self.split(name)
        return set(mdp.label_sets[int(mdp.label_of[s])])


class Compared(OnlineShield):
    """Every installed table compared with a fresh synthesis from the same counts."""

    compared = 0
    new_state = 0

    def _resynthesize(self, reason: str, s: str, q: int, action: str) -> bool:
        done = super()._resynthesize(reason, s, q, action)
        if done:
            fresh = Synthesizer(self._parts, self._synth.rule, warn_unlabelled=False)
            fresh.initial_states = tuple(self._starts)
            want = fresh.run(self.counts(), warm=False)
            assert self.table is not None
            for q_, row in enumerate(want.entries):
                mine = self.table.entries[q_]
                assert len(mine) == len(row)
                for name, entry in row.items():
                    got = mine[name]
                    assert got[0] == entry[0] and got[1] == entry[1] and got[4] == entry[4]
                    assert list(got[2]) == list(entry[2])  # values, exactly
            for key in (
                "shielded_reachable_states",
                "shielded_unsafe_states",
                "shielded_fallback_states",
                "unsafe_states",
                "fallback_states",
            ):
                assert self.table.stats[key] == want.stats[key], key  # fmt: skip
            self.compared += 1
            self.new_state += reason == "new state"
        return done


def train(rooms: Rooms, seed: int, steps: int) -> Compared:
    rng = np.random.default_rng(seed)
    shield = Compared(SPEC, rooms.prior, actions=rooms.actions, labels=rooms.labels,
                      min_new_samples=2, mode="max-risk", delta=0.2, horizon=4)  # fmt: skip
    t = 0
    for episode in range(len(rooms.mdps) * 2):
        k = episode % len(rooms.mdps)
        mdp = rooms.mdps[k]
        s = int(rng.integers(mdp.n_states))
        shield.reset(f"{k}/{mdp.states[s]}")
        for _ in range(steps):
            a = int(rng.integers(mdp.n_actions))
            r = s * mdp.n_actions + a
            lo, hi = int(mdp.row_ptr[r]), int(mdp.row_ptr[r + 1])
            s2 = s if lo == hi else int(mdp.succ[lo + rng.choice(hi - lo, p=mdp.prob[lo:hi])])
            name, name2 = f"{k}/{mdp.states[s]}", f"{k}/{mdp.states[s2]}"
            shield.record(name, rooms.actions[a], name2)
            shield.step(rooms.actions[a], name2)
            s, t = s2, t + 1
    return shield


@pytest.mark.parametrize("seed", [1, 2, 4])
@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("recorded", [True, False])
def test_new_state_resyntheses_equal_full_syntheses(
    seed: int, compiled: bool, recorded: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(resynth, "MIN_PRODUCT_STATES", 0)  # the incremental path at any size
    used: list[bool] = []
    real = estimate_module.rows_since

    def spy(new: Any, old: Any) -> Any:
        got = real(new, old) if recorded else None
        used.append(got is not None)
        return got

    monkeypatch.setattr(estimate_module, "rows_since", spy)
    again: list[bool] = []  # per search from the start states: did the kernel answer?
    searching: list[bool] = []
    search_again, compiled_search = resynth.reachable_under, reach._reachable_compiled

    def spy_again(product: Any, allowed: Any) -> Any:
        searching.append(True)
        try:
            return search_again(product, allowed)
        finally:
            searching.pop()

    def spy_compiled(*args: Any) -> Any:
        got = compiled_search(*args)
        if searching:
            again.append(got is not None)
        return got

    monkeypatch.setattr(resynth, "reachable_under", spy_again)
    monkeypatch.setattr(reach, "_reachable_compiled", spy_compiled)
    if compiled and native.growth() is None:
        pytest.skip("compiled kernels not built")
    rooms = Rooms(seed)
    if compiled:
        shield = train(rooms, seed, 60)
    else:
        with native.disabled():
            shield = train(rooms, seed, 60)
    assert shield.new_state >= 4 and shield.compared > shield.new_state
    assert used and all(used) == recorded  # every incremental estimate took the asked path
    assert again and all(x == compiled for x in again)  # the reachable set anew
