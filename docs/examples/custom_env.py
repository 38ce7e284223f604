import gymnasium as gym

from ltlshield import OnlineShield, ShieldWrapper


class Ledge(gym.Env):  # cells 0..7 from 4: cliff 0, goal 7; 10 % of moves go the other way
    action_space, observation_space = gym.spaces.Discrete(2), gym.spaces.Discrete(8)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.pos = 4
        return self.pos, {}

    def step(self, action):  # 0 = left, 1 = right
        self.pos += (1 if action else -1) * (-1 if self.np_random.random() < 0.1 else 1)
        return self.pos, float(self.pos == 7), self.pos in (0, 7), False, {}


env = ShieldWrapper(Ledge(), OnlineShield("G !cliff", actions=["left", "right"], delta=0.2,
    labels=lambda s: {"cliff"} if s == 0 else set()), state_fn=lambda o, i: o)  # fmt: skip
for episode in range(300):  # a random agent; the shield learns where the cliff is
    obs, info = env.reset(seed=episode)
    while obs not in (0, 7):
        obs, *_ = env.step(int(env.np_random.integers(2)))  # seeded by reset
print(f"{env.shield.violations} falls in 300 episodes, {env.shield.interventions} interventions")
