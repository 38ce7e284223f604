"""Mean cost of a Grid-world training step with the online shield, re-syntheses included.

Runs Q-learning with ``OnlineShield`` (report Algorithm 1) on the Fig. 2 map and prints the
mean wall time per step (goal: < 50 µs), the number of re-syntheses and their total time,
next to the same run without a shield and with the offline shield for comparison.

    python benchmarks/bench_online.py [--steps 300000] [--seeds 3]
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from ltlshield.envs.gridmap import load_map
from ltlshield.experiments.config import TrainConfig
from ltlshield.experiments.train import train
from ltlshield.logic.parser import load_spec_or_formula

ROOT = Path(__file__).resolve().parents[1]
GOAL_US = 50.0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--map", type=Path, default=ROOT / "specs" / "gridworld-fig2.map")
    args = ap.parse_args()
    gmap = load_map(args.map)
    spec = load_spec_or_formula(str(ROOT / "specs" / "gridworld.ltl"))
    print(f"map {args.map.name}, {args.steps:,} training steps per run, {args.seeds} seeds")
    for kind in ("none", "offline", "online"):
        per_step, counts, totals = [], [], []
        for seed in range(args.seeds):
            r = train(gmap, spec, TrainConfig(shield=kind, steps=args.steps, seed=seed))
            per_step.append(r.us_per_step)
            counts.append(r.resyntheses)
            totals.append(r.resynthesis_seconds)
        line = f"{kind:8s} {statistics.fmean(per_step):6.1f} µs/step (runs: "
        line += ", ".join(f"{x:.1f}" for x in per_step) + ")"
        if kind == "online":
            n, t = sum(counts), sum(totals)
            line += (
                f"; {n} re-syntheses in {t:.2f} s ({1e3 * t / max(n, 1):.1f} ms each, "
                f"{1e6 * t / (args.steps * args.seeds):.1f} µs/step of the mean)"
            )
            verdict = "meets" if statistics.fmean(per_step) < GOAL_US else "MISSES"
            line += f"\n         {verdict} the goal of {GOAL_US:.0f} µs per step"
        print(line)


if __name__ == "__main__":
    main()
