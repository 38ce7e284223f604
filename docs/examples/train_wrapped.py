"""Train tabular Q-learning through ShieldWrapper on the grid world (run from the repo root).

The learner proposes its three best actions; the wrapper executes the first one the shield
allows and reports it in ``info["shield"]``; the learner is updated with the executed action.

    python docs/examples/train_wrapped.py [steps]
"""

from __future__ import annotations

import sys
from pathlib import Path

from ltlshield.agents.qlearning import QLearner, QParams
from ltlshield.envs.gridworld import GridWorld
from ltlshield.gym import ShieldWrapper
from ltlshield.shield.synthesis import synthesize

SPECS = Path(__file__).resolve().parents[2] / "specs"


def main(steps: int = 200_000) -> None:
    shield = synthesize(SPECS / "gridworld.ltl", SPECS / "gridworld.counts.json")
    env = ShieldWrapper(GridWorld(max_steps=1000), shield, lambda obs, info: info["state"])
    width, height, n_goals = (int(n) for n in env.observation_space.nvec)  # type: ignore[attr-defined]

    def index(obs) -> int:  # (x, y, next goal) -> Q-table row
        return (int(obs[2]) * height + int(obs[1])) * width + int(obs[0])

    agent = QLearner(width * height * n_goals, 5, QParams(epsilon=0.2), seed=0)
    obs, _ = env.reset(seed=0)
    s = index(obs)
    cycles = violations = wall_hits = 0
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(agent.candidates(s))
        s2 = index(obs)
        agent.update(s, info["shield"]["executed"], float(reward), s2, terminated)
        cycles += reward > 0
        violations += info["violation"]
        wall_hits += info["wall_hit"]
        s = s2
        if terminated or truncated:
            obs, _ = env.reset()
            s = index(obs)
    print(f"{steps} steps: {cycles} goal cycles, {violations} violations, {wall_hits} wall hits, "
          f"{shield.interventions} interventions of {shield.decisions} decisions")  # fmt: skip


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 200_000)
