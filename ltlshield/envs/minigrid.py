"""The adapter of MiniGrid environments (optional extra ``minigrid``: ``pip install minigrid``).

``minigrid_adapter(noise=0.1)`` returns an ``Adapter`` whose ``prepare(env)`` wraps a MiniGrid
env in ``MiniGridStates``:

- the action space becomes MiniGrid's first three actions, ``Discrete(3)``: left, right,
  forward (the others do nothing in the lava worlds; an action subset keeps the learner from
  wasting its exploration on them);
- with probability ``noise`` the env executes one of the two *other* actions, drawn
  uniformly (the "10 % action noise" of the case studies); ``info["executed"]`` says which;
- ``info["state"]`` is the abstract state ``"<layout>:x,y,d"``: the agent's position and
  direction (0 = right, 1 = down, 2 = left, 3 = up) in the layout whose key is a short hash of
  the grid. Procedurally generated maps (LavaGap, LavaCrossing) change with the seed: each new
  layout is registered at ``reset`` and its states are found online, with labels ``lava``,
  ``wall`` and ``goal`` read from the grid.

The nominal prior is MiniGrid's own rule without noise (turns turn; forward enters the cell
in front unless it is a wall; lava and the goal end the episode, so they loop). The true model
adds the noise. Pooled counts: the outcome class of (s, a) is the intended action ``a``, the
effect is which action the env executed (``as-left``, ``as-right``, ``as-forward``), the same
in every cell and layout, so the noise is learned once.

Examples
--------
>>> import gymnasium as gym
>>> lava = minigrid_adapter(noise=0.1)
>>> env = lava.prepare(gym.make("MiniGrid-LavaGapS5-v0"))
>>> obs, info = env.reset(seed=0)
>>> info["state"].split(":")[1], env.action_space
('1,1,0', Discrete(3))
>>> lava.prior(info["state"], "left") == {info["state"][:-1] + "3": 1.0}
True
"""

from __future__ import annotations

import hashlib
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from ltlshield.envs.adapter import Adapter

__all__ = ["ACTIONS", "SPEC", "Layouts", "MiniGridStates", "minigrid_adapter", "require_minigrid"]

ACTIONS = ("left", "right", "forward")
SPEC = "state lava\naction left, right, forward\nsafety no_lava: G !lava\n"
_DIRS = ((1, 0), (0, 1), (-1, 0), (0, -1))  # MiniGrid's DIR_TO_VEC
_LABELLED = ("lava", "wall", "goal")


class Layouts:
    """The grids met so far, by key: cell types per (x, y) (shared by every sub-env)."""

    def __init__(self) -> None:
        self.grids: dict[str, tuple[int, dict[tuple[int, int], str]]] = {}
        self._parsed: dict[str, tuple[str, int, int, int]] = {}

    def register(self, grid: Any) -> str:
        """Key of ``grid`` (a ``minigrid.core.grid.Grid``), registering it when new."""
        key = hashlib.blake2b(np.asarray(grid.encode()).tobytes(), digest_size=4).hexdigest()
        if key not in self.grids:
            cells = {}
            for x in range(grid.width):
                for y in range(grid.height):
                    obj = grid.get(x, y)
                    if obj is not None:
                        cells[(x, y)] = str(obj.type)
            self.grids[key] = (grid.width, cells)
        return key

    def parse(self, state: Any) -> tuple[str, int, int, int]:
        """``"<key>:x,y,d"`` -> (key, x, y, d).

        Raises
        ------
        ValueError
            If ``state`` is not such a name of a registered layout.
        """
        s = str(state)
        hit = self._parsed.get(s)
        if hit is None:
            key, _, rest = s.partition(":")
            try:
                x, y, d = (int(v) for v in rest.split(","))
            except ValueError:
                raise ValueError(f"not a MiniGrid state name 'layout:x,y,d': {s!r}") from None
            if key not in self.grids:
                raise ValueError(f"state {s!r} is in a layout never met (no reset saw it)")
            hit = self._parsed[s] = (key, x, y, d)
        return hit

    def cell(self, key: str, x: int, y: int) -> str | None:
        """The object type at (x, y) of layout ``key`` (None: empty floor)."""
        return self.grids[key][1].get((x, y))


class MiniGridStates(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """Action subset left/right/forward, action noise, and ``info["state"]`` (module docstring).

    ``observation="state"`` makes the observation the abstract state itself (a ``Text`` space)
    and skips MiniGrid's egocentric image, three quarters of a step's cost: for tabular learners
    (``ltlshield gym compare``), which read only the state. No vector version: wrap each sub-env
    (``gym.make_vec(..., wrappers=[...])``) and give them one ``Layouts``.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        layouts: Layouts,
        noise: float = 0.0,
        observation: str = "image",
    ) -> None:
        if not 0.0 <= noise <= 1.0:
            raise ValueError(f"noise must be a probability, got {noise!r}")
        if observation not in ("image", "state"):
            raise ValueError(f"observation must be 'image' or 'state', got {observation!r}")
        gym.utils.RecordConstructorArgs.__init__(
            self, layouts=layouts, noise=noise, observation=observation
        )
        gym.Wrapper.__init__(self, env)
        self.layouts = layouts
        self.noise = float(noise)
        self.action_space = gym.spaces.Discrete(len(ACTIONS))
        self.state_only = observation == "state"
        if self.state_only:
            self.observation_space = gym.spaces.Text(64, charset="0123456789abcdef:,")
            u: Any = env.unwrapped
            real = u.gen_obs
            cached: dict[str, Any] = {}

            def no_image() -> Any:  # never shown: the first real observation stands in
                if "obs" not in cached:
                    cached["obs"] = real()
                return {k: np.copy(v) if isinstance(v, np.ndarray) else v
                        for k, v in cached["obs"].items()}  # fmt: skip

            u.gen_obs = no_image
        self._rng = np.random.default_rng()
        self._key = ""

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._key = self.layouts.register(self.env.unwrapped.grid)  # type: ignore[attr-defined]
        state = self._state()
        return (state if self.state_only else obs), {**info, "state": state}

    def step(self, action: int) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        a = int(action)
        if not 0 <= a < len(ACTIONS):
            raise ValueError(f"invalid action {action!r}; expected 0..{len(ACTIONS) - 1}")
        executed = a
        if self.noise and self._rng.random() < self.noise:
            executed = (a + 1 + int(self._rng.integers(len(ACTIONS) - 1))) % len(ACTIONS)
        obs, reward, terminated, truncated, info = self.env.step(executed)
        state = self._state()
        if self.state_only:
            obs = state
        return obs, reward, terminated, truncated, {**info, "state": state, "executed": executed}

    def _state(self) -> str:
        u = self.env.unwrapped
        x, y = (int(v) for v in u.agent_pos)  # type: ignore[attr-defined]
        return f"{self._key}:{x},{y},{int(u.agent_dir)}"  # type: ignore[attr-defined]


def require_minigrid() -> None:
    """Import MiniGrid (which registers its ``MiniGrid-*`` env ids with Gymnasium).

    Raises
    ------
    ImportError
        If MiniGrid is not installed, saying how to install it.
    """
    try:
        import minigrid  # noqa: F401
    except ImportError:
        raise ImportError(
            "the MiniGrid adapter needs the minigrid package: pip install 'ltlshield[minigrid]'"
        ) from None


def minigrid_adapter(
    noise: float = 0.1, layouts: Layouts | None = None, observation: str = "image"
) -> Adapter:
    """The ``Adapter`` of MiniGrid's lava worlds with ``noise`` (see the module docstring).

    Raises
    ------
    ValueError
        If ``noise`` is not a probability.
    ImportError
        If MiniGrid is not installed.
    """
    if not 0.0 <= noise <= 1.0:
        raise ValueError(f"noise must be a probability, got {noise!r}")
    require_minigrid()
    reg = layouts if layouts is not None else Layouts()

    def result(state: Any, action: str) -> str:
        key, x, y, d = reg.parse(state)
        if action == "left":
            d = (d - 1) % 4
        elif action == "right":
            d = (d + 1) % 4
        else:
            dx, dy = _DIRS[d]
            if reg.cell(key, x + dx, y + dy) != "wall":
                x, y = x + dx, y + dy
        return f"{key}:{x},{y},{d}"

    def labels(state: Any) -> set[str]:
        key, x, y, _ = reg.parse(state)
        kind = reg.cell(key, x, y)
        return {kind} if kind in _LABELLED else set()

    def terminal(state: Any) -> bool:
        key, x, y, _ = reg.parse(state)
        return reg.cell(key, x, y) in ("lava", "goal")

    def prior(state: Any, action: str) -> dict[str, float]:
        return {str(state): 1.0} if terminal(state) else {result(state, action): 1.0}

    def true_model(state: Any, action: str) -> dict[str, float]:
        if terminal(state):
            return {str(state): 1.0}
        out: dict[str, float] = {}
        for other in ACTIONS:
            p = 1.0 - noise if other == action else noise / (len(ACTIONS) - 1)
            if p > 0:
                s2 = result(state, other)
                out[s2] = out.get(s2, 0.0) + p
        return out

    def outcomes(state: Any, action: str) -> dict[str, str]:
        return {f"as-{other}": result(state, other) for other in ACTIONS}

    return Adapter(
        name="minigrid",
        actions=ACTIONS,
        state_fn=lambda obs, info: info["state"],
        labels=labels,
        spec=SPEC,
        unsafe=frozenset({"lava"}),
        prior=prior,
        true_model=true_model,
        outcome_class=lambda s, a: None if terminal(s) else a,
        outcomes=outcomes,
        prepare=lambda env: MiniGridStates(env, reg, noise, observation),
    )
