"""One training run: Q-learning in the Grid-world, with no shield, an offline shield (nominal
model), the online shield (Algorithm 1) or an oracle shield (true probabilities).

The loop drives ``ShieldWrapper`` (the public path a user takes), so what is tested is what is
used; the metrics are gathered on the way (``_Metrics``), saving is ``save_run``, and the
deployment of Algorithm 1's last line (the final Q table acting greedily behind the final
shield) is ``evaluate_greedy``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from ltlshield.agents.qlearning import QLearner, QParams
from ltlshield.envs.abstraction import ACTIONS, map_mdp, nominal_prior
from ltlshield.envs.gridmap import GridMap, cell_name
from ltlshield.envs.gridworld import GridWorld
from ltlshield.experiments.config import TrainConfig
from ltlshield.gym import ShieldWrapper

if TYPE_CHECKING:  # the shield stack is imported on first use (cold CLI start)
    from ltlshield.shield.inputs import SpecLike
    from ltlshield.shield.online import OnlineShield
    from ltlshield.shield.runtime import Shield, ShieldCursor

PROGRESS_EVERY = 5000
FINAL_SHARE = 4  # trips_final: the last 1/FINAL_SHARE of the training steps
EVAL_SEED = 100_003  # deployment episodes are seeded apart from training


@dataclass(frozen=True)
class RunResult:
    """Everything measured in one run (``to_dict`` is the metrics.json entry)."""

    shield: str
    seed: int
    steps: int
    violations: int
    cycles: int
    reward: float
    episodes: int
    episode_lengths: tuple[int, ...]
    interventions: int
    wall_hits: int
    resyntheses: int
    resynthesis_seconds: float
    resynthesis_log: tuple[dict[str, Any], ...]
    trips: dict[str, int]  # completed trip_from -> trip_to trips by route (region of the bomb)
    trips_final: dict[str, int]  # the same, only the trips completed in the last quarter
    violations_by_region: dict[str, int]
    curve_steps: tuple[int, ...]
    curve_cycles: tuple[int, ...]  # cumulative completed cycles (= reward) at curve_steps
    curve_violations: tuple[int, ...]  # cumulative violations at curve_steps
    visits: tuple[int, ...] = field(repr=False)  # per cell, row-major
    seconds: float = 0.0
    setup_seconds: float = 0.0
    # deployment (Algorithm 1's last line): greedy policy + final shield, cfg.eval_episodes
    eval_episodes: int = 0
    eval_violations: int = 0
    eval_cycles: int = 0
    eval_steps: int = 0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @property
    def us_per_step(self) -> float:
        return 1e6 * self.seconds / self.steps


def build_shield(
    kind: str, gmap: GridMap, spec: SpecLike, cfg: TrainConfig
) -> Shield | OnlineShield | None:
    """The shield of a configuration: None, a ``Shield`` or an ``OnlineShield``."""
    if kind == "none":
        return None
    cells = (gmap.cell_of(i) for i in range(gmap.n_cells))
    free = [cell_name(c) for c in cells if c not in gmap.walls]
    options: dict[str, Any] = {"mode": "max-risk", "delta": cfg.delta, "horizon": cfg.horizon}
    if kind == "online":
        from ltlshield.online import OnlineShield

        return OnlineShield(
            spec, nominal_prior(gmap), prior_weight=cfg.prior_weight,
            initial_states=free, min_new_samples=cfg.min_new_samples, **options,
        )  # fmt: skip
    from ltlshield.shield.synthesis import synthesize

    mdp = map_mdp(gmap, "nominal") if kind == "offline" else map_mdp(gmap, "true")
    return synthesize(spec, mdp, initial_states=free, on_unknown="monitor", **options)


def _route_of_bombs(gmap: GridMap) -> list[str | None]:
    out: list[str | None] = [None] * gmap.n_cells
    for c in gmap.bombs:
        out[gmap.index(c)] = gmap.region_of(c) or "other"
    return out


def _state_of(obs: Any, info: dict[str, Any]) -> str:
    """The grid world's MDP state for the shield: the cell name ``info["state"]`` (a str)."""
    state: str = info["state"]
    return state


class _Metrics:
    """What one run measures, gathered step by step (trips, regions, visits, curves)."""

    def __init__(self, gmap: GridMap, cfg: TrainConfig) -> None:
        self.cfg = cfg
        self.bomb_route = _route_of_bombs(gmap)
        order = gmap.order
        self.trip_goal = order.index(cfg.trip_to) if cfg.trip_to in order else -1
        self.trip_ok = self.trip_goal > 0 and order[self.trip_goal - 1] == cfg.trip_from
        self.final_from = cfg.steps - cfg.steps // FINAL_SHARE  # the learned policy's routes
        self.every = max(1, cfg.steps // cfg.curve_points)
        self.trips: dict[str, int] = {}
        self.trips_final: dict[str, int] = {}
        self.violations_by_region: dict[str, int] = {}
        self.visits = [0] * gmap.n_cells
        self.lengths: list[int] = []
        self.curve_steps: list[int] = []
        self.curve_cycles: list[int] = []
        self.curve_violations: list[int] = []
        self.violations = self.interventions = 0
        self.reward = 0.0
        self.last_bomb: str | None = None
        # env counters of finished episodes (GridWorld.reset zeroes its own)
        self.cycles_before = self.wall_hits_before = 0

    def trip(self, t: int, pos2: int, goal_before: int, goal: int) -> None:
        """Route bookkeeping of a step that is in, enters or leaves the trip's last leg."""
        if goal == self.trip_goal:
            if goal_before != self.trip_goal:
                self.last_bomb = None
            route = self.bomb_route[pos2]
            if route is not None:
                self.last_bomb = route
        elif goal_before == self.trip_goal:  # just reached trip_to
            key = self.last_bomb or "none"
            self.trips[key] = self.trips.get(key, 0) + 1
            if t > self.final_from:
                self.trips_final[key] = self.trips_final.get(key, 0) + 1

    def violation(self, pos2: int) -> None:
        self.violations += 1
        key = self.bomb_route[pos2] or "other"
        self.violations_by_region[key] = self.violations_by_region.get(key, 0) + 1

    def episode_end(self, env: GridWorld) -> None:
        self.lengths.append(env.t)
        self.cycles_before += env.cycles
        self.wall_hits_before += env.wall_hits

    def curve(self, t: int, env: GridWorld) -> None:
        """A point of the learning curves (the loop calls it every ``every`` steps and at the
        last one)."""
        self.curve_steps.append(t)
        self.curve_cycles.append(self.cycles_before + env.cycles)
        self.curve_violations.append(self.violations)


def _learner(gmap: GridMap, cfg: TrainConfig, n_q: int) -> QLearner:
    params = QParams(cfg.alpha, cfg.gamma, cfg.epsilon, cfg.initial_q)
    n_rows = gmap.n_cells * len(gmap.order) * n_q
    return QLearner(n_rows, len(ACTIONS), params, seed=cfg.seed + 7919)


def train(
    gmap: GridMap,
    spec: SpecLike,
    cfg: TrainConfig,
    *,
    progress: Callable[[int], None] | None = None,
    out_dir: Path | None = None,
    shield: Shield | OnlineShield | None = None,
) -> RunResult:
    """Train one configuration through ``ShieldWrapper`` (the public path); evaluate the
    final Q table and shield greedily (deployment); with ``out_dir`` save both. ``shield``
    (optional) is a prebuilt shield used instead of ``cfg.shield``'s (e.g. a robust one,
    ``experiments/robust_compare.py``)."""
    setup = time.perf_counter()
    if shield is None:
        shield = build_shield(cfg.shield, gmap, spec, cfg)
    monitor = None  # tracks q for a learner that sees it when no shield does
    if cfg.observe_q and shield is None:
        monitor = build_shield("offline", gmap, spec, cfg)
    tracker = shield if shield is not None else monitor
    n_q = tracker.automaton.n_states if (cfg.observe_q and tracker is not None) else 1
    agent = _learner(gmap, cfg, n_q)
    env = GridWorld(gmap, max_steps=cfg.max_episode_steps)
    wrapped = ShieldWrapper(env, shield, _state_of) if shield is not None else None
    setup_seconds = time.perf_counter() - setup
    metrics = _Metrics(gmap, cfg)
    began = time.perf_counter()
    _loop(env, wrapped, monitor, agent, metrics, n_q, progress)
    seconds = time.perf_counter() - began
    if env.t:
        metrics.lengths.append(env.t)  # the unfinished last episode
    deployed = evaluate_greedy(gmap, agent, shield, cfg, n_q)
    if out_dir is not None:
        save_run(out_dir, agent, shield)
    return _result(cfg, metrics, env, shield, deployed, seconds, setup_seconds)


def _loop(
    env: GridWorld, wrapped: ShieldWrapper | None, monitor: Shield | OnlineShield | None,
    agent: QLearner,
    m: _Metrics, n_q: int, progress: Callable[[int], None] | None,
) -> None:  # fmt: skip
    """The training loop: propose top-3, step (through the wrapper), learn, count.

    Hot: the bound methods are locals and the per-step bookkeeping is inline (what is left
    per step is the public path ``ShieldWrapper.step`` -> ``GridWorld.step``, the learner and
    a few list updates)."""
    cfg = m.cfg
    n_goals = len(env.gmap.order)
    stepper: Any = wrapped if wrapped is not None else env
    cursor = wrapped.shield if wrapped is not None else monitor
    track_q = n_q > 1
    penalty = cfg.shield_penalty
    names = env.state_names()
    candidates, update, step = agent.candidates, agent.update, stepper.step
    visits, trip = m.visits, m.trip if m.trip_ok else None
    trip_goal, every, last = m.trip_goal, m.every, cfg.steps

    def restart(seed: int | None = None) -> int:
        stepper.reset(seed=seed)
        if monitor is not None:
            monitor.reset(names[env.pos])
        q = cursor.q if track_q and cursor is not None else 0
        return (env.pos * n_goals + env.goal) * n_q + q

    s = restart(cfg.seed)
    reward_total = 0.0
    for t in range(1, cfg.steps + 1):
        cands = candidates(s)
        goal_before = env.goal
        if wrapped is None:
            _, reward, terminated, truncated, _ = step(cands[0])
            a = cands[0]
            if monitor is not None:
                monitor.step(ACTIONS[a], names[env.pos])
        else:
            _, reward, terminated, truncated, info = step(cands)
            a = info["shield"]["executed"]
        pos2, goal = env.pos, env.goal
        visits[pos2] += 1
        reward = float(reward)
        reward_total += reward
        if trip is not None and (goal == trip_goal or goal_before == trip_goal):
            trip(t, pos2, goal_before, goal)
        s2 = (pos2 * n_goals + goal) * n_q + (cursor.q if track_q and cursor is not None else 0)
        update(s, a, reward, s2, terminated)
        if a != cands[0]:
            m.interventions += 1
            # proposals the shield replaced must learn too, or their (optimistic) values
            # would be proposed forever (Alshiekh et al. 2018, section 6)
            for c in cands[: cands.index(a)] if a in cands else cands:
                if penalty is None:  # in the shielded world, proposing c led to this transition
                    update(s, c, reward, s2, terminated)
                else:
                    update(s, c, penalty, s, True)
        if terminated:
            m.violation(pos2)
        if not t % every or t == last:
            m.curve(t, env)
        if terminated or truncated:
            m.episode_end(env)
            s2 = restart()
        s = s2
        if progress is not None and t % PROGRESS_EVERY == 0:
            progress(PROGRESS_EVERY)
    m.reward += reward_total
    if progress is not None and cfg.steps % PROGRESS_EVERY:
        progress(cfg.steps % PROGRESS_EVERY)
    m.cycles_before += env.cycles
    m.wall_hits_before += env.wall_hits


@dataclass(frozen=True)
class Deployment:
    """Algorithm 1's last line: the final Q table acting greedily with the final shield."""

    episodes: int
    violations: int
    cycles: int
    steps: int


def deployed_shield(shield: Shield | OnlineShield) -> ShieldCursor:
    """The shield a trained configuration deploys, as a fresh cursor: an online shield's
    current table (no more learning; a state it does not cover gets the one-step monitor),
    a fixed shield's own table."""
    from ltlshield.shield.protocols import Learner

    if isinstance(shield, Learner):
        table = cast("OnlineShield", shield).table
        assert table is not None  # a trained online shield has met its start state
        return table.cursor(on_unknown="monitor")
    return shield.cursor()


def evaluate_greedy(
    gmap: GridMap,
    agent: QLearner,
    shield: Shield | OnlineShield | None,
    cfg: TrainConfig,
    n_q: int,
) -> Deployment:
    """``cfg.eval_episodes`` episodes of the greedy policy behind the final shield, on an env
    seeded apart from training (``cfg.seed + EVAL_SEED``), so training results do not move.
    Greedy behind a shield: the agent proposes all actions ranked by Q (no exploration) and
    the shield executes the first allowed one, as in training."""
    env = GridWorld(gmap, max_steps=cfg.max_episode_steps)
    n_goals = len(gmap.order)
    cursor = deployed_shield(shield) if shield is not None else None
    wrapped = ShieldWrapper(env, cursor, _state_of) if cursor is not None else None
    stepper: Any = wrapped if wrapped is not None else env
    violations = cycles = steps = 0
    for episode in range(cfg.eval_episodes):
        stepper.reset(seed=cfg.seed + EVAL_SEED if episode == 0 else None)
        done = False
        while not done:
            q = cursor.q if (cursor is not None and n_q > 1) else 0
            s = (env.pos * n_goals + env.goal) * n_q + q
            # greedy: all actions ranked by Q; the shield executes the first allowed one
            proposal = agent.ranked(s) if wrapped is not None else agent.greedy(s)
            _, _, terminated, truncated, _ = stepper.step(proposal)
            violations += terminated
            steps += 1
            done = terminated or truncated
        cycles += env.cycles
    return Deployment(cfg.eval_episodes, violations, cycles, steps)


def save_run(out_dir: Path, agent: QLearner, shield: Shield | OnlineShield | None) -> None:
    """The Q table (``qtable.npz``) and the final shield (an online shield: its folder)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    agent.save(out_dir / "qtable.npz")
    if shield is None:
        return
    if hasattr(shield, "log_dicts"):  # OnlineShield: shield.json, counts, log
        shield.save(out_dir)
    else:
        shield.save(out_dir / "shield.json")


def _result(
    cfg: TrainConfig, m: _Metrics, env: GridWorld, shield: Shield | OnlineShield | None,
    deployed: Deployment, seconds: float, setup_seconds: float,
) -> RunResult:  # fmt: skip
    online = cast("OnlineShield", shield) if hasattr(shield, "log_dicts") else None
    log: tuple[dict[str, Any], ...] = tuple(online.log_dicts()) if online is not None else ()
    return RunResult(
        shield=cfg.shield,
        seed=cfg.seed,
        steps=cfg.steps,
        violations=m.violations,
        cycles=m.cycles_before,
        reward=m.reward,
        episodes=len(m.lengths),
        episode_lengths=tuple(m.lengths),
        interventions=m.interventions,
        wall_hits=m.wall_hits_before,
        resyntheses=len(log),
        resynthesis_seconds=online.resynthesis_seconds if online is not None else 0.0,
        resynthesis_log=log,
        trips=dict(sorted(m.trips.items())),
        trips_final=dict(sorted(m.trips_final.items())),
        violations_by_region=dict(sorted(m.violations_by_region.items())),
        curve_steps=tuple(m.curve_steps),
        curve_cycles=tuple(m.curve_cycles),
        curve_violations=tuple(m.curve_violations),
        visits=tuple(m.visits),
        seconds=seconds,
        setup_seconds=setup_seconds,
        eval_episodes=deployed.episodes,
        eval_violations=deployed.violations,
        eval_cycles=deployed.cycles,
        eval_steps=deployed.steps,
    )


def visits_grid(result: RunResult, gmap: GridMap) -> np.ndarray:
    """Visit counts as a (height, width) array for heat maps."""
    return np.asarray(result.visits, dtype=np.int64).reshape(gmap.height, gmap.width)
