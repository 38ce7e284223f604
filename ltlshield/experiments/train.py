"""One training run: Q-learning in the Grid-world, with no shield, an offline shield (nominal
model), the online shield (Algorithm 1) or an oracle shield (true probabilities).

The loop calls ``GridWorld.advance`` (no observation arrays) and the shield's dictionary
lookups, so a step costs a few microseconds; the metrics are gathered on the way.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ltlshield.agents.qlearning import QLearner, QParams
from ltlshield.envs.abstraction import ACTIONS, map_mdp, nominal_prior
from ltlshield.envs.gridmap import GridMap, cell_name
from ltlshield.envs.gridworld import GridWorld
from ltlshield.experiments.config import TrainConfig

PROGRESS_EVERY = 5000
FINAL_SHARE = 4  # trips_final: the last 1/FINAL_SHARE of the training steps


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

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @property
    def us_per_step(self) -> float:
        return 1e6 * self.seconds / self.steps


def build_shield(kind: str, gmap: GridMap, spec: Any, cfg: TrainConfig) -> Any:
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


def train(
    gmap: GridMap,
    spec: Any,
    cfg: TrainConfig,
    *,
    progress: Callable[[int], None] | None = None,
    out_dir: Path | None = None,
) -> RunResult:
    """Train one configuration; with ``out_dir`` save the Q table (and the final shield)."""
    setup = time.perf_counter()
    env = GridWorld(gmap, max_steps=cfg.max_episode_steps)
    env.reset(seed=cfg.seed)
    shield = build_shield(cfg.shield, gmap, spec, cfg)
    online = cfg.shield == "online"
    monitor = shield
    if cfg.observe_q and shield is None:
        monitor = build_shield("offline", gmap, spec, cfg)  # used only to track q
    n_q = monitor.automaton.n_states if (cfg.observe_q and monitor is not None) else 1
    n_goals = len(gmap.order)
    params = QParams(cfg.alpha, cfg.gamma, cfg.epsilon, cfg.initial_q)
    agent = QLearner(gmap.n_cells * n_goals * n_q, len(ACTIONS), params, seed=cfg.seed + 7919)
    setup_seconds = time.perf_counter() - setup

    names = env.state_names()
    action_index = {a: i for i, a in enumerate(ACTIONS)}
    bomb_route = _route_of_bombs(gmap)
    trip_goal = gmap.order.index(cfg.trip_to) if cfg.trip_to in gmap.order else -1
    trip_ok = trip_goal > 0 and gmap.order[trip_goal - 1] == cfg.trip_from
    trips: dict[str, int] = {}
    trips_final: dict[str, int] = {}
    final_from = cfg.steps - cfg.steps // FINAL_SHARE  # the learned policy's routes
    violations_by_region: dict[str, int] = {}
    visits = [0] * gmap.n_cells
    lengths: list[int] = []
    every = max(1, cfg.steps // cfg.curve_points)
    curve_steps: list[int] = []
    curve_cycles: list[int] = []
    curve_violations: list[int] = []
    violations = interventions = 0
    reward_total = 0.0
    last_bomb: str | None = None

    def start_episode() -> None:
        env.restart()
        if monitor is not None:
            monitor.reset(names[env.pos])

    start_episode()
    pos = env.pos
    q = monitor.q if (monitor is not None and n_q > 1) else 0
    s = (pos * n_goals + env.goal) * n_q + q
    penalty = cfg.shield_penalty
    began = time.perf_counter()
    for t in range(1, cfg.steps + 1):
        cands = agent.candidates(s)
        rejected: list[int] = []
        if shield is None:
            a = cands[0]
        else:
            a = action_index[shield.choose([ACTIONS[c] for c in cands])]
            if a != cands[0]:
                interventions += 1
                # proposals the shield replaced must learn too, or their (optimistic) values
                # would be proposed forever (Alshiekh et al. 2018, section 6)
                rejected = cands[: cands.index(a)] if a in cands else cands
        goal_before = env.goal
        pos2, reward, terminated, truncated = env.advance(a)
        visits[pos2] += 1
        reward_total += reward
        if monitor is not None:
            name2 = names[pos2]
            if online and not env.last_wall_hit:
                monitor.record(names[pos], ACTIONS[a], name2)
            monitor.step(ACTIONS[a], name2)
        if trip_ok:
            if env.goal == trip_goal:
                if goal_before != trip_goal:
                    last_bomb = None
                route = bomb_route[pos2]
                if route is not None:
                    last_bomb = route
            elif goal_before == trip_goal:  # just reached trip_to
                key = last_bomb or "none"
                trips[key] = trips.get(key, 0) + 1
                if t > final_from:
                    trips_final[key] = trips_final.get(key, 0) + 1
        q2 = monitor.q if (monitor is not None and n_q > 1) else 0
        s2 = (pos2 * n_goals + env.goal) * n_q + q2
        agent.update(s, a, reward, s2, terminated)
        for c in rejected:
            if penalty is None:  # in the shielded world, proposing c led to this transition
                agent.update(s, c, reward, s2, terminated)
            else:
                agent.update(s, c, penalty, s, True)
        if terminated:
            violations += 1
            key = bomb_route[pos2] or "other"
            violations_by_region[key] = violations_by_region.get(key, 0) + 1
        if terminated or truncated:
            lengths.append(env.t)
            start_episode()
            pos2 = env.pos
            q2 = monitor.q if (monitor is not None and n_q > 1) else 0
            s2 = (pos2 * n_goals + env.goal) * n_q + q2
        pos, s = pos2, s2
        if t % every == 0 or t == cfg.steps:
            curve_steps.append(t)
            curve_cycles.append(env.cycles)
            curve_violations.append(violations)
        if progress is not None and t % PROGRESS_EVERY == 0:
            progress(PROGRESS_EVERY)
    seconds = time.perf_counter() - began
    if progress is not None and cfg.steps % PROGRESS_EVERY:
        progress(cfg.steps % PROGRESS_EVERY)
    if env.t:
        lengths.append(env.t)  # the unfinished last episode

    log: tuple[dict[str, Any], ...] = ()
    resyn_seconds = 0.0
    if online:
        log = tuple(shield.log_dicts())
        resyn_seconds = shield.resynthesis_seconds
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        agent.save(out_dir / "qtable.npz")
        if online:
            shield.save(out_dir)
        elif shield is not None:
            shield.save(out_dir / "shield.json")
    return RunResult(
        shield=cfg.shield,
        seed=cfg.seed,
        steps=cfg.steps,
        violations=violations,
        cycles=env.cycles,
        reward=reward_total,
        episodes=len(lengths),
        episode_lengths=tuple(lengths),
        interventions=interventions,
        wall_hits=env.wall_hits,
        resyntheses=len(log),
        resynthesis_seconds=resyn_seconds,
        resynthesis_log=log,
        trips=dict(sorted(trips.items())),
        trips_final=dict(sorted(trips_final.items())),
        violations_by_region=dict(sorted(violations_by_region.items())),
        curve_steps=tuple(curve_steps),
        curve_cycles=tuple(curve_cycles),
        curve_violations=tuple(curve_violations),
        visits=tuple(visits),
        seconds=seconds,
        setup_seconds=setup_seconds,
    )


def visits_grid(result: RunResult, gmap: GridMap) -> np.ndarray:
    """Visit counts as a (height, width) array for heat maps."""
    return np.asarray(result.visits, dtype=np.int64).reshape(gmap.height, gmap.width)
