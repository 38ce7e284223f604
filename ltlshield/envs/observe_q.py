"""``AutomatonObservation``: append the shield's automaton state to a MultiDiscrete observation.

The report's fairness critique (§2.2.4): the shield remembers the recent past in its automaton
state while the learner sees only the current cell. Wrapped around a shielded environment (e.g.
``ShieldWrapper(GridWorld(...), shield, ...)``), this gives the learner the same memory: the
observation becomes ``[x, y, next_goal, q]``. The shield must be stepped by an inner wrapper
(or by the caller) before the observation is read.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

if TYPE_CHECKING:  # the synthesis side is not imported at run time
    from ltlshield.shield.online import OnlineShield
    from ltlshield.shield.runtime import Shield


class AutomatonObservation(gym.ObservationWrapper[np.ndarray, Any, np.ndarray]):
    """Observation ``obs + [shield.q]`` over ``MultiDiscrete([..., n_automaton_states])``."""

    def __init__(self, env: gym.Env[np.ndarray, Any], shield: Shield | OnlineShield) -> None:
        super().__init__(env)
        space = env.observation_space
        if not isinstance(space, spaces.MultiDiscrete):
            raise TypeError(f"AutomatonObservation needs a MultiDiscrete space, got {space}")
        self.shield = shield
        n_q = int(shield.automaton.n_states)
        self.observation_space = spaces.MultiDiscrete([*space.nvec.tolist(), n_q])

    def observation(self, observation: np.ndarray) -> np.ndarray:
        return np.append(np.asarray(observation, dtype=np.int64), np.int64(self.shield.q))
