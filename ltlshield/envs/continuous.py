"""``ContinuousGridWorld``: the report's Grid-world with a point agent in the plane (§3.3).

The map (walls, bombs, goals, goal order, failure regions) is read from the same map files
as ``GridWorld``; map cell (x, y) is the unit square ``[x, x+1) × [y, y+1)`` of the plane
``[0, width) × [0, height)``, y growing downwards as in the map files.

Observation ``Dict(position=Box(2,), goal=Discrete(n_goals))``: the agent's position and the
index of the next goal in the visit order. Actions ``Discrete(5)``: right, down, left, up,
stay. A move (not ``stay``) first fails with the failure probability of the map cell the agent
is in (the agent stays: cyan p = 0.4, purple p = 0.2 on the Fig. 2 map); otherwise the agent
heads for ``position + step_length · direction + N(0, noise² I)``. If the straight path there
enters a wall cell or leaves the map, the move is blocked and the agent stays
(``info["wall_hit"]``: no tunnelling through walls). If it crosses a bomb cell without ending
in it, the agent stops in the middle of its path through that cell (a bomb cannot be hopped
over, so the bomb row must be crossed as in the tabular world). ``stay`` does not move.
Rewards and violations are those of ``GridWorld``: reward 1 when the last goal of the order
is reached (or ``1 / n_goals`` per goal with ``per_goal_reward``), being in a bomb cell at
three consecutive time steps terminates the episode as a violation; ``max_steps`` truncates.

The shield sees abstract cells: ``discretizer`` (a ``GridDiscretizer`` with
``cells_per_unit`` cells per map unit along each axis) names them ``"i,j"``; ``labels``
(``RegionLabels``) labels them ``wall``/``bomb`` from the map's geometry; ``info["cell"]`` is
the abstract cell of the position, so ``state_fn=lambda obs, info: info["cell"]`` (or the
discretizer itself on ``obs["position"]``) gives ``ShieldWrapper`` its state.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ltlshield.envs.abstraction import ACTIONS, MOVES
from ltlshield.envs.discretize import OUTSIDE, GridDiscretizer
from ltlshield.envs.gridmap import GridMap, load_map
from ltlshield.envs.gridworld import BOMB_LIMIT, default_map_path
from ltlshield.envs.regions import BoxRegion, RegionLabels, Rule

if TYPE_CHECKING:  # the model builders are imported on first use
    from ltlshield.mdp.counts import Counts
    from ltlshield.mdp.model import MDP

__all__ = ["ContinuousGridWorld", "abstract_transitions"]

MapArg = GridMap | str | os.PathLike[str] | None


def _as_map(gmap: MapArg) -> GridMap:
    if gmap is None:
        gmap = default_map_path("gridworld-fig2.map")
    return gmap if isinstance(gmap, GridMap) else load_map(gmap)


class ContinuousGridWorld(gym.Env[dict[str, Any], np.int64]):
    """The continuous Grid-world; see the module docstring for spaces and dynamics.

    Examples
    --------
    >>> env = ContinuousGridWorld(noise=0.1)
    >>> obs, info = env.reset(seed=0)
    >>> obs["position"].tolist(), info["cell"]
    ([0.5, 0.5], '0,0')
    >>> obs, reward, terminated, truncated, info = env.step(0)   # right
    >>> info["cell"]
    '1,0'
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012

    def __init__(
        self,
        gmap: MapArg = None,
        *,
        step_length: float = 1.0,
        noise: float = 0.1,
        max_steps: int = 500,
        cells_per_unit: int = 1,
        label_rule: Rule = "intersect",
        per_goal_reward: bool = False,
        violation_reward: float = 0.0,
        render_mode: str | None = None,
    ) -> None:
        self.gmap = m = _as_map(gmap)
        if not (step_length > 0 and np.isfinite(step_length)):
            raise ValueError(f"step_length must be positive, got {step_length}")
        if not (noise >= 0 and np.isfinite(noise)):
            raise ValueError(f"noise must be a non-negative number, got {noise}")
        if max_steps < 1 or cells_per_unit < 1:
            raise ValueError("max_steps and cells_per_unit must be positive")
        self.step_length = float(step_length)
        self.noise = float(noise)
        self.max_steps = int(max_steps)
        self.per_goal_reward = bool(per_goal_reward)
        self.violation_reward = float(violation_reward)
        self.render_mode = render_mode
        size = np.array([m.width, m.height], dtype=np.float32)
        self.observation_space = spaces.Dict(
            {
                "position": spaces.Box(np.zeros(2, np.float32), size, dtype=np.float32),
                "goal": spaces.Discrete(len(m.order)),
            }
        )
        self.action_space = spaces.Discrete(len(ACTIONS))
        k = int(cells_per_unit)
        self.discretizer = GridDiscretizer(
            (0.0, 0.0), (m.width, m.height), (m.width * k, m.height * k)
        )
        unit = [
            ((x, y), BoxRegion((x, y), (x + 1, y + 1)))
            for x in range(m.width)
            for y in range(m.height)
        ]
        self.labels = RegionLabels(
            self.discretizer,
            {
                "wall": [b for c, b in unit if c in m.walls],
                "bomb": [b for c, b in unit if c in m.bombs],
            },
            rule=label_rule,
        )
        self._wall = np.zeros((m.height, m.width), dtype=bool)
        for x, y in m.walls:
            self._wall[y, x] = True
        self._bomb = np.zeros((m.height, m.width), dtype=bool)
        for x, y in m.bombs:
            self._bomb[y, x] = True
        self._fail = np.array(
            [[m.fail_of((x, y)) for x in range(m.width)] for y in range(m.height)]
        )
        colour_of = {c: name for name, cells in m.goals for c in cells}
        self._goal_at = {c: colour_of[c] for c in colour_of}
        self.pos = np.array([m.start[0] + 0.5, m.start[1] + 0.5])
        self.goal = 0
        self.streak = 0
        self.t = 0
        self.cycles = 0
        self.wall_hits = 0
        self.last = {"wall_hit": False, "move_failed": False, "violation": False}

    # -- Gymnasium API ------------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        super().reset(seed=seed)
        m = self.gmap
        self.pos = np.array([m.start[0] + 0.5, m.start[1] + 0.5])
        self.goal = 0
        self.streak = 1 if self._bomb[m.start[1], m.start[0]] else 0
        self.t = 0
        self.last = {"wall_hit": False, "move_failed": False, "violation": False}
        return self._obs(), self._info()

    def step(
        self, action: np.int64 | int
    ) -> tuple[dict[str, Any], SupportsFloat, bool, bool, dict[str, Any]]:
        a = int(action)
        if not 0 <= a < len(ACTIONS):
            raise ValueError(f"invalid action {action!r}; expected 0..{len(ACTIONS) - 1}")
        rng = self.np_random
        wall_hit = failed = False
        if ACTIONS[a] != "stay":
            x, y = self.map_cell(self.pos)
            if rng.random() < self._fail[y, x]:
                failed = True
            else:
                dx, dy = MOVES[a]
                target = self.pos + self.step_length * np.array([dx, dy], dtype=np.float64)
                if self.noise > 0:
                    target = target + rng.normal(0.0, self.noise, size=2)
                end = self.move_end(self.pos, target)
                if end is None:
                    wall_hit = True
                    self.wall_hits += 1
                else:
                    self.pos = end
        self.t += 1
        reward = self._advance_goals()
        cx, cy = self.map_cell(self.pos)
        self.streak = self.streak + 1 if self._bomb[cy, cx] else 0
        violation = self.streak >= BOMB_LIMIT
        if violation:
            reward += self.violation_reward
        self.last = {"wall_hit": wall_hit, "move_failed": failed, "violation": violation}
        return self._obs(), reward, violation, self.t >= self.max_steps, self._info()

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        from ltlshield.envs.render import render_rgb

        return render_rgb(self.gmap, agent=self.map_cell(self.pos))

    # -- helpers ------------------------------------------------------------------------------

    def free(self, point: np.ndarray) -> bool:
        """True when ``point`` is on the map and not in a wall cell."""
        m = self.gmap
        if not (0.0 <= point[0] < m.width and 0.0 <= point[1] < m.height):
            return False
        x, y = self.map_cell(point)
        return not bool(self._wall[y, x])

    def move_end(self, start: np.ndarray, target: np.ndarray) -> np.ndarray | None:
        """Where a move from ``start`` towards ``target`` ends: None when its path enters a
        wall cell or leaves the map (the move is blocked), the middle of its chord through the
        first bomb cell it crosses without ending in it (a bomb cannot be hopped over), else
        ``target``. Exact: the segment is clipped against each cell it may touch."""
        if not self.free(target):
            return None
        m = self.gmap
        d = target - start
        lo = np.floor(np.minimum(start, target)).astype(int)
        hi = np.floor(np.maximum(start, target)).astype(int)
        hits: list[tuple[float, float, int, int]] = []
        for y in range(max(lo[1], 0), min(hi[1], m.height - 1) + 1):
            for x in range(max(lo[0], 0), min(hi[0], m.width - 1) + 1):
                if self._wall[y, x] or self._bomb[y, x]:
                    chord = _chord(start, d, x, y)
                    if chord is not None:
                        hits.append((*chord, x, y))
        hits.sort()
        for t0, t1, x, y in hits:
            if self._wall[y, x]:
                return None
            if t1 < 1.0 and (x, y) != self.map_cell(start):
                return start + d * (t0 + t1) / 2
        return target

    def map_cell(self, point: np.ndarray) -> tuple[int, int]:
        """The map cell (x, y) of a point of the plane."""
        m = self.gmap
        x = min(max(int(np.floor(point[0])), 0), m.width - 1)
        y = min(max(int(np.floor(point[1])), 0), m.height - 1)
        return x, y

    @property
    def cell(self) -> str:
        """The abstract cell of the agent (the shield's state)."""
        return self.discretizer.name(self.pos)

    def _advance_goals(self) -> float:
        order = self.gmap.order
        colour = self._goal_at.get(self.map_cell(self.pos))
        if colour is None or colour != order[self.goal]:
            return 0.0
        self.goal += 1
        per_goal = 1.0 / len(order) if self.per_goal_reward else 0.0
        if self.goal == len(order):
            self.goal = 0
            self.cycles += 1
            return per_goal if self.per_goal_reward else 1.0
        return per_goal

    def _obs(self) -> dict[str, Any]:
        return {"position": self.pos.astype(np.float32), "goal": int(self.goal)}

    def _info(self) -> dict[str, Any]:
        x, y = self.map_cell(self.pos)
        return {
            "cell": self.cell,
            "map_cell": f"{x},{y}",
            "next_goal": self.gmap.order[self.goal],
            "bomb_streak": self.streak,
            "cycles": self.cycles,
            "wall_hits": self.wall_hits,
            **self.last,
        }


def _chord(start: np.ndarray, d: np.ndarray, x: int, y: int) -> tuple[float, float] | None:
    """The parameter interval (t0, t1) in [0, 1] where ``start + t d`` is inside the open
    unit cell (x, y), or None when the segment misses its interior (slab method)."""
    t0, t1 = 0.0, 1.0
    for k, (a, b) in enumerate(((x, x + 1), (y, y + 1))):
        if abs(d[k]) < 1e-15:
            if not a < start[k] < b:
                return None
            continue
        u, v = (a - start[k]) / d[k], (b - start[k]) / d[k]
        t0, t1 = max(t0, min(u, v)), min(t1, max(u, v))
    return (t0, t1) if t1 - t0 > 1e-12 else None


def abstract_transitions(env: ContinuousGridWorld) -> Iterator[tuple[str, str, str, float]]:
    """The *nominal* abstract model ``(s, a, s', 1)``: from each cell's centre a move of
    ``step_length`` succeeds and lands in the cell of the point reached (a wall cell, whose
    label the spec forbids, or ``outside`` off the map). Wall cells and ``outside`` loop.
    With one cell per map unit this is ``envs.abstraction``'s nominal grid model."""
    d = env.discretizer
    for idx in d.cell_indices():
        s = ",".join(map(str, idx))
        centre = d.centre(idx)
        for a, name in enumerate(ACTIONS):
            if "wall" in env.labels(s):
                yield s, name, s, 1.0
                continue
            target = centre + env.step_length * np.asarray(MOVES[a], dtype=np.float64)
            lo, hi = np.asarray(d.low), np.asarray(d.high)
            inside = bool(np.all(target >= lo) and np.all(target < hi))
            yield s, name, d.name(target) if inside else OUTSIDE, 1.0
    for name in ACTIONS:
        yield OUTSIDE, name, OUTSIDE, 1.0


def shield_states(env: ContinuousGridWorld) -> tuple[str, ...]:
    """The abstract states a shield over ``env`` needs: every cell, then ``outside``."""
    return (*env.discretizer.names(), OUTSIDE)


def shield_labels(env: ContinuousGridWorld) -> dict[str, list[str]]:
    """``{state: labels}`` of the abstraction (``wall``, ``bomb``, ``outside``)."""
    out = env.labels.as_dict()
    out[OUTSIDE] = [OUTSIDE]
    return out


def nominal_prior(env: ContinuousGridWorld, *, weight: float = 1.0) -> Counts:
    """The nominal abstract model as prior pseudo-counts (``Counts`` with no observations)."""
    from ltlshield.mdp.counts import counts_from_transitions

    items = ((s, a, s2, weight) for s, a, s2, _ in abstract_transitions(env))
    return counts_from_transitions(
        shield_states(env),
        ACTIONS,
        env.cell,
        shield_labels(env),
        (),
        prior=items,
        source=env.gmap.source,
    )


def nominal_mdp(env: ContinuousGridWorld) -> MDP:
    """The nominal abstract model as an MDP (what the offline shield is built from)."""
    from ltlshield.mdp.estimate import mdp_from_transitions

    return mdp_from_transitions(
        shield_states(env),
        ACTIONS,
        env.cell,
        shield_labels(env),
        abstract_transitions(env),
        source=env.gmap.source,
    )
