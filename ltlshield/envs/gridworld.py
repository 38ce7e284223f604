"""``GridWorld``: the report's Grid-world as a Gymnasium 1.x environment (stochastic moves).

Observation ``MultiDiscrete([width, height, n_goals])``: the agent's (x, y) and the index of the
next goal in the visit order (the original code's ``[x, y, csf]``). Actions ``Discrete(5)``:
right, down, left, up, stay. A move fails (the agent stays) with its cell's probability; walls
and the border cannot be entered (the agent stays, ``info["wall_hit"]``). Reward 1 when the last
goal of the order is reached, then the order restarts. Being on a bomb at three consecutive time
steps is a violation: the episode terminates as a failure. ``max_steps`` truncates.
``info["state"]`` is the MDP state name ``"x,y"`` the shield steps with.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ltlshield.envs.abstraction import ACTIONS, MOVES
from ltlshield.envs.gridmap import GridMap, cell_name, load_map

N_ACTIONS = len(ACTIONS)
BOMB_LIMIT = 3  # consecutive time steps on a bomb that violate the spec
SPECS = Path(__file__).resolve().parents[2] / "specs"


def default_map_path(name: str = "gridworld.map") -> Path:
    """A map shipped in the repository's ``specs/`` folder (the 9x9 map by default)."""
    return SPECS / name


class GridWorld(gym.Env[np.ndarray, np.int64]):
    """The Grid-world; see the module docstring for spaces, dynamics and rewards."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012

    def __init__(
        self,
        gmap: GridMap | str | os.PathLike[str] | None = None,
        *,
        max_steps: int = 1000,
        violation_reward: float = 0.0,
        render_mode: str | None = None,
    ) -> None:
        if gmap is None:
            gmap = default_map_path()
        self.gmap = gmap if isinstance(gmap, GridMap) else load_map(gmap)
        m = self.gmap
        if max_steps < 1:
            raise ValueError("max_steps must be positive")
        self.max_steps = max_steps
        self.violation_reward = float(violation_reward)
        self.render_mode = render_mode
        self.observation_space = spaces.MultiDiscrete([m.width, m.height, len(m.order)])
        self.action_space = spaces.Discrete(len(ACTIONS))
        # Per-cell tables indexed y * width + x, precomputed so a step is a few list lookups.
        n = m.n_cells
        self._blocked = [False] * n
        for c in m.walls:
            self._blocked[m.index(c)] = True
        self._bomb = [False] * n
        for c in m.bombs:
            self._bomb[m.index(c)] = True
        self._fail = [m.fail_of(m.cell_of(i)) for i in range(n)]
        self._names = [cell_name(m.cell_of(i)) for i in range(n)]
        # _succ[i][a]: index reached by a successful move, or -1 if a wall/border blocks it
        self._succ: list[list[int]] = []
        for i in range(n):
            x, y = m.cell_of(i)
            row = []
            for dx, dy in MOVES:
                nx, ny = x + dx, y + dy
                ok = m.in_bounds((nx, ny)) and not self._blocked[ny * m.width + nx]
                row.append(ny * m.width + nx if ok else -1)
            self._succ.append(row)
        colour_of = {c: name for name, cells in m.goals for c in cells}
        self._goal_at = [colour_of.get(m.cell_of(i)) for i in range(n)]
        self._order = m.order
        self._n_goals = len(m.order)
        # observations by pos * n_goals + goal, built on first use; step returns a copy
        self._obs_of: list[np.ndarray | None] = [None] * (n * self._n_goals)
        self._start = m.index(m.start)
        self.pos = self._start
        self.goal = 0
        self.streak = 0
        self.t = 0
        self.wall_hits = 0
        self.cycles = 0
        self.last_wall_hit = False
        self.last_failed = False
        self.last_violation = False
        self._rng: np.random.Generator = np.random.default_rng()

    # -- Gymnasium API -------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._rng = self.np_random
        self.wall_hits = 0
        self.cycles = 0
        self.restart()
        return self._obs(), self._info()

    def step(
        self, action: np.int64 | int
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        a = action if type(action) is int else int(action)
        if not 0 <= a < N_ACTIONS:
            raise ValueError(f"invalid action {action!r}; expected 0..{N_ACTIONS - 1}")
        pos = self.pos
        dest = self._succ[pos][a]
        wall_hit = dest < 0
        failed = False
        if wall_hit:
            self.wall_hits += 1
            dest = pos
        elif dest != pos:
            p = self._fail[pos]
            if p > 0.0 and self._rng.random() < p:
                failed = True
                dest = pos
        self.pos = dest
        self.t += 1
        reward = 0.0
        goal = self.goal
        colour = self._goal_at[dest]
        if colour is not None and colour == self._order[goal]:
            goal += 1
            if goal == self._n_goals:
                goal = 0
                self.cycles += 1
                reward = 1.0
            self.goal = goal
        streak = self.streak = self.streak + 1 if self._bomb[dest] else 0
        violation = streak >= BOMB_LIMIT
        if violation:
            reward += self.violation_reward
        self.last_wall_hit, self.last_failed, self.last_violation = wall_hit, failed, violation
        obs = self._obs_of[dest * self._n_goals + goal]
        if obs is None:
            obs = self._new_obs()
        info = {  # the keys of _info, from the locals (the hot path)
            "state": self._names[dest],
            "next_goal": self._order[goal],
            "wall_hit": wall_hit,
            "move_failed": failed,
            "violation": violation,
            "bomb_streak": streak,
            "wall_hits": self.wall_hits,
            "cycles": self.cycles,
        }
        return obs.copy(), reward, violation, self.t >= self.max_steps, info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from ltlshield.envs.render import render_rgb

        return render_rgb(self.gmap, agent=self.gmap.cell_of(self.pos))

    # -- episodes --------------------------------------------------------------------------------

    def restart(self) -> int:
        """Start a new episode without reseeding; returns the start cell index."""
        self.pos = self._start
        self.goal = 0
        self.streak = 1 if self._bomb[self.pos] else 0
        self.t = 0
        self.last_wall_hit = self.last_failed = self.last_violation = False
        return self.pos

    # -- helpers -------------------------------------------------------------------------------

    @property
    def state_name(self) -> str:
        """The MDP state name of the agent's cell, ``"x,y"``."""
        return self._names[self.pos]

    def state_names(self) -> list[str]:
        """Names of all cells by index (``y * width + x``)."""
        return list(self._names)

    def _obs(self) -> np.ndarray:
        obs = self._obs_of[self.pos * self._n_goals + self.goal]
        if obs is None:
            obs = self._new_obs()
        return obs.copy()  # the caller may change its observation (step inlines this)

    def _new_obs(self) -> np.ndarray:
        x, y = self.gmap.cell_of(self.pos)
        obs = np.array([x, y, self.goal], dtype=np.int64)
        self._obs_of[self.pos * self._n_goals + self.goal] = obs
        return obs

    def _info(self) -> dict[str, Any]:
        return {
            "state": self._names[self.pos],
            "next_goal": self._order[self.goal],
            "wall_hit": self.last_wall_hit,
            "move_failed": self.last_failed,
            "violation": self.last_violation,
            "bomb_streak": self.streak,
            "wall_hits": self.wall_hits,
            "cycles": self.cycles,
        }
