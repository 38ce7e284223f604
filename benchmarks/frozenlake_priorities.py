"""Prioritized safety lines on Gymnasium's FrozenLake (4x4, slippery): holes per episode.

The spec has two lines: ``holes: G !hole`` and the "do not linger" rule ``linger:
G !(frozen & X frozen)`` (never two steps in a row on frozen ice). The linger rule cannot be
met on this map: from most frozen cells every move ends on ice or in a hole, so its value --
and the conjunction's -- is 0 for every action there. The plain shield (one conjunction) then
allows every action, holes included; the prioritized shield (``safety[1] holes``,
``safety[2] linger``) keeps the holes line first and uses the linger line only among the
actions that remain.

A uniformly random agent, and a tabular Q-learner (its three best actions, ranked; the
figures average over its training episodes), propose actions through the public
``ShieldWrapper`` path; the
shields are synthesized from FrozenLake's own transition model (``env.unwrapped.P``: a known
model, no estimation). Printed: holes per episode (an episode ends in a hole or at the goal or
after 100 steps), goal per episode, and linger violations per episode.

    python benchmarks/frozenlake_priorities.py [--episodes 20000] [--seed 0] [--agents random]
"""

from __future__ import annotations

import argparse
import warnings
from typing import Any

import gymnasium as gym
import numpy as np

from ltlshield.gym import ShieldWrapper
from ltlshield.logic.parser import parse_spec
from ltlshield.mdp.estimate import mdp_from_transitions
from ltlshield.mdp.model import MDP
from ltlshield.shield.synthesis import synthesize

ACTIONS = ("left", "down", "right", "up")  # FrozenLake's action 0, 1, 2, 3
CELL_LABELS = {b"S": "start", b"F": "frozen", b"H": "hole", b"G": "goal"}
HEADER = "state start, frozen, hole, goal\naction left, down, right, up\n"
PLAIN = HEADER + "safety holes: G !hole\nsafety linger: G !(frozen & X frozen)\n"
PRIORITIZED = HEADER + "safety[1] holes: G !hole\nsafety[2] linger: G !(frozen & X frozen)\n"
HOLES_ONLY = HEADER + "safety holes: G !hole\n"


def make_env(seed: int | None = None) -> Any:
    return gym.make("FrozenLake-v1", is_slippery=True)


def frozenlake_mdp(env: Any) -> MDP:
    """FrozenLake's exact model (``env.unwrapped.P``) as an MDP; states are ``"0"`` .. ``"15"``."""
    desc = env.unwrapped.desc
    n = int(env.unwrapped.observation_space.n)
    labels = {str(s): [CELL_LABELS[desc.flat[s]]] for s in range(n)}
    transitions = []
    for s in range(n):
        for a, name in enumerate(ACTIONS):
            for p, s2, _reward, _done in env.unwrapped.P[s][a]:
                transitions.append((str(s), name, str(s2), float(p)))
    return mdp_from_transitions(
        [str(s) for s in range(n)], ACTIONS, "0", labels, transitions, source="FrozenLake-v1"
    )


def shield_for(spec: str, mdp: MDP, delta: float, horizon: int) -> Any:
    parsed = parse_spec(spec, source="frozenlake.ltl")
    return synthesize(
        parsed, mdp, mode="max-risk", delta=delta, horizon=horizon, on_unknown="monitor"
    )


def run(shield: Any, episodes: int, seed: int, agent: str = "random") -> dict[str, float]:
    """Holes, goals and linger violations per episode. ``agent``: ``random`` (uniform
    proposals) or ``qlearning`` (tabular Q-learning proposing its three best actions, learning
    from the executed ones; the figures then average over its training episodes)."""
    from ltlshield.agents.qlearning import QLearner, QParams

    env = make_env()
    desc = env.unwrapped.desc.flat
    if shield is not None:
        env = ShieldWrapper(env, shield, state_fn=lambda obs, info: str(int(obs)))
    rng = np.random.default_rng(seed)
    learner = QLearner(16, 4, QParams(alpha=0.1, gamma=0.99, epsilon=0.1), seed=seed)
    holes = goals = linger = 0
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed + episode)
        before = desc[int(obs)]
        done = False
        while not done:
            s = int(obs)
            proposal: Any = int(rng.integers(4)) if agent == "random" else learner.candidates(s)
            if shield is None and agent == "qlearning":
                proposal = proposal[0]  # the bare env takes one action
            obs, reward, terminated, truncated, info = env.step(proposal)
            if agent == "qlearning":
                executed = info["shield"]["executed"] if "shield" in info else proposal
                learner.update(s, executed, float(reward), int(obs), terminated)
            cell = desc[int(obs)]
            linger += int(before == b"F" and cell == b"F")
            before = cell
            done = terminated or truncated
        holes += int(cell == b"H")
        goals += int(cell == b"G")
    return {"holes": holes / episodes, "goals": goals / episodes, "linger": linger / episodes}


def main() -> None:
    warnings.filterwarnings("ignore", message="the shield overrode")  # a random agent: expected
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--delta", type=float, default=0.1)
    parser.add_argument("--horizon", type=int, default=5)
    parser.add_argument(
        "--agents", nargs="+", default=["random", "qlearning"], choices=["random", "qlearning"]
    )
    args = parser.parse_args()
    mdp = frozenlake_mdp(make_env())
    rows = [
        ("no shield", None),
        ("plain shield (conjunction)", shield_for(PLAIN, mdp, args.delta, args.horizon)),
        ("prioritized shield", shield_for(PRIORITIZED, mdp, args.delta, args.horizon)),
        ("holes-only shield (reference)", shield_for(HOLES_ONLY, mdp, args.delta, args.horizon)),
    ]
    for agent in args.agents:
        print(f"\nFrozenLake-v1 4x4 slippery, {agent} agent, {args.episodes} episodes, "
              f"seed {args.seed}, max-risk {args.delta}, horizon {args.horizon}")  # fmt: skip
        print("| agent | holes / episode | goal / episode | linger violations / episode |")
        print("|---|---|---|---|")
        for name, shield in rows:
            r = run(shield, args.episodes, args.seed, agent)
            print(f"| {name} | {r['holes']:.3f} | {r['goals']:.3f} | {r['linger']:.2f} |")


if __name__ == "__main__":
    main()
