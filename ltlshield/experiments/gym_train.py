"""One training run of ``ltlshield gym compare``: tabular Q-learning over an adapter's
abstract states, through ``ShieldWrapper``, then the greedy deployment (Algorithm 1's last
line).

The learner's state is the adapter's abstract state (``state_fn``), indexed as states are
met, so it grows with the shield's product (MiniGrid layouts found online). A violation is a
step into a state with one of the adapter's ``unsafe`` labels (a hole, lava); a success is an
episode that ends with a positive reward (the goal).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ltlshield.agents.qlearning import QLearner, QParams
from ltlshield.envs.adapter import Adapter
from ltlshield.experiments.gym_setup import GymConfig, build_shield, make_env
from ltlshield.experiments.train import deployed_shield, save_run
from ltlshield.gym import ShieldWrapper

if TYPE_CHECKING:  # the shield stack is imported on first use
    from ltlshield.shield.online import OnlineShield
    from ltlshield.shield.runtime import Shield

__all__ = ["GymRun", "train_gym"]

EVAL_SEED = 100_003
PROGRESS_EVERY = 5000


@dataclass(frozen=True)
class GymRun:
    """Everything measured in one run (``to_dict`` is the metrics.json entry)."""

    adapter: str
    map: str
    shield: str
    seed: int
    steps: int
    violations: int
    episodes: int
    successes: int
    interventions: int
    resyntheses: int
    resynthesis_seconds: float
    states_found: int
    curve_steps: tuple[int, ...]
    curve_violations: tuple[int, ...]
    curve_successes: tuple[int, ...]
    eval_episodes: int
    eval_violations: int
    eval_successes: int
    eval_steps: int
    seconds: float
    pooled_observations: int = 0

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, obj: dict[str, Any]) -> GymRun:
        """A run back from its metrics.json entry (curves as tuples)."""
        fields: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in obj.items()}
        return cls(**fields)

    @property
    def success_rate(self) -> float:
        return self.successes / self.episodes if self.episodes else 0.0


class _Index:
    """Abstract state -> learner row, grown as states are met."""

    def __init__(self, agent: QLearner) -> None:
        self.agent = agent
        self.rows: dict[Any, int] = {}

    def __call__(self, state: Any) -> int:
        row = self.rows.get(state)
        if row is None:
            row = self.rows[state] = len(self.rows)
            if row >= self.agent.n_states:
                self.agent.grow(2 * self.agent.n_states)
        return row


class _Tally:
    """Training counters and curves."""

    def __init__(self, cfg: GymConfig) -> None:
        self.every = max(1, cfg.steps // cfg.curve_points)
        self.violations = self.episodes = self.successes = self.interventions = 0
        self.curve_steps: list[int] = []
        self.curve_violations: list[int] = []
        self.curve_successes: list[int] = []

    def point(self, t: int, last: int) -> None:
        if t % self.every == 0 or t == last:
            self.curve_steps.append(t)
            self.curve_violations.append(self.violations)
            self.curve_successes.append(self.successes)


def train_gym(
    cfg: GymConfig,
    *,
    progress: Callable[[int], None] | None = None,
    out_dir: Path | None = None,
    shield_fn: Callable[[Adapter], Any] | None = None,
) -> GymRun:
    """Train one configuration; evaluate greedily; with ``out_dir`` save Q table and shield.
    ``shield_fn(adapter)`` (optional) builds the shield instead of ``cfg.shield`` (e.g. a
    robust one, ``experiments/robust_compare.py``)."""
    adapter, env = make_env(cfg)
    shield = build_shield(adapter, cfg) if shield_fn is None else shield_fn(adapter)
    params = QParams(cfg.alpha, cfg.gamma, cfg.epsilon, cfg.initial_q)
    n_actions = int(env.action_space.n)
    agent = QLearner(64, n_actions, params, seed=cfg.seed + 7919)
    index = _Index(agent)
    stepper = (
        ShieldWrapper(env, shield, adapter.state_fn, actions=adapter.actions) if shield else env
    )
    began = time.perf_counter()
    tally = _loop(cfg, adapter, stepper, agent, index, progress)
    seconds = time.perf_counter() - began
    ev = evaluate(cfg, adapter, agent, index, shield)
    if out_dir is not None:
        save_run(out_dir, agent, shield)
    log = getattr(shield, "log", ())
    store = getattr(shield, "store", None)
    return GymRun(
        adapter=cfg.adapter, map=cfg.map, shield=cfg.shield, seed=cfg.seed, steps=cfg.steps,
        violations=tally.violations, episodes=tally.episodes, successes=tally.successes,
        interventions=tally.interventions, resyntheses=len(log),
        resynthesis_seconds=float(sum(e.seconds for e in log)), states_found=len(index.rows),
        curve_steps=tuple(tally.curve_steps), curve_violations=tuple(tally.curve_violations),
        curve_successes=tuple(tally.curve_successes), eval_episodes=ev[0],
        eval_violations=ev[1], eval_successes=ev[2], eval_steps=ev[3], seconds=seconds,
        pooled_observations=int(getattr(store, "pooled", 0)),
    )  # fmt: skip


def _loop(
    cfg: GymConfig, adapter: Adapter, stepper: Any, agent: QLearner, index: _Index,
    progress: Callable[[int], None] | None,
) -> _Tally:  # fmt: skip
    """Propose top-3, step through the wrapper, learn (rejected proposals too), count."""
    tally = _Tally(cfg)
    unsafe: dict[Any, bool] = {}
    state_fn = adapter.state_fn
    shielded = isinstance(stepper, ShieldWrapper)
    obs, info = stepper.reset(seed=cfg.seed)
    s = index(state_fn(obs, info))
    for t in range(1, cfg.steps + 1):
        cands = agent.candidates(s)
        obs, reward, terminated, truncated, info = stepper.step(cands if shielded else cands[0])
        a = info["shield"]["executed"] if shielded else cands[0]
        state = state_fn(obs, info)
        s2 = index(state)
        reward = float(reward)
        agent.update(s, a, reward, s2, terminated)
        if a != cands[0]:
            tally.interventions += 1
            for c in cands[: cands.index(a)] if a in cands else cands:
                agent.update(s, c, reward, s2, terminated)
        bad = unsafe.get(state)
        if bad is None:
            bad = unsafe[state] = adapter.is_unsafe(state)
        tally.violations += bad
        if terminated or truncated:
            tally.episodes += 1
            tally.successes += terminated and reward > 0
            obs, info = stepper.reset()
            s2 = index(state_fn(obs, info))
        tally.point(t, cfg.steps)
        s = s2
        if progress is not None and t % PROGRESS_EVERY == 0:
            progress(PROGRESS_EVERY)
    if progress is not None and cfg.steps % PROGRESS_EVERY:
        progress(cfg.steps % PROGRESS_EVERY)
    return tally


def evaluate(
    cfg: GymConfig,
    adapter: Adapter,
    agent: QLearner,
    index: _Index,
    shield: Shield | OnlineShield | None,
) -> tuple[int, int, int, int]:
    """(episodes, violations, successes, steps) of the greedy policy behind the final shield
    (no more learning), on a fresh env seeded apart from training."""
    _, env = make_env(cfg)
    cursor = deployed_shield(shield) if shield is not None else None
    stepper: Any = env
    if cursor is not None:
        stepper = ShieldWrapper(env, cursor, adapter.state_fn, actions=adapter.actions)
    violations = successes = steps = 0
    for episode in range(cfg.eval_episodes):
        obs, info = stepper.reset(seed=cfg.seed + EVAL_SEED + episode)
        done = False
        while not done:
            s = index(adapter.state_fn(obs, info))
            # greedy: all actions ranked by Q; a shield executes the first allowed one
            proposal = agent.ranked(s) if cursor is not None else agent.greedy(s)
            obs, reward, terminated, truncated, info = stepper.step(proposal)
            steps += 1
            violations += adapter.is_unsafe(adapter.state_fn(obs, info))
            successes += terminated and float(reward) > 0
            done = terminated or truncated
    return cfg.eval_episodes, violations, successes, steps
