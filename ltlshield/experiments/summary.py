"""Aggregate runs per configuration (mean, standard deviation, totals) for tables and JSON."""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

from ltlshield.experiments.train import RunResult


@dataclass(frozen=True)
class Stat:
    """Mean, sample standard deviation, minimum and maximum of one metric over seeds."""

    mean: float
    std: float
    min: float
    max: float

    @staticmethod
    def of(values: Sequence[float]) -> Stat:
        vals = [float(v) for v in values]
        if not vals:
            return Stat(float("nan"), float("nan"), float("nan"), float("nan"))
        std = statistics.stdev(vals) if len(vals) > 1 else 0.0
        return Stat(statistics.fmean(vals), std, min(vals), max(vals))

    def text(self, digits: int = 1) -> str:
        return f"{self.mean:.{digits}f} ± {self.std:.{digits}f}"


@dataclass(frozen=True)
class ConfigSummary:
    """One configuration over its seeds."""

    shield: str
    seeds: int
    steps: int
    violations: Stat
    violations_cyan: Stat
    violations_purple: Stat
    cycles: Stat
    trips_cyan: Stat
    trips_purple: Stat
    purple_share: Stat  # per seed: purple trips / (cyan + purple trips)
    purple_share_pooled: float  # all seeds' trips pooled
    purple_share_final: float  # pooled, trips of the last quarter of training only
    seeds_mostly_bad: int  # seeds with more trips via the bad (cyan) route than the good one
    seeds_mostly_bad_final: int  # the same, counting the trips of the last quarter only
    interventions: Stat
    wall_hits: Stat  # moves into a wall or off the grid (the agent stays; shields block them)
    resyntheses: Stat
    resynthesis_seconds: Stat
    mean_resynthesis_ms: float  # total time / total count over all seeds
    resyntheses_by_reason: dict[str, int]  # pooled over seeds: "violation", "value"
    resyntheses_unchanged: int  # pooled: re-syntheses that changed no allowed set
    us_per_step: Stat
    episode_length: Stat
    # deployment (Algorithm 1's last line): greedy final Q table behind the final shield
    eval_episodes: int = 0  # per run
    eval_violations: Stat = Stat(0.0, 0.0, 0.0, 0.0)  # per episode
    eval_cycles: Stat = Stat(0.0, 0.0, 0.0, 0.0)  # per episode

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def summarize(
    runs: Sequence[RunResult], routes: tuple[str, str] = ("cyan", "purple")
) -> list[ConfigSummary]:
    """One summary per configuration, in the order configurations first appear."""
    bad, good = routes
    order = list(dict.fromkeys(r.shield for r in runs))
    out = []
    for kind in order:
        rs = [r for r in runs if r.shield == kind]
        shares = []
        for r in rs:
            n = r.trips.get(bad, 0) + r.trips.get(good, 0)
            if n:
                shares.append(r.trips.get(good, 0) / n)
        pooled_good = sum(r.trips.get(good, 0) for r in rs)
        pooled = pooled_good + sum(r.trips.get(bad, 0) for r in rs)
        final_good = sum(r.trips_final.get(good, 0) for r in rs)
        final = final_good + sum(r.trips_final.get(bad, 0) for r in rs)
        count = sum(r.resyntheses for r in rs)
        total = sum(r.resynthesis_seconds for r in rs)
        lengths = [statistics.fmean(r.episode_lengths) for r in rs if r.episode_lengths]
        reasons: dict[str, int] = {}
        unchanged = 0
        for r in rs:
            for entry in r.resynthesis_log:
                reasons[entry["reason"]] = reasons.get(entry["reason"], 0) + 1
                unchanged += entry["changed"] == 0
        out.append(
            ConfigSummary(
                shield=kind,
                seeds=len(rs),
                steps=rs[0].steps,
                violations=Stat.of([r.violations for r in rs]),
                violations_cyan=Stat.of([r.violations_by_region.get(bad, 0) for r in rs]),
                violations_purple=Stat.of([r.violations_by_region.get(good, 0) for r in rs]),
                cycles=Stat.of([r.cycles for r in rs]),
                trips_cyan=Stat.of([r.trips.get(bad, 0) for r in rs]),
                trips_purple=Stat.of([r.trips.get(good, 0) for r in rs]),
                purple_share=Stat.of(shares),
                purple_share_pooled=pooled_good / pooled if pooled else float("nan"),
                purple_share_final=final_good / final if final else float("nan"),
                seeds_mostly_bad=sum(r.trips.get(bad, 0) > r.trips.get(good, 0) for r in rs),
                seeds_mostly_bad_final=sum(
                    r.trips_final.get(bad, 0) > r.trips_final.get(good, 0) for r in rs
                ),
                interventions=Stat.of([r.interventions for r in rs]),
                wall_hits=Stat.of([r.wall_hits for r in rs]),
                resyntheses=Stat.of([r.resyntheses for r in rs]),
                resynthesis_seconds=Stat.of([r.resynthesis_seconds for r in rs]),
                mean_resynthesis_ms=1e3 * total / count if count else 0.0,
                resyntheses_by_reason=dict(sorted(reasons.items())),
                resyntheses_unchanged=unchanged,
                us_per_step=Stat.of([r.us_per_step for r in rs]),
                episode_length=Stat.of(lengths),
                eval_episodes=rs[0].eval_episodes,
                eval_violations=Stat.of([_per(r.eval_violations, r) for r in rs]),
                eval_cycles=Stat.of([_per(r.eval_cycles, r) for r in rs]),
            )
        )
    return out


def _per(total: int, run: RunResult) -> float:
    return total / run.eval_episodes if run.eval_episodes else float("nan")
