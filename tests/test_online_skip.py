"""OnlineShield skips a re-synthesis only when a full synthesis from the same counts would give
the same allowed set in every product state: checked at every skip of a grid-world training run
and of random walks on random MDPs; the log says skipped / incremental / full."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import ltlshield.shield.online as online_module
from ltlshield.envs.abstraction import nominal_prior
from ltlshield.envs.gridmap import cell_name, load_map
from ltlshield.experiments.config import TrainConfig
from ltlshield.experiments.train import train
from ltlshield.logic.parser import load_spec_or_formula
from ltlshield.mdp.generate import random_mdp
from ltlshield.shield.online import OnlineShield
from ltlshield.shield.skipaudit import AuditedOnlineShield
from ltlshield.shield.store import CellCounts

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _skip_test_on_small_products(monkeypatch: pytest.MonkeyPatch) -> None:
    """These products are small: run the skip test anyway (online.SKIP_MIN_PRODUCT_STATES)."""
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 0)


@functools.cache
def audited_gridworld_runs() -> tuple[AuditedOnlineShield, ...]:
    """Three seeded grid-world training runs (Q-learning, max-risk, H = 5, 20 000 steps each)
    through audited online shields; run once, read by every test that asks (the shields are
    not changed after training)."""
    gmap = load_map(ROOT / "specs" / "gridworld-fig2.map")
    spec = load_spec_or_formula(str(ROOT / "specs" / "gridworld.ltl"))
    free = [cell_name(c) for c in map(gmap.cell_of, range(gmap.n_cells)) if c not in gmap.walls]
    shields = []
    for seed in range(3):
        cfg = TrainConfig(shield="online", steps=20_000, seed=seed)
        shield = AuditedOnlineShield(
            spec, nominal_prior(gmap), prior_weight=cfg.prior_weight, initial_states=free,
            min_new_samples=cfg.min_new_samples, mode="max-risk", delta=cfg.delta,
            horizon=cfg.horizon,
        )  # fmt: skip
        train(gmap, spec, cfg, shield=shield)
        shields.append(shield)
    return tuple(shields)


def test_gridworld_training_skips_soundly() -> None:
    total = kinds = 0
    for shield in audited_gridworld_runs():
        assert shield.lost == 0
        total += shield.checked
        kinds |= {e.kind for e in shield.log} >= {"skipped", "incremental"}
    assert total > 0 and kinds


def random_walk(
    shield: OnlineShield,
    mdp: Any,
    rng: np.random.Generator,
    steps: int,
    after_step: Callable[[int], None] | None = None,
) -> None:
    """``steps`` random actions on ``mdp`` through ``shield`` (recorded and stepped), a random
    restart with probability 0.05 after each; ``after_step(t)`` runs after step t."""
    s = 0
    shield.reset(mdp.states[s])
    n_a = mdp.n_actions
    for t in range(steps):
        a = int(rng.integers(n_a))
        r = s * n_a + a
        lo, hi = int(mdp.row_ptr[r]), int(mdp.row_ptr[r + 1])
        s2 = s if lo == hi else int(mdp.succ[lo + rng.choice(hi - lo, p=mdp.prob[lo:hi])])
        name, name2, act = mdp.states[s], mdp.states[s2], mdp.actions[a]
        shield.record(name, act, name2)
        shield.step(act, name2)
        s = s2
        if rng.random() < 0.05:
            s = int(rng.integers(mdp.n_states))
            shield.reset(mdp.states[s])
        if after_step is not None:
            after_step(t)


def audited_walk(
    seed: int, mode: str, *, finite: bool, steps: int, **extra: Any
) -> AuditedOnlineShield:
    """A random walk of ``steps`` on the random model of ``seed`` under an audited online shield
    (a full synthesis at every skip); the rule of ``mode``, a random horizon or unbounded;
    ``extra``: more keywords for ``AuditedOnlineShield``."""
    rng = np.random.default_rng(seed)
    mdp = random_mdp(int(rng.integers(5, 25)), 3, seed=seed, props=("bad",), label_density=0.2)
    labels = {
        s: set(mdp.label_sets[k]) for s, k in zip(mdp.states, mdp.label_of.tolist(), strict=True)
    }
    options: dict[str, Any] = {"mode": mode, "horizon": int(rng.integers(1, 6)) if finite else None}
    if mode == "max-risk":
        options["delta"] = float(rng.choice([0.05, 0.2, 0.5]))
    if mode == "threshold":
        options["lam"] = float(rng.choice([0.5, 0.9]))
    shield = AuditedOnlineShield(
        "state bad\nsafety s: G !(bad & X bad)", actions=list(mdp.actions),
        labels=labels.__getitem__, min_new_samples=2, **options, **extra,
    )  # fmt: skip
    random_walk(shield, mdp, rng, steps)
    return shield


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("mode", ["max-risk", "threshold", "almost-sure"])
def test_random_models_skip_soundly(seed: int, mode: str) -> None:
    shield = audited_walk(seed, mode, finite=True, steps=1500)
    assert shield.lost == 0
    kinds = {e.kind for e in shield.log}
    assert kinds <= {"skipped", "incremental"}  # states found online: incremental too
    assert all(e.decisions == 0 for e in shield.log if e.kind == "skipped")


def test_skip_can_be_disabled() -> None:
    mdp = random_mdp(12, 2, seed=4, props=("bad",), label_density=0.3)
    labels = {
        s: set(mdp.label_sets[k]) for s, k in zip(mdp.states, mdp.label_of.tolist(), strict=True)
    }
    logs = []
    for skip in (True, False):
        shield = OnlineShield(
            "state bad\nsafety s: G !(bad & X bad)", actions=list(mdp.actions),
            labels=labels.__getitem__, min_new_samples=2, mode="max-risk", delta=0.3,
            horizon=3, skip_unchanged=skip,
        )  # fmt: skip
        random_walk(shield, mdp, np.random.default_rng(1), 3000)
        logs.append({e.kind for e in shield.log})
    assert "skipped" in logs[0] and "skipped" not in logs[1]


def small_walk(steps: int) -> tuple[Any, OnlineShield]:
    """The random 12-state model of seed 4 and a max-risk H = 3 online shield after
    ``steps`` random steps on it."""
    mdp = random_mdp(12, 2, seed=4, props=("bad",), label_density=0.3)
    labels = {
        s: set(mdp.label_sets[k]) for s, k in zip(mdp.states, mdp.label_of.tolist(), strict=True)
    }
    shield = OnlineShield(
        "state bad\nsafety s: G !(bad & X bad)", actions=list(mdp.actions),
        labels=labels.__getitem__, min_new_samples=2, mode="max-risk", delta=0.3, horizon=3,
    )  # fmt: skip
    random_walk(shield, mdp, np.random.default_rng(1), steps)
    return mdp, shield


def test_small_products_run_no_skip_test(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Below online.SKIP_MIN_PRODUCT_STATES product states every trigger re-synthesizes (the test
    would cost about as much as it saves); the log gives the reason."""
    monkeypatch.setattr(online_module, "SKIP_MIN_PRODUCT_STATES", 10**9)
    _, shield = small_walk(3000)
    kinds = {e.kind for e in shield.log}
    assert "skipped" not in kinds and "incremental" in kinds
    assert any(e.not_skipped.startswith("small product") for e in shield.log)


def test_skip_flag_is_saved(tmp_path: Path) -> None:
    mdp = random_mdp(6, 2, seed=2, props=("bad",), label_density=0.3)
    labels = {
        s: set(mdp.label_sets[k]) for s, k in zip(mdp.states, mdp.label_of.tolist(), strict=True)
    }
    shield = OnlineShield(
        "state bad\nsafety s: G !(bad & X bad)", actions=list(mdp.actions),
        labels=labels.__getitem__, mode="max-risk", delta=0.2, horizon=3, skip_unchanged=False,
    )  # fmt: skip
    random_walk(shield, mdp, np.random.default_rng(0), 200)
    shield.save(tmp_path)
    again = OnlineShield.load(tmp_path, labels=labels.__getitem__)
    assert again.skip_unchanged is False
    assert [e.kind for e in again.log] == [e.kind for e in shield.log]


def test_changed_rows_skip_the_store_report_only_when_record_made_every_change(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """OnlineShield._take_changed leaves a per-cell store's report unread (not even emptied)
    while every change came through ``record`` (store total and observations grew alike); a
    change made past ``record`` is read from the report (and still tested)."""
    mdp, shield = small_walk(300)
    pulls: list[int] = []
    pop = CellCounts.pop_changed
    monkeypatch.setattr(CellCounts, "pop_changed", lambda self: pulls.append(1) or pop(self))
    s0, s1, act = mdp.states[0], mdp.states[1], mdp.actions[1]
    row = shield._s_index[s0] * len(mdp.actions) + 1
    shield._take_changed()  # (the mark is set by a full take at the latest here)
    shield.record(s0, act, s1)
    pulls.clear()
    assert row in shield._take_changed() and not pulls  # recorded: the report is not read
    other = shield._s_index[s1] * len(mdp.actions) + 1
    shield._dirty.clear()
    shield.store.record(s1, act, s0)  # past record: only the store knows
    assert other in shield._take_changed() and pulls
    shield.record(s0, act, s1)
    pulls.clear()
    assert row in shield._take_changed() and not pulls  # consistent again


def test_long_horizons_run_no_skip_test(monkeypatch: pytest.MonkeyPatch) -> None:
    """Above skipbound.MAX_HORIZON every trigger re-synthesizes: the test's H backups would cost
    more than the solve, which stops at convergence (an online shield with H = 2^40 used to hang
    in its first skip test on MiniGrid LavaCrossingS9N1). The log gives the reason."""
    import ltlshield.shield.skipbound as skipbound

    monkeypatch.setattr(skipbound, "MAX_HORIZON", 2)
    _, shield = small_walk(3000)
    kinds = {e.kind for e in shield.log}
    assert "skipped" not in kinds and "incremental" in kinds
    assert any(e.not_skipped == skipbound.LONG_HORIZON for e in shield.log)
