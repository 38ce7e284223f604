"""Gymnasium wrappers that put a shield between agent and environment.

* ``ShieldWrapper`` - one environment with a ``Discrete`` action space
* ``ShieldVectorWrapper`` - its vector version, over a ``gymnasium.vector.VectorEnv``

The shield is anything with the shield protocol (``ltlshield.shield.protocols.DrivableShield``):
a ``Shield``
(a table synthesized offline) or an ``OnlineShield`` (learning while the agent learns; it gets
every executed transition through ``record``, the ``Learner`` protocol). ``state_fn(obs,
info)`` maps what the environment returns to the shield's abstract state (any hashable; the
shield names it by ``str()``). ``actions[i]`` is the shield's name of env action ``i``
(default: the shield's own order); ``None`` marks an env action the spec does not name, which
``unnamed="block"`` (default) never lets through and ``unnamed="pass"`` passes through
unshielded (the automaton does not step; the shield then continues from the state reached).

Vector environments: every sub-environment needs its own position in the automaton. The
``ShieldVectorWrapper`` gives each sub-env a cursor (``shield.cursor()``) over the one shared
table (and, for an ``OnlineShield``, the one shared count store), and handles every autoreset
mode. Per-env wrappers, as ``gym.make_vec(..., wrappers=[...])`` and sb3's ``VecEnv`` build
them, work too: the first ``ShieldWrapper`` built over a shield drives it, every further one
built over the same shield while the first is alive drives a new cursor of it, so sub-envs never
mix their states (issue 9, defect 8). With ``AsyncVectorEnv`` each worker process would get a
copy of the shield: use ``ShieldVectorWrapper`` around it instead (the shield stays in this
process).
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Hashable, Sequence
from typing import Any, Protocol, SupportsFloat

import gymnasium as gym
import numpy as np

from ltlshield.errors import ModelError
from ltlshield.shield.protocols import DrivableShield, Learner

__all__ = ["Drivable", "ShieldVectorWrapper", "ShieldWrapper", "WrapperError"]

StateFn = Callable[[Any, dict[str, Any]], Hashable]
UNNAMED = ("block", "pass")
PICK_CACHE_MAX = 1 << 12  # distinct proposals whose checked form a wrapper keeps
# (proposed env index or None, shield names to choose among, unnamed index to pass or -1,
# the proposed action's shield name or None)
_Pick = tuple[int | None, tuple[str, ...], int, str | None]


class Drivable(DrivableShield, Protocol):
    """What the wrappers drive: a ``DrivableShield`` whose automaton state ``q`` they read
    (an unnamed action passed through keeps it). ``Shield``, ``OnlineShield`` and their
    cursors have it."""

    @property
    def q(self) -> int:
        """The current automaton state."""
        ...


class WrapperError(ModelError, ValueError):
    """A wrapper set up or called with arguments that do not fit the env or the shield."""


# id(shield) -> the wrapper driving it (a wrapper holds its shield, so the id stays valid)
_drivers: dict[int, weakref.ref[ShieldWrapper]] = {}


def _claim(shield: Drivable, wrapper: ShieldWrapper) -> Drivable:
    """``shield`` itself if no live wrapper drives it yet, else a new cursor of it."""
    ref = _drivers.get(id(shield))
    owner = ref() if ref is not None else None
    if owner is not None and owner._source is shield:
        return _cursor(shield)
    _drivers[id(shield)] = weakref.ref(wrapper)
    return shield


def _cursor(shield: Drivable) -> Drivable:
    cursor: Drivable = shield.cursor()  # type: ignore[assignment]  # cursors have q
    return cursor


def _learner(shield: Drivable) -> Learner | None:
    """The object to ``record`` executed transitions on, or None (a fixed table)."""
    return shield if isinstance(shield, Learner) else None


def _drivable(shield: object) -> None:
    """Refuse a non-shield at once (checked on the type: an online shield that has met no
    state yet has no ``state``, which an ``isinstance`` check on the protocol would read)."""
    methods = ("reset", "mask", "choose", "step", "cursor")
    if not all(callable(getattr(type(shield), m, None)) for m in methods):
        raise TypeError(
            f"expected a shield (Shield, OnlineShield or a cursor of one), got "
            f"{type(shield).__name__} (ltlshield.shield.protocols.DrivableShield)"
        )


class _Plan:
    """What a wrapper precomputes from (env action space, action names, shield)."""

    def __init__(
        self,
        space: gym.Space[Any],
        shield: Drivable,
        actions: Sequence[str | None] | None,
        unnamed: str,
    ) -> None:
        if not isinstance(space, gym.spaces.Discrete):
            raise WrapperError(f"a shield needs a Discrete action space, got {space}")
        if unnamed not in UNNAMED:
            raise WrapperError(f"unnamed must be 'block' or 'pass', got {unnamed!r}")
        known = tuple(shield.actions)
        names = tuple(known if actions is None else actions)
        n = int(space.n)
        if len(names) != n:
            shown = ", ".join(str(a) for a in names)
            raise WrapperError(
                f"the env has {n} actions but {len(names)} action names were given "
                f"({shown}); pass actions=[name of env action 0, 1, ...]"
            )
        named = [a for a in names if a is not None]
        if any(a not in known for a in named) or len(set(named)) != len(named):
            raise WrapperError(
                f"actions must be distinct shield actions ({', '.join(known)}) or None, "
                f"got {', '.join(str(a) for a in names)}"
            )
        self.names = names
        self.start = int(space.start)
        self.n = n
        self.unnamed = unnamed
        self.index = {a: i + self.start for i, a in enumerate(names) if a is not None}
        self.single: list[tuple[str, ...]] = [(a,) if a is not None else () for a in names]
        # env order == shield order: the shield's mask is the env's mask, no copy
        self.identity = names == known
        self.perm = np.array([known.index(a) if a is not None else 0 for a in names])
        self.named = np.array([a is not None for a in names])
        self._masks: dict[bytes, np.ndarray] = {}
        # checked proposals by int or tuple of ints (pick): hashing makes 4, np.int64(4),
        # 4.0 and True hit the same entry, and their checks agree
        self.picks: dict[Any, _Pick] = {}

    def mask(self, shield: Drivable) -> np.ndarray:
        """Allowed env actions (bool, env order; read-only, shared: copy before changing)."""
        m: np.ndarray = shield.mask()  # cached per table entry, read-only: no copy per step
        return m if self.identity else self.env_mask(m)

    def env_mask(self, m: np.ndarray) -> np.ndarray:
        """The shield's mask ``m`` (shield action order) in env action order."""
        key = m.tobytes()
        out = self._masks.get(key)
        if out is None:
            out = m[self.perm] & self.named
            if self.unnamed == "pass":
                out |= ~self.named
            out.flags.writeable = False
            self._masks[key] = out
        return out

    def pick(self, action: Any) -> _Pick:
        """``candidates(action)``, cached for plain ints and lists/tuples of ints (an agent
        proposes the same few rankings again and again: the check and the name lookups are
        paid once per distinct proposal)."""
        kind = type(action)
        if kind is int:
            key: Any = action
        elif kind is list or kind is tuple:
            key = tuple(action)
        else:
            return self.candidates(action)
        try:
            return self.picks[key]
        except KeyError:
            pass
        except TypeError:  # an unhashable element: the full check says what is wrong
            return self.candidates(action)
        out = self.candidates(action)
        if kind is int or all(type(a) is int for a in key):
            if len(self.picks) >= PICK_CACHE_MAX:
                self.picks.clear()  # bounded: recomputing a pick is cheap
            self.picks[key] = out
        return out

    def candidates(self, action: Any) -> _Pick:
        """(proposed env index or None, shield names to choose among, index of an unnamed
        action to pass through or -1, the proposed action's name or None); raises before
        anything moves."""
        if type(action) is int or isinstance(action, np.integer):
            i = int(action) - self.start
            if not 0 <= i < self.n:
                raise WrapperError(f"action {action!r} is outside the env's action space")
            name = self.names[i]
            if name is None and self.unnamed == "pass":
                return int(action), (), int(action), None
            return int(action), self.single[i], -1, name
        ranked = _as_indices(action)
        for a in ranked:
            if not 0 <= a - self.start < self.n:
                raise WrapperError(f"action {action!r} is outside the env's action space")
        if not ranked:
            return None, (), -1, None
        first = self.names[ranked[0] - self.start]
        if first is None and self.unnamed == "pass":
            return ranked[0], (), ranked[0], None
        names = [self.names[a - self.start] for a in ranked]
        return ranked[0], tuple(a for a in names if a is not None), -1, first


class ShieldWrapper(gym.Wrapper[Any, Any, Any, Any], gym.utils.RecordConstructorArgs):
    """Substitute unsafe actions; expose the shield's mask in ``info`` and ``action_masks()``.

    ``step(action)`` takes an env action index, or a ranked sequence of indices (best first:
    the case study's top-3 proposals). The shield executes the first allowed one (else its
    safest action) and the env steps with it. ``info["action_mask"]`` (bool, env action order,
    read-only) and ``action_masks()`` (sb3-contrib's ``MaskablePPO``) are the actions allowed in
    the state reached; ``info["shield"]`` reports ``proposed``, ``executed`` (indices and
    names), ``intervened`` and, for a learning shield, ``resynthesized``. The action is checked
    before the env steps: a rejected call changes neither the env nor the shield.

    A vector version exists: ``ShieldVectorWrapper`` (module docstring).

    Args:
        env: an environment with a ``Discrete`` action space.
        shield: a ``Shield``, an ``OnlineShield`` or a cursor of either.
        state_fn: ``(obs, info) -> state``, the shield's abstract state.
        actions: the shield's name of env action 0, 1, ... (``None``: not in the spec).
        unnamed: ``"block"`` or ``"pass"``: what happens to env actions named ``None``.

    Raises:
        WrapperError (a ``ValueError``): if the action space is not ``Discrete``, the names do
        not fit, or ``step`` gets an action outside the action space.

    Example:
        >>> import gymnasium as gym
        >>> from ltlshield import OnlineShield
        >>> from ltlshield.envs.frozenlake import frozenlake_adapter
        >>> env = gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True)
        >>> lake = frozenlake_adapter(env)
        >>> shield = OnlineShield(lake.spec, actions=lake.actions, labels=lake.labels,
        ...                       prior=lake.prior, mode="max-risk", delta=0.1, horizon=5)
        >>> env = ShieldWrapper(env, shield, lake.state_fn)
        >>> obs, info = env.reset(seed=0)
        >>> info["action_mask"].tolist()   # from the start cell every move is safe
        [True, True, True, True]
        >>> obs, reward, terminated, truncated, info = env.step(2)
        >>> sorted(info["shield"])
        ['executed', 'executed_name', 'intervened', 'proposed', 'proposed_name', 'resynthesized']

    Change logs:
        * 0.1 - ``RecordConstructorArgs``, ``unnamed``, cursors for wrappers sharing a shield,
          validation before the env steps, the ``Learner`` protocol.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        shield: Drivable,
        state_fn: StateFn,
        *,
        actions: Sequence[str | None] | None = None,
        unnamed: str = "block",
    ) -> None:
        gym.utils.RecordConstructorArgs.__init__(
            self, shield=shield, state_fn=state_fn, actions=actions, unnamed=unnamed
        )
        gym.Wrapper.__init__(self, env)
        if not callable(state_fn):
            raise TypeError(f"state_fn must be a function (obs, info) -> state, got {state_fn!r}")
        _drivable(shield)
        self._plan = _Plan(env.action_space, shield, actions, unnamed)
        self._source = shield
        self.shield = _claim(shield, self)
        self.state_fn = state_fn
        self.action_names = self._plan.names
        self._learner = _learner(self.shield)

    def action_masks(self) -> np.ndarray:
        """Allowed env actions in the current state (bool array, env action order)."""
        return self._plan.mask(self.shield)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self.shield.reset(self.state_fn(obs, info))
        # a fresh array at reset (Gymnasium's checker: reset infos share no object); steps
        # keep the shield's cached read-only mask
        info["action_mask"] = self._plan.mask(self.shield).copy()
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """``action``: an env action index, or a ranked sequence of them (best first)."""
        plan = self._plan
        try:  # a proposal seen before (plan.pick's cache; misses take the full check)
            pick = plan.picks[tuple(action) if type(action) is list else action]
        except (KeyError, TypeError):
            pick = plan.pick(action)
        proposed, candidates, passed, proposed_name = pick
        if passed >= 0:
            return self._pass(passed)
        shield = self.shield
        executed_name = shield.choose(candidates)
        executed = plan.index[executed_name]
        learner = self._learner
        before = shield.state if learner is not None else None
        obs, reward, terminated, truncated, info = self.env.step(executed)
        reached = self.state_fn(obs, info)
        if learner is not None:  # a learning shield gets every executed transition
            learner.record(before, executed_name, reached)
        resynthesized = shield.step(executed_name, reached)
        info["shield"] = shield_info = {
            "proposed": proposed,
            "executed": executed,
            "proposed_name": proposed_name,
            "executed_name": executed_name,
            "intervened": proposed is not None and proposed != executed,
        }
        if learner is not None:
            shield_info["resynthesized"] = bool(resynthesized)
        mask = shield.mask()
        info["action_mask"] = mask if plan.identity else plan.env_mask(mask)
        return obs, reward, terminated, truncated, info

    def _pass(self, action: int) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """An env action the spec does not name, with ``unnamed="pass"``: unshielded."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.shield.reset(self.state_fn(obs, info), self.shield.q)
        info["shield"] = {
            "proposed": action, "executed": action, "proposed_name": None,
            "executed_name": None, "intervened": False, "passed": True,
        }  # fmt: skip
        info["action_mask"] = self._plan.mask(self.shield)
        return obs, reward, terminated, truncated, info


def _as_indices(action: Any) -> list[int]:
    try:
        if isinstance(action, np.ndarray):
            return [int(a) for a in action.reshape(-1)]
        if isinstance(action, list | tuple):
            return [int(a) for a in action]
        return [int(action)]
    except (TypeError, ValueError):
        raise WrapperError(
            f"expected an action index or a sequence of them, got {action!r}"
        ) from None


class ShieldVectorWrapper(gym.vector.VectorWrapper):
    """The vector version of ``ShieldWrapper``: one cursor per sub-environment.

    Every sub-env steps its own cursor (``shield.cursor()``) over the shared table (and, for an
    ``OnlineShield``, the shared count store: each sub-env's transitions teach all of them).
    Works over any ``VectorEnv`` (``gym.make_vec``, sync or async: the shield stays in this
    process) and in each autoreset mode: ``NextStep`` (the step after an episode ends resets
    that sub-env; its action is ignored, the cursor restarts), ``SameStep`` (the transition is
    read from ``info["final_obs"]``/``info["final_info"]``, then the cursor restarts from the
    reset observation) and ``Disabled`` (``reset(options={"reset_mask": m})`` restarts the
    cursors of ``m``).

    ``step(actions)`` takes an array of ``num_envs`` env action indices, or ``(num_envs, k)``
    ranked proposals. ``info["action_mask"]`` and ``action_masks()`` are ``(num_envs, n)``
    bool arrays; ``info["shield"]`` holds per-env arrays ``proposed``, ``executed``,
    ``intervened`` (``info["_shield"]`` marks the sub-envs that stepped, not reset).

    Args:
        env: a ``VectorEnv`` whose single action space is ``Discrete``.
        shield: a ``Shield`` or an ``OnlineShield`` (anything with ``cursor()``).
        state_fn, actions, unnamed: as for ``ShieldWrapper``.

    Raises:
        WrapperError (a ``ValueError``): as for ``ShieldWrapper``, or if ``actions`` does not
        have one entry per sub-env.

    Example:
        >>> import gymnasium as gym
        >>> from ltlshield import OnlineShield
        >>> from ltlshield.envs.frozenlake import frozenlake_adapter
        >>> envs = gym.make_vec("FrozenLake-v1", num_envs=3, map_name="4x4", is_slippery=False)
        >>> lake = frozenlake_adapter(envs.envs[0])
        >>> shield = OnlineShield(lake.spec, actions=lake.actions, labels=lake.labels,
        ...                       prior=lake.prior, mode="max-risk", delta=0.1, horizon=5)
        >>> envs = ShieldVectorWrapper(envs, shield, lake.state_fn)
        >>> obs, info = envs.reset(seed=0)
        >>> envs.action_masks().shape
        (3, 4)
        >>> obs, rewards, terminations, truncations, info = envs.step([1, 2, 2])
        >>> [c.state for c in envs.cursors]
        ['4', '1', '1']
    """

    def __init__(
        self,
        env: gym.vector.VectorEnv[Any, Any, Any],
        shield: Drivable,
        state_fn: StateFn,
        *,
        actions: Sequence[str | None] | None = None,
        unnamed: str = "block",
    ) -> None:
        super().__init__(env)
        if not callable(state_fn):
            raise TypeError(f"state_fn must be a function (obs, info) -> state, got {state_fn!r}")
        _drivable(shield)
        self._plan = _Plan(env.single_action_space, shield, actions, unnamed)
        self.shield = shield
        self.state_fn = state_fn
        self.action_names = self._plan.names
        self.cursors = [_cursor(shield) for _ in range(env.num_envs)]
        self._learners = [_learner(c) or _learner(shield) for c in self.cursors]
        mode = env.metadata.get("autoreset_mode", gym.vector.AutoresetMode.NEXT_STEP)
        self.autoreset_mode = gym.vector.AutoresetMode(mode)
        self._autoreset = np.zeros(env.num_envs, dtype=bool)
        self._any_learner = any(x is not None for x in self._learners)
        self._split = _splitter(env.observation_space)

    def action_masks(self) -> np.ndarray:
        """Allowed env actions per sub-env: bool ``(num_envs, n)`` (a new array)."""
        mask = self._plan.mask
        return np.array([mask(c) for c in self.cursors], dtype=bool).reshape(
            self.num_envs, self._plan.n
        )

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        obs, infos = self.env.reset(seed=seed, options=options)  # type: ignore[arg-type]
        mask = None if not options or "reset_mask" not in options else options["reset_mask"]
        which = range(self.num_envs) if mask is None else np.flatnonzero(mask).tolist()
        batch, subs = self._split(obs), _sub_infos(infos, self.num_envs)
        for i in which:
            self.cursors[i].reset(self.state_fn(batch[i], subs[i]))
            self._autoreset[i] = False
        infos["action_mask"] = self.action_masks()
        infos["_action_mask"] = np.ones(self.num_envs, dtype=bool)
        return obs, infos

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        n, plan = self.num_envs, self._plan
        rows = np.asarray(actions)
        if rows.shape[:1] != (n,):
            raise WrapperError(f"expected {n} actions (one per sub-env), got {actions!r}")
        picks = [plan.pick(a) for a in rows.tolist()]  # validate all first
        if self.autoreset_mode == gym.vector.AutoresetMode.NEXT_STEP:
            resetting = self._autoreset.tolist()
        else:
            resetting = [False] * n
        executed = [plan.start] * n
        proposed = [-1] * n
        names: list[str | None] = [None] * n
        cursors = self.cursors
        for i, (prop, cands, passed, _) in enumerate(picks):
            if resetting[i]:
                continue  # the env resets this sub-env and ignores its action
            proposed[i] = -1 if prop is None else prop
            if passed >= 0:
                executed[i] = passed
            else:
                name = names[i] = cursors[i].choose(cands)
                executed[i] = plan.index[name]
        before = [c.state for c in cursors] if self._any_learner else []
        ex = np.array(executed, dtype=np.int64)
        obs, rewards, terms, truncs, infos = self.env.step(ex.copy())
        done = np.logical_or(terms, truncs)
        self._follow(obs, infos, names, before, resetting, done.tolist())
        self._autoreset = done
        # per-env flags in Python, one array each (numpy calls dominate at this size)
        stepped = [not r for r in resetting]
        intervened = [
            go and p >= 0 and p != e for go, p, e in zip(stepped, proposed, executed, strict=True)
        ]
        infos["shield"] = {
            "proposed": np.array(proposed, dtype=np.int64),
            "executed": ex,
            "intervened": np.array(intervened, dtype=bool),
        }
        infos["_shield"] = np.array(stepped, dtype=bool)
        infos["action_mask"] = self.action_masks()
        infos["_action_mask"] = np.ones(n, dtype=bool)
        return obs, rewards, terms, truncs, infos

    def _follow(
        self, obs: Any, infos: dict[str, Any], names: list[str | None], before: list[Any],
        resetting: list[bool], done: list[bool],
    ) -> None:  # fmt: skip
        """Step (or restart) every cursor after the vector env stepped."""
        batch, subs = self._split(obs), _sub_infos(infos, self.num_envs)
        same_step = self.autoreset_mode == gym.vector.AutoresetMode.SAME_STEP
        state_fn = self.state_fn
        for i, cursor in enumerate(self.cursors):
            info = subs[i]
            if resetting[i]:
                cursor.reset(state_fn(batch[i], info))
                continue
            final = same_step and done[i]
            reached = (
                state_fn(infos["final_obs"][i], _sub_info(infos["final_info"], i))
                if final
                else state_fn(batch[i], info)
            )
            name = names[i]
            if name is None:  # an unnamed action passed through
                cursor.reset(reached, cursor.q)
            else:
                learner = self._learners[i]
                if learner is not None:
                    learner.record(before[i], name, reached)
                cursor.step(name, reached)
            if final:
                cursor.reset(state_fn(batch[i], info))


def _splitter(space: gym.Space[Any]) -> Callable[[Any], list[Any]]:
    """The function splitting a batched observation into the sub-envs' ones: ``list`` for the
    array spaces (``gym.vector.utils.iterate`` is ``iter`` there), else ``iterate``."""
    if type(space) in (gym.spaces.Box, gym.spaces.MultiDiscrete, gym.spaces.MultiBinary):
        return list

    def split(obs: Any) -> list[Any]:
        return list(gym.vector.utils.iterate(space, obs))

    return split


def _sub_infos(infos: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """Every sub-env's info out of a vector env's batched info dict (``_sub_info`` for
    ``i = 0 .. n - 1``, in one pass over the keys)."""
    out: list[dict[str, Any]] = [{} for _ in range(n)]
    for key, value in infos.items():
        if key.startswith("_"):
            continue
        present = infos.get("_" + key)
        column = _sub_infos(value, n) if isinstance(value, dict) else value
        for i in range(n):
            if present is None or present[i]:
                out[i][key] = column[i]
    return out


def _sub_info(infos: dict[str, Any], i: int) -> dict[str, Any]:
    """Sub-env ``i``'s info out of a vector env's batched info dict."""
    out: dict[str, Any] = {}
    for key, value in infos.items():
        if key.startswith("_"):
            continue
        present = infos.get("_" + key)
        if present is not None and not present[i]:
            continue
        out[key] = _sub_info(value, i) if isinstance(value, dict) else value[i]
    return out
