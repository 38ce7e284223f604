"""OnlineShield for any environment (issue 9): the interface as written in the issue, states
found online, priors as functions, a plug-in count store, procedurally generated maps, and
save/load resuming the whole state."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest

from ltlshield import OnlineShield, Rule
from ltlshield.gym import ShieldWrapper
from ltlshield.shield.store import CellCounts

SPEC = "state hole\naction left, down, right, up\nsafety no_hole: G !hole"
ACTIONS = ["left", "down", "right", "up"]


def frozenlake_holes(env) -> set[int]:
    desc = env.unwrapped.desc
    n_col = desc.shape[1]
    return {int(r * n_col + c) for r, c in zip(*np.nonzero(desc == b"H"), strict=True)}


def run(env, steps: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(int(rng.integers(4)))
        if terminated or truncated:
            env.reset()


def test_the_issue_interface_as_written_on_frozenlake():
    env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True)
    holes = frozenlake_holes(env)  # the user's knowledge of the map
    shield = OnlineShield(
        SPEC,
        actions=["left", "down", "right", "up"],  # name of env action 0, 1, ...
        labels=lambda s: {"hole"} if s in holes else set(),
        mode="max-risk",
        delta=0.1,
        horizon=5,
    )  # prior=None: learn from scratch
    env = ShieldWrapper(env, shield, state_fn=lambda obs, info: obs)  # any hashable; named by str()
    run(env, 3000, seed=0)
    assert shield.decisions > 0 and shield.resyntheses > 0
    assert set(shield.states) <= {str(i) for i in range(16)}
    assert shield.violations >= 1  # random exploration fell into holes, counted at the fall
    # what the shield allows meets the rule where some action does (values from its table)
    blocked = 0
    for s, q in shield.shield.table.product_states():
        values = shield.values_in(s, q)
        if not shield.shield.table.fallback_in(s, q):
            assert all(values[a] >= 0.9 - 1e-12 for a in shield.allowed_in(s, q))
            blocked += len(ACTIONS) - len(shield.allowed_in(s, q))
    assert blocked > 0


def test_rule_value_and_unshielded_comparison_on_frozenlake():
    """Shielded random exploration falls into holes less often than unshielded."""
    falls = {}
    for shielded in (False, True):
        env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True)
        holes = frozenlake_holes(env)
        if shielded:
            shield = OnlineShield(
                SPEC, actions=ACTIONS, rule=Rule.max_risk(0.1, horizon=5),
                labels=lambda s, h=holes: {"hole"} if s in h else set(),
            )  # fmt: skip
            env = ShieldWrapper(env, shield, state_fn=lambda obs, info: obs)
        rng = np.random.default_rng(1)
        obs, _ = env.reset(seed=1)
        count = 0
        for _ in range(4000):
            obs, _, terminated, truncated, _ = env.step(int(rng.integers(4)))
            count += bool(terminated and int(obs) in holes)
            if terminated or truncated:
                obs, _ = env.reset()
        falls[shielded] = count
    assert falls[True] < falls[False] / 2


def test_prior_function_and_procedurally_generated_maps():
    """A prior function names the states of each new layout as it is met; every layout's
    start becomes a start of the table; the model grows."""

    def layout(seed: int) -> tuple[tuple[int, int], set[tuple[int, int]]]:
        rng = np.random.default_rng(seed)
        holes = {(int(x), int(y)) for x, y in rng.integers(0, 4, size=(3, 2))} - {(0, 0)}
        return (seed, 0), holes  # states carry the layout: (layout, cell)

    maps = {seed: layout(seed)[1] for seed in range(3)}
    moves = {"left": (-1, 0), "right": (1, 0), "up": (0, -1), "down": (0, 1)}

    def prior(state, action):
        (lay, cell) = state
        x, y = divmod(cell, 4)[::-1]
        dx, dy = moves[action]
        nx, ny = min(max(x + dx, 0), 3), min(max(y + dy, 0), 3)
        return {(lay, ny * 4 + nx): 1.0}

    def labels(state):
        lay, cell = state
        x, y = cell % 4, cell // 4
        return {"hole"} if (x, y) in maps[lay] else set()

    shield = OnlineShield(SPEC, prior, actions=ACTIONS, labels=labels,
                          rule=Rule.max_risk(0.1, horizon=3))  # fmt: skip
    for lay in range(3):
        shield.reset((lay, 0))
        assert shield.known
        for hole in maps[lay]:
            x, y = hole
            if x > 0 and (x - 1, y) not in maps[lay]:
                assert "right" not in shield.allowed_in((lay, y * 4 + x - 1), 0)
    assert len(shield.states) == 3 * 16  # each layout's 16 cells, found through the prior
    assert sum(e.reason == "new state" for e in shield.log) == 2  # layouts 1 and 2


class HalfStore(CellCounts):
    """A plug-in store (the CountStore protocol): every observation counts one half."""

    def row(self, s, a):
        return {s2: n / 2 for s2, n in super().row(s, a).items()}


def test_a_count_store_plugs_in():
    shield = OnlineShield("G !hot", actions=["go", "stay"], delta=0.3, horizon=2,
                          labels=lambda s: {"hot"} if s == "h" else set(),
                          store=HalfStore())  # fmt: skip
    shield.reset("a")
    for _ in range(4):
        shield.record("a", "go", "h")
    assert shield.estimate_row("a", "go") == {"a": 1 / 3, "h": 2 / 3}  # stay 1 + 4 halves
    shield.resynthesize()
    assert shield.allowed() == ["stay"]
    assert shield.counts().has_prior  # fractional weights go with the pseudo-counts


def test_save_and_load_resume_the_whole_state(tmp_path):
    holes = {5, 7, 11, 12}
    kw = {"actions": ACTIONS, "labels": lambda s: {"hole"} if s in holes else set()}
    env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True)
    shield = OnlineShield(SPEC, mode="max-risk", delta=0.1, horizon=5, **kw)
    wrapped = ShieldWrapper(env, shield, state_fn=lambda obs, info: obs)
    run(wrapped, 1500, seed=3)
    shield.save(tmp_path / "run")
    saved = json.loads((tmp_path / "run" / "online.json").read_text())
    assert saved["format"] == "ltlshield.online/1" and saved["store"]["kind"] == "cells"
    assert saved["prior"] == {}  # no prior: the unknown-row rule is not saved as data
    resumed = OnlineShield.load(tmp_path / "run", **{"labels": kw["labels"]})
    assert resumed.counters() == shield.counters()
    assert (resumed.state, resumed.q, resumed.t) == (shield.state, shield.q, shield.t)
    assert resumed.observations == shield.observations and resumed.log == shield.log

    # the solver state is not saved: the first re-synthesis after resuming is a full solve,
    # which gives the same tables (the warm start is bitwise equal to a full solve)
    def same(log):
        return [(e.step, e.reason, e.state, e.q, e.action, e.changed) for e in log]

    assert resumed.counts().count.tolist() == shield.counts().count.tolist()
    assert resumed.counts().prior_value.tolist() == shield.counts().prior_value.tolist()
    assert resumed.table.to_dict()["table"] == shield.table.to_dict()["table"]
    # both continue identically on the same transitions
    rng = np.random.default_rng(4)
    for _ in range(300):
        s, q = shield.state, shield.q
        a = shield.choose([ACTIONS[int(rng.integers(4))]])
        assert resumed.choose([a]) == a and (resumed.state, resumed.q) == (s, q)
        s2 = str(int(rng.integers(16)))
        for sh in (shield, resumed):
            sh.record(s, a, s2)
        assert shield.step(a, s2) == resumed.step(a, s2)
    assert same(resumed.log) == same(shield.log)
    assert resumed.table.to_dict()["table"] == shield.table.to_dict()["table"]


@pytest.mark.parametrize("damage", ["format", "store", "labels"])
def test_load_refuses_a_damaged_file(tmp_path, damage):
    from ltlshield.errors import FormatError

    shield = OnlineShield("G !hot", actions=["go"], labels=lambda s: set(), delta=0.1)
    shield.reset("a")
    shield.save(tmp_path)
    path = tmp_path / "online.json"
    doc = json.loads(path.read_text())
    if damage == "format":
        doc["format"] = "ltlshield.counts/1"
    elif damage == "store":
        doc["store"]["counts"] = {"a": {"go": {"a": -1}}}
    else:
        doc["labels"] = {"zz": ["hot"]}
    path.write_text(json.dumps(doc))
    with pytest.raises(FormatError, match=r"online\.json: \$"):
        OnlineShield.load(tmp_path)
