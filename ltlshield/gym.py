"""``ShieldWrapper``: a Gymnasium 1.x wrapper that puts a shield between agent and environment.

The environment has a ``Discrete(n)`` action space; ``actions[i]`` is the shield's name of env
action ``i`` (default: the shield's own action order, so index i is ``shield.actions[i]``).
``state_fn(obs, info)`` maps what the environment returns to the shield's MDP state name.
Each step the proposed action (an index, or a ranked sequence of indices: the report's top-3
scheme) goes through ``Shield.choose``; the executed index goes to the environment.
``info["action_mask"]`` (bool, env action order) and ``action_masks()`` (sb3-contrib's
MaskablePPO) give the allowed actions of the state just reached; ``info["shield"]`` reports
proposed, executed (indices) and whether the shield intervened. With an ``OnlineShield``
(anything with ``record(s, a, s2)``) every executed transition is recorded before the shield
steps, and ``info["shield"]["resynthesized"]`` says whether that step re-synthesized.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, SupportsInt

import gymnasium as gym
import numpy as np

from ltlshield.errors import ModelError
from ltlshield.shield.runtime import Shield

if TYPE_CHECKING:
    from ltlshield.online import OnlineShield

StateFn = Callable[[Any, dict[str, Any]], str]


class ShieldWrapper(gym.Wrapper[Any, Any, Any, Any]):
    """Substitute unsafe actions; expose the shield's mask in ``info`` and ``action_masks()``."""

    def __init__(
        self,
        env: gym.Env[Any, Any],
        shield: Shield | OnlineShield,
        state_fn: StateFn,
        *,
        actions: Sequence[str] | None = None,
    ) -> None:
        super().__init__(env)
        space = env.action_space
        if not isinstance(space, gym.spaces.Discrete):
            raise ModelError(f"ShieldWrapper needs a Discrete action space, got {space}")
        names = tuple(shield.actions if actions is None else actions)
        if len(names) != int(space.n):
            raise ModelError(
                f"the env has {int(space.n)} actions but {len(names)} action names were given "
                f"({', '.join(names)}); pass actions=[name of env action 0, 1, ...]"
            )
        unknown = [a for a in names if a not in shield.actions]
        if unknown or len(set(names)) != len(names):
            raise ModelError(
                f"actions must be distinct shield actions ({', '.join(shield.actions)}), "
                f"got {', '.join(names)}"
            )
        self.shield = shield
        self.state_fn = state_fn
        self.action_names = names
        self._index = {a: i for i, a in enumerate(names)}
        self._start = int(space.start)

    def _mask(self) -> np.ndarray:
        allowed = set(self.shield.allowed())
        return np.fromiter(
            (a in allowed for a in self.action_names), dtype=bool, count=len(self.action_names)
        )

    def action_masks(self) -> np.ndarray:
        """Allowed env actions in the current state (bool array, env action order)."""
        return self._mask()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self.shield.reset(self.state_fn(obs, info))
        info = dict(info)
        info["action_mask"] = self._mask()
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """``action``: an env action index, or a ranked sequence of them (best first)."""
        ranked = _as_indices(action)
        proposed = ranked[0] if ranked else None
        names = self.action_names
        n = len(names)
        if any(not 0 <= i - self._start < n for i in ranked):
            raise ModelError(f"action {action!r} is outside the env's action space")
        candidates = [names[i - self._start] for i in ranked]
        executed_name = self.shield.choose(candidates)
        executed = self._index[executed_name] + self._start
        before = self.shield.state
        obs, reward, terminated, truncated, info = self.env.step(executed)
        reached = self.state_fn(obs, info)
        record = getattr(self.shield, "record", None)
        if record is not None:  # an OnlineShield learns from every executed transition
            record(before, executed_name, reached)
        resynthesized = self.shield.step(executed_name, reached)
        info = dict(info)
        info["shield"] = {
            "proposed": proposed,
            "executed": executed,
            "proposed_name": None if proposed is None else names[proposed - self._start],
            "executed_name": executed_name,
            "intervened": proposed is not None and proposed != executed,
        }
        if record is not None:
            info["shield"]["resynthesized"] = bool(resynthesized)
        info["action_mask"] = self._mask()
        return obs, reward, terminated, truncated, info


def _as_indices(action: Any) -> list[int]:
    if isinstance(action, np.ndarray):
        return [int(a) for a in action.reshape(-1)]
    if isinstance(action, list | tuple):
        return [int(a) for a in action]
    if isinstance(action, SupportsInt):
        return [int(action)]
    raise ModelError(f"expected an action index or a sequence of them, got {action!r}")
