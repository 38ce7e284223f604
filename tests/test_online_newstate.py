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


def test_new_states_after_absorbed_skips_grow_the_absorbed_arrays(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Skips absorbed since the last table leave the solver state's MDP, product and reverse
    graph in absorb's own buffers; once settled (``absorb.release``) a new-state
    re-synthesis that only appends rows grows them in place (mdp.appended) instead of
    copying them -- and every table still equals a fresh synthesis (``Compared``), every
    earlier table's solver state is unchanged."""
    import ltlshield.shield.absorb as absorb_module
    import ltlshield.shield.online as online_module
    import ltlshield.shield.skipunbounded as skipunbounded
    from ltlshield.shield.synthesis import solver_state

    if native.growth() is None or native.online() is None:
        pytest.skip("compiled kernels not built")
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)
    monkeypatch.setattr(resynth, "MIN_PRODUCT_STATES", 0)
    # room for a whole new room's rows (small products: the default room is an eighth)
    monkeypatch.setattr(absorb_module, "ROOM", 1)
    released: set[int] = set()
    release = absorb_module.release

    def spy_release(state: Any) -> None:
        release(state)
        if state is not None and state.product is not None:
            released.update(id(a.base) for a in (state.product.succ, state.product.mdp.succ))

    monkeypatch.setattr(skipunbounded, "release", spy_release)
    grown: list[bool] = []
    tables: list[tuple[Any, dict[str, np.ndarray]]] = []
    run = Synthesizer.run

    def spy_run(self: Any, model: Any, **kw: Any) -> Any:
        before = self.state
        table = run(self, model, **kw)
        after = self.state
        if before is not None and after is not None and before.product is not None:
            old, new = before.product, after.product
            assert new is not None
            if id(old.succ.base) in released and new.n_states > old.n_states:
                same = new.succ.base is old.succ.base and new.mdp.succ.base is old.mdp.succ.base
                grown.append(same)
        state = solver_state(table)
        assert state is not None and state.product is not None
        p = state.product
        kept = {"succ": p.succ, "prob": p.prob, "ptr": p.row_ptr, "msucc": p.mdp.succ,
                "mprob": p.mdp.prob}  # fmt: skip
        tables.append((table, {k: a.copy() for k, a in kept.items()}))
        return table

    monkeypatch.setattr(Synthesizer, "run", spy_run)
    shields = [train(Rooms(seed), seed, 60) for seed in (1, 2, 4)]
    assert sum(e.absorbed for sh in shields for e in sh.log) > 5
    assert sum(sh.new_state for sh in shields) >= 8
    assert grown and any(grown)  # appended in place after absorbed skips
    for table, arrays in tables:
        state = solver_state(table)
        assert state is not None and state.product is not None
        p = state.product
        now = {"succ": p.succ, "prob": p.prob, "ptr": p.row_ptr, "msucc": p.mdp.succ,
               "mprob": p.mdp.prob}  # fmt: skip
        for name, before in arrays.items():
            assert np.array_equal(now[name], before), name
