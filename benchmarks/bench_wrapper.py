"""The ``ShieldWrapper``'s own cost per step (issue 9: under 5 µs); not a timed test.

    python benchmarks/bench_wrapper.py [--steps N] [--json out.json]

One run, three loops over the same recorded trajectory of a shielded random agent on a cheap
deterministic env (a ring of cells with two pits; ``G !pit``, max-risk shield):

1. the bare env: ``env.step(executed action)``;
2. the shield alone: ``shield.choose([proposal])`` + ``shield.step(action, next state)``;
3. the wrapped env: ``ShieldWrapper(env, shield, state_fn).step(proposal)``.

The wrapper's overhead is (3) - (1) - (2), medians over batches of 1000 steps, all measured in
the same process so that the ratios hold on a loaded machine. Also reported for the vector
wrapper (per sub-env step, 8 sub-envs, ``SyncVectorEnv``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np

from ltlshield.gym import ShieldVectorWrapper, ShieldWrapper
from ltlshield.mdp.estimate import mdp_from_transitions
from ltlshield.shield.synthesis import synthesize

CELLS = 50
PITS = {10, 30}
ACTIONS = ("left", "right", "stay")


class Ring(gym.Env[np.int64, np.int64]):
    """A ring of ``CELLS`` cells; actions left/right/stay, deterministic, nothing terminates."""

    def __init__(self) -> None:
        self.action_space = gym.spaces.Discrete(3)
        self.observation_space = gym.spaces.Discrete(CELLS)
        self.pos = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.pos = 0
        return 0, {}

    def step(self, action: Any):  # an int or np.int64
        self.pos = (self.pos + (-1, 1, 0)[int(action)]) % CELLS
        return self.pos, 0.0, False, False, {}


def ring_shield():
    states = [str(i) for i in range(CELLS)]
    trans = [
        (str(i), a, str((i + d) % CELLS), 1.0)
        for i in range(CELLS)
        for a, d in zip(ACTIONS, (-1, 1, 0), strict=True)
    ]
    labels = {str(i): ["pit"] for i in PITS}
    mdp = mdp_from_transitions(states, ACTIONS, "0", labels, trans)
    return synthesize("G !pit", mdp, mode="max-risk", delta=0.1, horizon=3)


def state_fn(obs: Any, info: dict[str, Any]) -> str:
    return str(obs)


def _median(per_batch: list[float]) -> float:
    return statistics.median(per_batch)


def run(steps: int, batch: int = 1000) -> dict[str, float]:
    shield = ring_shield()
    rng = np.random.default_rng(0)
    proposals = rng.integers(0, 3, steps).tolist()
    wrapped = ShieldWrapper(Ring(), shield, state_fn)
    wrapped.reset(seed=0)
    executed: list[int] = []
    reached: list[str] = []
    for p in proposals:  # record the trajectory
        obs, *_, info = wrapped.step(p)
        executed.append(info["shield"]["executed"])
        reached.append(str(obs))
    bare, alone, wrap = [], [], []
    names = [(a,) for a in ACTIONS]
    env = Ring()
    env_step, choose, sh_step, w_step = env.step, shield.choose, shield.step, wrapped.step
    for start in range(0, steps, batch):
        idx = range(start, min(start + batch, steps))
        env.reset()
        env.pos = 0 if start == 0 else int(reached[start - 1])
        t0 = time.perf_counter_ns()
        for k in idx:
            env_step(executed[k])
        bare.append((time.perf_counter_ns() - t0) / len(idx) / 1e3)
        shield.reset("0" if start == 0 else reached[start - 1])
        t0 = time.perf_counter_ns()
        for k in idx:
            sh_step(choose(names[proposals[k]]), reached[k])
        alone.append((time.perf_counter_ns() - t0) / len(idx) / 1e3)
        wrapped.unwrapped.pos = 0 if start == 0 else int(reached[start - 1])  # type: ignore[attr-defined]
        wrapped.shield.reset("0" if start == 0 else reached[start - 1])
        t0 = time.perf_counter_ns()
        for k in idx:
            w_step(proposals[k])
        wrap.append((time.perf_counter_ns() - t0) / len(idx) / 1e3)
    out = {
        "steps": steps,
        "bare_env_us": _median(bare),
        "shield_us": _median(alone),
        "wrapped_us": _median(wrap),
    }
    out["wrapper_overhead_us"] = out["wrapped_us"] - out["bare_env_us"] - out["shield_us"]
    out.update(vector(steps // 8))
    return out


def _no_vector(steps: int, n: int = 8) -> dict[str, float]:
    """A baseline without ``ShieldVectorWrapper``: nothing to measure."""
    return {}


def vector(steps: int, n: int = 8) -> dict[str, float]:
    """Per sub-env step of ``ShieldVectorWrapper`` minus the bare ``SyncVectorEnv``'s."""
    shield = ring_shield()
    rng = np.random.default_rng(1)
    acts = rng.integers(0, 3, (steps, n))
    bare = gym.vector.SyncVectorEnv([Ring for _ in range(n)])
    wrapped = ShieldVectorWrapper(
        gym.vector.SyncVectorEnv([Ring for _ in range(n)]), shield, state_fn
    )
    bare.reset(seed=0)
    wrapped.reset(seed=0)
    t0 = time.perf_counter_ns()
    for a in acts:
        bare.step(a)
    t_bare = (time.perf_counter_ns() - t0) / (steps * n) / 1e3
    t0 = time.perf_counter_ns()
    for a in acts:
        wrapped.step(a)
    t_wrap = (time.perf_counter_ns() - t0) / (steps * n) / 1e3
    return {"vector_bare_us": t_bare, "vector_wrapped_us": t_wrap,
            "vector_overhead_us": t_wrap - t_bare}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=200_000)
    parser.add_argument("--json", default=None)
    parser.add_argument(
        "--baseline",
        default=None,
        help="a gym.py of another version (e.g. `git show ee57ec7:ltlshield/gym.py > old.py`) "
        "whose ShieldWrapper (and ShieldVectorWrapper, if it has one) is measured in the same "
        "run",
    )
    args = parser.parse_args()
    result = run(args.steps)
    if args.baseline:
        global ShieldWrapper, vector
        import importlib.util

        spec = importlib.util.spec_from_file_location("baseline_gym", args.baseline)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        global ShieldVectorWrapper
        ShieldWrapper = module.ShieldWrapper  # type: ignore[misc]
        if hasattr(module, "ShieldVectorWrapper"):  # the vector wrapper came later
            ShieldVectorWrapper = module.ShieldVectorWrapper  # type: ignore[misc]
        else:
            vector = _no_vector
        base = run(args.steps)
        result["baseline_wrapper_overhead_us"] = base["wrapper_overhead_us"]
        if "vector_overhead_us" in base:
            result["baseline_vector_overhead_us"] = base["vector_overhead_us"]
    for key, value in result.items():
        print(f"{key:>22}: {value:.3f}" if isinstance(value, float) else f"{key:>22}: {value}")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(result, handle, indent=1)


if __name__ == "__main__":
    main()
