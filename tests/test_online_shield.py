"""OnlineShield (report Algorithm 1) on the Fig. 2 map: learning, triggers, the log, saving."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ltlshield.envs.abstraction import map_mdp, nominal_prior, transitions
from ltlshield.errors import ModelError
from ltlshield.experiments.config import DEFAULT_DELTA, DEFAULT_HORIZON
from ltlshield.online import OnlineShield
from ltlshield.shield.runtime import Shield
from ltlshield.shield.synthesis import synthesize

SPECS = Path(__file__).resolve().parents[1] / "specs"
OPTS = {"mode": "max-risk", "delta": DEFAULT_DELTA, "horizon": DEFAULT_HORIZON}
CYAN_STEPS = [("1,3", "down"), ("1,5", "up")]  # onto the cyan bomb (1,4)
PURPLE_STEPS = [("6,3", "down"), ("6,5", "up")]  # onto the purple bomb (6,4)


def new_online(spec, fig2, free_cells, **kw) -> OnlineShield:
    return OnlineShield(spec, nominal_prior(fig2), initial_states=free_cells, **OPTS, **kw)


def feed_true_samples(shield: OnlineShield, fig2, n: int, seed: int = 0) -> None:
    """Record n samples of every (cell, action) from the true dynamics."""
    rng = np.random.default_rng(seed)
    rows: dict[tuple[str, str], list[tuple[str, float]]] = {}
    for s, a, s2, p in transitions(fig2, "true"):
        rows.setdefault((s, a), []).append((s2, p))
    for (s, a), dist in rows.items():
        succ = [d[0] for d in dist]
        probs = [d[1] for d in dist]
        for k in rng.choice(len(succ), size=n, p=probs).tolist():
            shield.record(s, a, succ[k])


def allowed_moves(shield, steps, q):
    return [a in shield.allowed_in(s, q) for s, a in steps]


def test_starts_as_the_offline_shield_with_the_nominal_model(spec, fig2, free_cells):
    online = new_online(spec, fig2, free_cells)
    offline = synthesize(spec, map_mdp(fig2, "nominal"), initial_states=free_cells, **OPTS)
    q0 = offline.automaton.initial
    assert online.shield.product_states() == offline.product_states()
    for s, q in offline.product_states():
        assert online.allowed_in(s, q) == offline.allowed_in(s, q)
    # the offline shield believes moves succeed: both bomb steps are safe
    assert allowed_moves(offline, CYAN_STEPS + PURPLE_STEPS, q0) == [True] * 4
    assert online.resyntheses == 0


def test_estimates_converge_to_the_true_failure_probabilities(spec, fig2, free_cells):
    online = new_online(spec, fig2, free_cells)
    feed_true_samples(online, fig2, 2000, seed=1)
    for cell, action in [("1,4", "down"), ("1,4", "up"), ("1,3", "down"), ("2,3", "left")]:
        assert online.estimate_row(cell, action)[cell] == pytest.approx(0.4, abs=0.04)
    for cell, action in [("6,4", "down"), ("6,4", "up"), ("6,3", "down"), ("5,5", "right")]:
        assert online.estimate_row(cell, action)[cell] == pytest.approx(0.2, abs=0.04)
    assert online.estimate_row("4,2", "right") == {"5,2": 1.0}
    assert online.estimate_row("1,4", "stay") == {"1,4": 1.0}


def test_after_enough_data_cyan_is_forbidden_and_purple_allowed(spec, fig2, free_cells):
    online = new_online(spec, fig2, free_cells)
    feed_true_samples(online, fig2, 400, seed=2)
    online.resynthesize()
    q0 = online.shield.automaton.initial
    assert allowed_moves(online, CYAN_STEPS, q0) == [False, False]
    assert allowed_moves(online, PURPLE_STEPS, q0) == [True, True]
    # the risks are the ones DESIGN.md predicts: (1 - p_c) p^2
    risk_cyan = 1 - online.values_in("1,3", q0)["down"]
    risk_purple = 1 - online.values_in("6,3", q0)["down"]
    assert risk_cyan == pytest.approx(0.6 * 0.4**2, abs=0.03)
    assert risk_purple == pytest.approx(0.8 * 0.2**2, abs=0.015)
    assert online.log[-1].reason == "manual" and online.log[-1].changed > 0
    # the oracle shield agrees
    oracle = synthesize(spec, map_mdp(fig2, "true"), initial_states=free_cells, **OPTS)
    assert allowed_moves(oracle, CYAN_STEPS + PURPLE_STEPS, q0) == [False, False, True, True]


def test_a_violation_triggers_resynthesis(spec, fig2, free_cells):
    online = new_online(spec, fig2, free_cells)
    q0 = online.shield.automaton.initial
    online.reset("1,3", q0)
    trace = [("1,3", "down", "1,4"), ("1,4", "down", "1,4"), ("1,4", "down", "1,4")]
    results = []
    for s, a, s2 in trace:
        online.record(s, a, s2)
        results.append(online.step(a, s2))
    assert results == [False, False, True]  # the third step on the bomb is the violation
    entry = online.log[-1]
    assert (entry.reason, entry.state, entry.action, entry.step) == ("violation", "1,4", "down", 3)
    assert entry.observations == 3 and entry.seconds > 0
    assert online.estimate_row("1,4", "down")["1,4"] == pytest.approx(2 / 3)


def test_a_value_below_the_bound_triggers_resynthesis(spec, fig2, free_cells):
    online = new_online(spec, fig2, free_cells, min_new_samples=1)
    q0 = online.shield.automaton.initial
    # leaving the bomb fails with 7/21 = 1/3; the approach move fails 20/26 of the time,
    # so stepping onto the bomb risks (6/26) * (1/3)^2 = 0.026 <= delta: allowed
    for act, back in (("down", "1,5"), ("up", "1,3")):
        for _ in range(7):
            online.record("1,4", act, "1,4")
        for _ in range(13):
            online.record("1,4", act, back)
    for _ in range(20):
        online.record("1,3", "down", "1,3")
    for _ in range(5):
        online.record("1,3", "down", "1,4")
    online.resynthesize()
    assert "down" in online.allowed_in("1,3", q0)
    # the approach now succeeds more often: risk (36/56) * (1/9) = 0.071 > delta
    for _ in range(30):
        online.record("1,3", "down", "1,4")
    online.reset("1,3", q0)
    assert online.step("down", "1,4") is True
    assert online.log[-1].reason == "value" and online.log[-1].state == "1,3"
    assert "down" not in online.allowed_in("1,3", q0)
    # same data, no new samples: stepping on does not re-synthesize again
    online.reset("1,3", q0)
    before = online.resyntheses
    online.step("up", "1,2")
    assert online.resyntheses == before


def test_stepping_api_delegates_to_the_current_shield(spec, fig2, free_cells):
    online = new_online(spec, fig2, free_cells)
    online.reset("0,0")
    assert online.state == "0,0" and online.q == online.shield.automaton.initial
    assert "up" not in online.allowed()  # off the grid
    assert online.choose(["up", "right"]) == "right"
    assert online.value("up") == 0.0 and online.values()["right"] == 1.0
    assert online.is_allowed("right")
    online.step("right", "1,0")
    assert online.state == "1,0" and online.t == 1
    with pytest.raises(ModelError):
        online.record("0,0", "jump", "1,0")


def test_save_writes_shield_counts_and_log(spec, fig2, free_cells, tmp_path):
    online = new_online(spec, fig2, free_cells)
    feed_true_samples(online, fig2, 50)
    online.resynthesize("test")
    path = online.save(tmp_path / "out")
    loaded = Shield.load(path)
    q0 = loaded.automaton.initial
    assert loaded.allowed_in("1,3", q0) == online.allowed_in("1,3", q0)
    from ltlshield.mdp.counts import load_counts

    counts = load_counts(tmp_path / "out" / "counts.json")
    assert int(counts.count.sum()) == online.observations
    log = json.loads((tmp_path / "out" / "resyntheses.json").read_text())
    assert log["resyntheses"][0]["reason"] == "test"


@pytest.mark.parametrize("seed", [0, 1])
def test_after_training_the_final_shield_forbids_cyan_and_allows_purple(spec, fig2, tmp_path, seed):
    from ltlshield.experiments.config import TrainConfig
    from ltlshield.experiments.train import train

    result = train(
        fig2, spec, TrainConfig(shield="online", steps=100_000, seed=seed), out_dir=tmp_path
    )
    assert result.resyntheses > 0 and result.violations_by_region.get("cyan", 0) > 0
    final = Shield.load(tmp_path / "shield.json")
    q0 = final.automaton.initial
    assert allowed_moves(final, CYAN_STEPS, q0) == [False, False]
    assert allowed_moves(final, PURPLE_STEPS, q0) == [True, True]
    # and the offline shield, trained the same way, still allows both
    offline = train(fig2, spec, TrainConfig(shield="offline", steps=2000, seed=seed),
                    out_dir=tmp_path / "off")  # fmt: skip
    assert offline.resyntheses == 0
    off = Shield.load(tmp_path / "off" / "shield.json")
    assert allowed_moves(off, CYAN_STEPS + PURPLE_STEPS, q0) == [True] * 4


def test_resynthesis_bookkeeping_does_not_count_unknown_visits():
    """Comparing the old and new tables (and the value check) must not look like visits."""
    from ltlshield.mdp.counts import counts_from_transitions

    # Nominally "a" only leads to "b"; an observed a -> c makes (c, q) a new product state
    # that the first shield does not cover.
    prior = counts_from_transitions(
        ["a", "b", "c"], ["go", "stay"], "a", {"c": ["hot"]}, (),
        prior=[(s, act, s2, 1.0) for s, s2 in (("a", "b"), ("b", "b"), ("c", "c"))
               for act in ("go", "stay")],
    )  # fmt: skip
    online = OnlineShield("G !(hot & X hot & X X hot)", prior, min_new_samples=1, horizon=3,
                          delta=0.5)  # fmt: skip
    q0 = online.shield.automaton.initial
    assert ("c", q0) not in online.shield.product_states()
    online.reset("a")
    for _ in range(3):
        online.record("a", "go", "c")
    # the value check reads the uncovered successor c (as unsafe: value 0), not a visit
    assert online.step("go", "b") is True
    assert online.log[-1].reason == "value" and online.log[-1].changed > 0
    assert ("c", q0) in online.shield.product_states()
    assert online.shield.unknown_visits == 0
