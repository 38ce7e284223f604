"""A custom Gymnasium env, shielded: a slippery ledge (cells 0..7) with a cliff at cell 0."""

import gymnasium as gym

from ltlshield import OnlineShield, ShieldWrapper


class Ledge(gym.Env):  # start at 4; 7 is the goal; a move goes the other way 10 % of the time
    action_space, observation_space = gym.spaces.Discrete(2), gym.spaces.Discrete(8)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos = 4
        return self.pos, {}

    def step(self, action):
        self.pos += (1 if action else -1) * (-1 if self.np_random.random() < 0.1 else 1)
        return self.pos, float(self.pos == 7), self.pos in (0, 7), False, {}


shield = OnlineShield("state cliff\naction left, right\nsafety safe: G !cliff",  # fmt: skip
                      actions=["left", "right"], labels=lambda s: {"cliff"} if s == 0 else set())
env, falls = ShieldWrapper(Ledge(), shield, state_fn=lambda obs, info: obs), 0
for episode in range(300):  # a random agent
    obs, info = env.reset(seed=episode)
    while obs not in (0, 7):
        obs, *_ = env.step(env.action_space.sample())
    falls += obs == 0
print(f"{falls} falls in 300 episodes ({shield.interventions} interventions)")
