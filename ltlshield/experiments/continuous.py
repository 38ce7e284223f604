"""One training run in the continuous Grid-world (``envs.continuous``), through ``ShieldWrapper``.

Configurations: ``none`` (the learner alone), ``offline`` (spec + the nominal abstract model),
``online`` (Algorithm 1 on plain counts of abstract transitions) and ``pseudo`` (Algorithm 1
on kernel pseudo-counts, ``mdp/pseudocounts.py``). There is no ``oracle``: the abstract MDP
of the continuous world has no exact transition probabilities (they depend on where in a cell
the agent is). Agents: tabular Q-learning over (abstract cell, next goal), proposing its three
best actions to the wrapper (``agent="q"``), or MaskablePPO on the raw observation
(``agent="ppo"``, ``agents/ppo.py``, the optional ``deep`` extra).

``RunRecorder`` (outermost wrapper) gathers the tabular study's metrics from what every step
returns, so both agents are measured the same way and ``experiments.summary``/``plots``
apply unchanged (``RunResult``).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from ltlshield.envs.abstraction import ACTIONS
from ltlshield.envs.continuous import ContinuousGridWorld, nominal_mdp, nominal_prior
from ltlshield.envs.gridmap import GridMap
from ltlshield.errors import UserError
from ltlshield.experiments.config import DEFAULT_HORIZON
from ltlshield.experiments.train import FINAL_SHARE, RunResult

if TYPE_CHECKING:  # the shield stack is imported on first use
    from ltlshield.shield.inputs import SpecLike
    from ltlshield.shield.online import OnlineShield
    from ltlshield.shield.runtime import Shield

SHIELDS = ("none", "offline", "online", "pseudo")
# Fig. 2 map, continuous: moving off a bomb also fails when the noisy path grazes the walls
# beside it, so the measured P(stay | bomb, down) is about 0.42 (cyan) and 0.28 (purple), and
# the risk of stepping onto the bombs about 0.16 and 0.07 (docs/results.md); the default bound
# lies between the two, as the tabular study's 0.06 does for its 0.096 and 0.032.
CONTINUOUS_DELTA = 0.1
AGENTS = ("q", "ppo")


@dataclass(frozen=True)
class ContinuousConfig:
    """One configuration and seed of the continuous study (immutable, JSON-friendly)."""

    shield: str = "none"
    agent: str = "q"
    steps: int = 100_000
    seed: int = 0
    delta: float = CONTINUOUS_DELTA
    horizon: int = DEFAULT_HORIZON
    max_episode_steps: int = 500
    noise: float = 0.1  # standard deviation of a move's Gaussian noise (map units)
    step_length: float = 1.0
    cells_per_unit: int = 1
    label_rule: str = "intersect"
    alpha: float = 0.1
    gamma: float = 0.99
    epsilon: float = 0.1
    initial_q: float = 1.0
    prior_weight: float = 10.0
    min_new_samples: int = 5
    kernel_decay: float = 0.25  # pseudo: weight of a neighbouring cell (1 on the cell itself)
    kernel_radius: int = 1
    per_goal_reward: bool = False  # PPO: 1/n_goals per goal reached in order
    curve_points: int = 100
    eval_episodes: int = 20  # deployment: greedy policy + final shield, episodes after training
    trip_from: str = "blue"
    trip_to: str = "green"

    def __post_init__(self) -> None:
        if self.shield not in SHIELDS:
            raise UserError(
                f"unknown continuous shield {self.shield!r}; expected one of {', '.join(SHIELDS)}"
            )
        if self.agent not in AGENTS:
            raise UserError(f"unknown agent {self.agent!r}; expected one of {', '.join(AGENTS)}")
        if self.steps < 1 or self.curve_points < 1 or self.max_episode_steps < 1:
            raise UserError("steps, curve points and the episode step limit must be positive")
        if not 0.0 <= self.kernel_decay <= 1.0:
            raise UserError(f"kernel decay must be in [0, 1], got {self.kernel_decay}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def make_env(self, gmap: GridMap) -> ContinuousGridWorld:
        return ContinuousGridWorld(
            gmap,
            step_length=self.step_length,
            noise=self.noise,
            max_steps=self.max_episode_steps,
            cells_per_unit=self.cells_per_unit,
            label_rule=self.label_rule,  # type: ignore[arg-type]
            per_goal_reward=self.per_goal_reward,
        )


def build_shield(
    env: ContinuousGridWorld, spec: SpecLike, cfg: ContinuousConfig
) -> Shield | OnlineShield | None:
    """The shield of a configuration over the env's abstract cells (None for ``none``)."""
    if cfg.shield == "none":
        return None
    free = [s for s in env.discretizer.names() if "wall" not in env.labels(s)]
    options: dict[str, Any] = {"mode": "max-risk", "delta": cfg.delta, "horizon": cfg.horizon}
    if cfg.shield == "offline":
        from ltlshield.shield.synthesis import synthesize

        return synthesize(
            spec, nominal_mdp(env), initial_states=free, on_unknown="monitor", **options
        )
    from ltlshield.online import OnlineShield

    prior = nominal_prior(env)
    kw: dict[str, Any] = dict(
        prior_weight=cfg.prior_weight,
        initial_states=free,
        min_new_samples=cfg.min_new_samples,
        **options,
    )
    if cfg.shield == "online":
        return OnlineShield(spec, prior, **kw)
    from ltlshield.experiments.pseudo_online import pseudo_count_shield
    from ltlshield.mdp.pseudocounts import GridKernel, KernelPseudoCounts

    walls = frozenset(s for s in env.discretizer.names() if "wall" in env.labels(s))
    kernel = GridKernel(
        env.discretizer.cells, radius=cfg.kernel_radius, decay=cfg.kernel_decay, exclude=walls
    )
    # the env never lets the agent into a wall or off the map: borrowed evidence for that is
    # dropped (outside=None), own observations never show it
    return pseudo_count_shield(spec, prior, KernelPseudoCounts(kernel, outside=None), **kw)


class RunRecorder(gym.Wrapper[Any, Any, Any, Any]):
    """Measures a run from the outside: violations (by bomb region), cycles, blue→green trips
    by the route of the last bomb crossed, interventions, wall hits, visits per map cell and
    the learning curves. Works for any agent (it only reads what ``step`` returns)."""

    def __init__(
        self, env: gym.Env[Any, Any], base: ContinuousGridWorld, steps: int, cfg: ContinuousConfig
    ) -> None:
        super().__init__(env)
        self.base = base
        m = base.gmap
        self.total = steps
        self.every = max(1, steps // cfg.curve_points)
        self.final_from = steps - steps // FINAL_SHARE
        self.trip_goal = m.order.index(cfg.trip_to) if cfg.trip_to in m.order else -1
        self.trip_ok = self.trip_goal > 0 and m.order[self.trip_goal - 1] == cfg.trip_from
        self.route = {c: m.region_of(c) or "other" for c in m.bombs}
        self.t = self.violations = self.interventions = 0
        self.reward = 0.0
        self.trips: dict[str, int] = {}
        self.trips_final: dict[str, int] = {}
        self.by_region: dict[str, int] = {}
        self.visits = [0] * m.n_cells
        self.lengths: list[int] = []
        self.curve: tuple[list[int], list[int], list[int]] = ([], [], [])
        self._goal = 0
        self._last_bomb: str | None = None
        self._episode_t = 0
        self._cell = base.cell
        from ltlshield.experiments.estimators import SameDataEstimates

        d = base.discretizer
        walls = frozenset(s for s in d.names() if "wall" in base.labels(s))
        bombs = tuple((m.region_of(c) or "other", base.discretizer.name((c[0] + 0.5, c[1] + 0.5)))
                      for c in sorted(m.bombs))  # fmt: skip
        self.same_data = SameDataEstimates(d.cells, walls, bombs, steps, decay=cfg.kernel_decay,
                                           radius=cfg.kernel_radius)  # fmt: skip

    def action_masks(self) -> np.ndarray:
        """The shield's mask (sb3-contrib's MaskablePPO asks the outermost wrapper)."""
        inner = self.env
        if hasattr(inner, "action_masks"):
            return np.array(inner.action_masks(), dtype=bool)  # a writable copy (torch)
        return np.ones(len(ACTIONS), dtype=bool)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        if self._episode_t:
            self.lengths.append(self._episode_t)
        self._episode_t = 0
        self._goal = 0
        self._last_bomb = None
        obs, info = self.env.reset(**kwargs)
        self._cell = info["cell"]
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        self._episode_t += 1
        self.reward += float(reward)
        cell = self.base.map_cell(self.base.pos)
        self.visits[cell[1] * self.base.gmap.width + cell[0]] += 1
        shield_info = info.get("shield")
        if shield_info is not None and shield_info.get("intervened"):
            self.interventions += 1
        executed = shield_info["executed_name"] if shield_info else ACTIONS[int(action)]
        self.same_data.record(self.t, self._cell, executed, info["cell"])
        self._cell = info["cell"]
        self._trips(int(obs["goal"]), cell)
        if terminated:
            self.violations += 1
            key = self.route.get(cell, "other")
            self.by_region[key] = self.by_region.get(key, 0) + 1
        if self.t % self.every == 0 or self.t == self.total:
            for series, value in zip(
                self.curve, (self.t, self.base.cycles, self.violations), strict=True
            ):
                series.append(value)
        return obs, reward, terminated, truncated, info

    def _trips(self, goal: int, cell: tuple[int, int]) -> None:
        if not self.trip_ok:
            return
        if goal == self.trip_goal:
            if self._goal != self.trip_goal:
                self._last_bomb = None
            if cell in self.route:
                self._last_bomb = self.route[cell]
        elif self._goal == self.trip_goal:  # just reached trip_to
            key = self._last_bomb or "none"
            self.trips[key] = self.trips.get(key, 0) + 1
            if self.t > self.final_from:
                self.trips_final[key] = self.trips_final.get(key, 0) + 1
        self._goal = goal

    def result(self, cfg: ContinuousConfig, shield: Any, seconds: float, setup: float) -> RunResult:
        lengths = [*self.lengths, self._episode_t] if self._episode_t else list(self.lengths)
        log = tuple(shield.log_dicts()) if hasattr(shield, "log_dicts") else ()
        resyn = float(getattr(shield, "resynthesis_seconds", 0.0)) if log else 0.0
        return RunResult(
            shield=cfg.shield,
            seed=cfg.seed,
            steps=self.t,
            violations=self.violations,
            cycles=self.base.cycles,
            reward=self.reward,
            episodes=len(lengths),
            episode_lengths=tuple(lengths),
            interventions=self.interventions,
            wall_hits=self.base.wall_hits,
            resyntheses=len(log),
            resynthesis_seconds=resyn,
            resynthesis_log=log,
            trips=dict(sorted(self.trips.items())),
            trips_final=dict(sorted(self.trips_final.items())),
            violations_by_region=dict(sorted(self.by_region.items())),
            curve_steps=tuple(self.curve[0]),
            curve_cycles=tuple(self.curve[1]),
            curve_violations=tuple(self.curve[2]),
            visits=tuple(self.visits),
            seconds=seconds,
            setup_seconds=setup,
        )


def make_training_env(
    gmap: GridMap, spec: Any, cfg: ContinuousConfig
) -> tuple[RunRecorder, ContinuousGridWorld, Any]:
    """The env stack of a run: ``RunRecorder(ShieldWrapper(ContinuousGridWorld))`` (no
    ShieldWrapper for ``none``); returns (env, base env, shield)."""
    from ltlshield.gym import ShieldWrapper

    base = cfg.make_env(gmap)
    shield = build_shield(base, spec, cfg)
    inner: gym.Env[Any, Any] = base
    if shield is not None:
        inner = ShieldWrapper(base, shield, state_fn=_cell_of, actions=list(ACTIONS))
    return RunRecorder(inner, base, cfg.steps, cfg), base, shield


def train_continuous(
    gmap: GridMap, spec: Any, cfg: ContinuousConfig, *, out_dir: Path | None = None
) -> RunResult:
    """Train one configuration; with ``out_dir`` save the agent (and the final shield)."""
    return train_run(gmap, spec, cfg, out_dir=out_dir)[0]


def train_run(
    gmap: GridMap, spec: Any, cfg: ContinuousConfig, *, out_dir: Path | None = None
) -> tuple[RunResult, Any, RunRecorder]:
    """``train_continuous``, also returning the final shield (None for ``none``) and the
    recorder (``recorder.same_data``: plain vs pseudo-count estimates on the run's data)."""
    setup = time.perf_counter()
    env, base, shield = make_training_env(gmap, spec, cfg)
    setup_seconds = time.perf_counter() - setup
    began = time.perf_counter()
    if cfg.agent == "q":
        agent = _train_q(env, base, cfg, shielded=shield is not None)
    else:
        from ltlshield.agents.ppo import train_ppo

        agent = train_ppo(env, cfg.steps, seed=cfg.seed, gamma=cfg.gamma, masked=shield is not None)
    seconds = time.perf_counter() - began
    result = env.result(cfg, shield, seconds, setup_seconds)
    if cfg.eval_episodes:
        episodes, violations, cycles, steps = deploy(gmap, cfg, agent, shield)
        result = replace(result, eval_episodes=episodes, eval_violations=violations,
                         eval_cycles=cycles, eval_steps=steps)  # fmt: skip
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        agent.save(out_dir / ("qtable.npz" if cfg.agent == "q" else "ppo.zip"))
        if hasattr(shield, "log_dicts"):
            shield.save(out_dir)
        elif shield is not None:
            shield.save(out_dir / "shield.json")
    return result, shield, env


def deploy(
    gmap: GridMap, cfg: ContinuousConfig, agent: Any, shield: Shield | OnlineShield | None
) -> tuple[int, int, int, int]:
    """Algorithm 1's last line: the trained agent acting greedily (Q: argmax; PPO:
    deterministic, masked) behind the final shield (no more learning), ``cfg.eval_episodes``
    episodes on an env seeded apart from training. Returns (episodes, violations, cycles,
    steps)."""
    from ltlshield.experiments.train import EVAL_SEED, deployed_shield
    from ltlshield.gym import ShieldWrapper

    base = cfg.make_env(gmap)
    env: gym.Env[Any, Any] = base
    if shield is not None:
        env = ShieldWrapper(base, deployed_shield(shield), state_fn=_cell_of, actions=list(ACTIONS))
    d = base.discretizer
    index = {name: i for i, name in enumerate(d.names())}
    n_goals = len(gmap.order)
    violations = steps = 0
    for episode in range(cfg.eval_episodes):
        obs, info = env.reset(seed=cfg.seed + EVAL_SEED if episode == 0 else None)
        done = False
        while not done:
            if cfg.agent == "q":
                action: Any = agent.greedy(index[info["cell"]] * n_goals + int(obs["goal"]))
            else:
                masks = np.array(env.action_masks()) if shield is not None else None  # type: ignore[attr-defined]
                action, _ = agent.predict(obs, deterministic=True, action_masks=masks)
            obs, _, terminated, truncated, info = env.step(int(action))
            violations += terminated
            steps += 1
            done = terminated or truncated
    return cfg.eval_episodes, violations, base.cycles, steps


def _cell_of(obs: Any, info: dict[str, Any]) -> str:
    return str(info["cell"])


def _train_q(
    env: RunRecorder, base: ContinuousGridWorld, cfg: ContinuousConfig, *, shielded: bool
) -> Any:
    """Tabular Q-learning over (abstract cell, next goal); with a shield the three best
    actions go to the wrapper, which executes the first allowed one; proposals it replaced
    learn the transition that happened (as in the tabular study)."""
    from ltlshield.agents.qlearning import QLearner, QParams

    d = base.discretizer
    n_goals = len(base.gmap.order)
    index = {name: i for i, name in enumerate(d.names())}
    params = QParams(cfg.alpha, cfg.gamma, cfg.epsilon, cfg.initial_q)
    agent = QLearner(d.n_cells * n_goals, len(ACTIONS), params, seed=cfg.seed + 7919)

    def state(obs: Any, info: dict[str, Any]) -> int:
        return index[info["cell"]] * n_goals + int(obs["goal"])

    obs, info = env.reset(seed=cfg.seed)
    s = state(obs, info)
    for _ in range(cfg.steps):
        cands = agent.candidates(s)
        obs, reward, terminated, truncated, info = env.step(cands if shielded else cands[0])
        a = int(info["shield"]["executed"]) if shielded else cands[0]
        s2 = state(obs, info)
        agent.update(s, a, float(reward), s2, terminated)
        if a != cands[0]:
            rejected = cands[: cands.index(a)] if a in cands else cands
            for c in rejected:
                agent.update(s, c, float(reward), s2, terminated)
        if terminated or truncated:
            obs, info = env.reset()
            s2 = state(obs, info)
        s = s2
    return agent
