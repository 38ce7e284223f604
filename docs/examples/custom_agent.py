"""Drive a shield from a custom agent loop (run from the repository root).

ltlshield synth specs/gridworld.ltl --mdp specs/gridworld.counts.json -o shield.json
python docs/examples/custom_agent.py shield.json
"""

import random
import sys

from ltlshield import Shield
from ltlshield.envs.gridworld import GridWorld

shield = Shield.load(sys.argv[1] if len(sys.argv) > 1 else "shield.json")
env = GridWorld(max_steps=10_000)
obs, info = env.reset(seed=0)
shield.reset(info["state"])  # the MDP state name, "x,y"
for _ in range(10_000):
    proposal = random.sample(shield.actions, 3)  # the agent's top-3, best first
    action = shield.choose(proposal)  # first allowed proposal, else the safest action
    obs, reward, terminated, truncated, info = env.step(shield.actions.index(action))
    shield.step(action, info["state"])
    assert not info["violation"] and not info["wall_hit"]
print(f"{shield.decisions} decisions, {shield.interventions} interventions, 0 violations")
