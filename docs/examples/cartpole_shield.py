"""Shield Gymnasium's CartPole-v1 (Box observations, Discrete actions) over discretized cells.

A random agent explores for a while; its counts of cell-to-cell transitions give the MDP a
max-risk shield is synthesized from; then a random agent runs again, under the shield.
"""

import collections
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

from ltlshield.envs.discretize import GridDiscretizer
from ltlshield.envs.regions import BoxRegion, RegionLabels
from ltlshield.gym import ShieldWrapper
from ltlshield.mdp.counts import counts_from_transitions
from ltlshield.shield.synthesis import synthesize

SPEC = Path(__file__).with_name("cartpole.ltl")  # G !(far_left | tilted)
ACTIONS = ["push_left", "push_right"]  # CartPole's actions 0 and 1
INF = 1e9
# cart position, cart velocity, pole angle, pole angular velocity: 3 x 3 x 6 x 4 cells
cells = GridDiscretizer(low=(-2.4, -2, -0.21, -2), high=(2.4, 2, 0.21, 2), cells=(3, 3, 6, 4))
labels = RegionLabels(
    cells,
    {  # a cell is labelled if it meets the region (conservative)
        "far_left": BoxRegion((-INF, -INF, -INF, -INF), (-1.2, INF, INF, INF)),
        "tilted": [
            BoxRegion((-INF, -INF, -INF, -INF), (INF, INF, -0.14, INF)),
            BoxRegion((-INF, -INF, 0.14, -INF), (INF, INF, INF, INF)),
        ],
    },
)


def random_run(env, steps, seed, record=None):
    """A random agent for ``steps`` steps; returns the mean episode length."""
    rng, lengths, n = np.random.default_rng(seed), [], 0
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        a = int(rng.integers(2))
        obs2, _, terminated, truncated, _ = env.step(a)
        if record is not None:
            record[(cells.name(obs), ACTIONS[a], cells.name(obs2))] += 1
        obs, n = obs2, n + 1
        if terminated or truncated:
            lengths.append(n)
            (obs, _), n = env.reset(), 0
    return float(np.mean(lengths))


def main(explore=8000, steps=5000):
    counts = collections.Counter()
    alone = random_run(gym.make("CartPole-v1"), explore, seed=0, record=counts)
    model = counts_from_transitions(
        cells.names(),
        ACTIONS,
        cells.name([0, 0, 0, 0]),
        labels.as_dict(),
        [(*k, n) for k, n in counts.items()],
    )
    shield = synthesize(
        str(SPEC),
        model,
        mode="max-risk",
        delta=0.2,
        horizon=3,
        initial_states=cells.names(),
        on_unknown="monitor",
    )
    env = ShieldWrapper(gym.make("CartPole-v1"), shield, state_fn=lambda obs, info: cells.name(obs))
    shielded = random_run(env, steps, seed=1)
    print(f"random agent: {alone:.1f} steps per episode alone, {shielded:.1f} under the shield")
    return alone, shielded


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:]))
