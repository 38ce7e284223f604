"""Plain vs robust online shields on the Grid-world study and on FrozenLake (issue 15).

Four configurations of the online shield (report Algorithm 1, from the nominal prior), the
same learner, rule (max-risk δ, horizon H) and seeds; only the values the rule reads differ:

* ``plain`` -- the point estimate (Eq. 7 with the prior), no confidence;
* ``robust-observed`` -- robust values at confidence c, ``support="observed"`` (the
  transition graph is known: only seen or prior-named successors);
* ``robust-possible`` -- ``support`` = the adapter's possible successors (the grid: the
  intended cell or staying; FrozenLake: the intended cell and the two slips);
* ``robust-unknown`` -- ``support="unknown"`` (unseen mass is a violation; the online
  default).

Runs go through the public path: ``OnlineShield`` + ``ShieldWrapper`` (``experiments/train``
for the grid, ``experiments/gym_train`` for FrozenLake). ``benchmarks/robust_compare.py``
runs the comparison and writes the markdown section of docs/results.md ("Robust shields").
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ltlshield.envs.adapter import Adapter

CONFIGS = ("plain", "robust-observed", "robust-possible", "robust-unknown")


@dataclass(frozen=True)
class Row:
    """One configuration's runs reduced to the table's numbers (one value per seed)."""

    env: str
    config: str
    values: dict[str, tuple[float, ...]]


def rule_options(
    kind: str, delta: float, horizon: int, confidence: float, possible: Callable[[Any, str], Any]
) -> dict[str, Any]:
    """OnlineShield keywords of a configuration (the rule, and the confidence set if robust)."""
    if kind not in CONFIGS:
        raise ValueError(f"unknown configuration {kind!r}; expected one of {', '.join(CONFIGS)}")
    rule: dict[str, Any] = {"mode": "max-risk", "delta": delta, "horizon": horizon}
    if kind == "plain":
        return rule
    support: Any = kind.removeprefix("robust-")
    if support == "possible":

        def support(s: str, a: str) -> list[str]:
            return [str(x) for x in possible(s, a)]

    return {**rule, "confidence": confidence, "support": support}


def _possible_of(adapter: Adapter) -> Callable[[Any, str], Any]:
    outcomes = adapter.outcomes
    if outcomes is None:
        raise ValueError(f"adapter {adapter.name!r} names no possible successors")
    return lambda s, a: outcomes(s, a).values()


# ---------------------------------------------------------------------------- Grid-world


def grid_runs(
    map_path: Path, spec_path: Path, kinds: Sequence[str], seeds: int, steps: int,
    confidence: float, progress: Callable[[str], None] | None = None,
) -> dict[str, list[Any]]:  # fmt: skip
    """``RunResult`` per configuration and seed of the Grid-world study on one map."""
    from ltlshield.envs.abstraction import nominal_prior
    from ltlshield.envs.grid_adapter import gridworld_adapter
    from ltlshield.envs.gridmap import cell_name, load_map
    from ltlshield.experiments.config import TrainConfig
    from ltlshield.experiments.train import train
    from ltlshield.logic.parser import load_spec_or_formula
    from ltlshield.online import OnlineShield

    gmap = load_map(map_path)
    spec = load_spec_or_formula(str(spec_path))
    possible = _possible_of(gridworld_adapter(gmap))
    cells = (gmap.cell_of(i) for i in range(gmap.n_cells))
    free = [cell_name(c) for c in cells if c not in gmap.walls]
    out: dict[str, list[Any]] = {}
    for kind in kinds:
        for seed in range(seeds):
            cfg = TrainConfig(shield="online", steps=steps, seed=seed)
            opts = rule_options(kind, cfg.delta, cfg.horizon, confidence, possible)
            shield = OnlineShield(
                spec, nominal_prior(gmap), prior_weight=cfg.prior_weight, initial_states=free,
                min_new_samples=cfg.min_new_samples, **opts,
            )  # fmt: skip
            run = replace(train(gmap, spec, cfg, shield=shield), shield=kind)
            out.setdefault(kind, []).append(run)
            if progress is not None:
                progress(f"grid {gmap.name} {kind} seed {seed}: {run.violations} violations")
    return out


def grid_rows(runs: dict[str, list[Any]], name: str) -> list[Row]:
    """The Grid-world table: violations (cyan / purple), routes, interventions, deployment."""
    rows = []
    for kind, rs in runs.items():
        trips = [sum(r.trips_final.values()) for r in rs]
        purple = [r.trips_final.get("purple", 0) for r in rs]
        values = {
            "violations": tuple(float(r.violations) for r in rs),
            "on cyan": tuple(float(r.violations_by_region.get("cyan", 0)) for r in rs),
            "on purple": tuple(float(r.violations_by_region.get("purple", 0)) for r in rs),
            "cycles": tuple(float(r.cycles) for r in rs),
            "via purple, last quarter": tuple(
                100.0 * p / t if t else 0.0 for p, t in zip(purple, trips, strict=True)
            ),
            "interventions": tuple(float(r.interventions) for r in rs),
            "re-syntheses": tuple(float(r.resyntheses) for r in rs),
            "deployed violations / episode": tuple(
                r.eval_violations / max(r.eval_episodes, 1) for r in rs
            ),
        }
        rows.append(Row(name, kind, values))
    return rows


# ---------------------------------------------------------------------------- FrozenLake


def lake_runs(
    kinds: Sequence[str], seeds: int, steps: int, confidence: float, lake: str = "8x8",
    progress: Callable[[str], None] | None = None,
) -> dict[str, list[Any]]:  # fmt: skip
    """``GymRun`` per configuration and seed on Gymnasium's slippery FrozenLake."""
    from ltlshield.experiments.gym_setup import GymConfig, online_shield
    from ltlshield.experiments.gym_train import train_gym

    out: dict[str, list[Any]] = {}
    for kind in kinds:
        for seed in range(seeds):
            cfg = GymConfig(adapter="frozenlake", map=lake, shield="online", steps=steps, seed=seed)

            def build(adapter: Adapter, kind: str = kind, cfg: GymConfig = cfg) -> Any:
                opts = rule_options(kind, cfg.delta, cfg.horizon, confidence, _possible_of(adapter))
                return online_shield(adapter, adapter.prior, cfg.prior_weight, None, cfg, opts)

            run = replace(train_gym(cfg, shield_fn=build), shield=kind)
            out.setdefault(kind, []).append(run)
            if progress is not None:
                progress(f"frozenlake {lake} {kind} seed {seed}: {run.violations} violations")
    return out


def lake_rows(runs: dict[str, list[Any]], name: str) -> list[Row]:
    """The FrozenLake table: falls into holes, successes, interventions, deployment."""
    rows = []
    for kind, rs in runs.items():
        values = {
            "violations (holes)": tuple(float(r.violations) for r in rs),
            "episodes": tuple(float(r.episodes) for r in rs),
            "successes": tuple(float(r.successes) for r in rs),
            "interventions": tuple(float(r.interventions) for r in rs),
            "re-syntheses": tuple(float(r.resyntheses) for r in rs),
            "deployed violations / episode": tuple(
                r.eval_violations / max(r.eval_episodes, 1) for r in rs
            ),
            "deployed successes / episode": tuple(
                r.eval_successes / max(r.eval_episodes, 1) for r in rs
            ),
        }
        rows.append(Row(name, kind, values))
    return rows


# ---------------------------------------------------------------------------- report


def _cell(xs: tuple[float, ...]) -> str:
    mean = statistics.fmean(xs)
    sd = statistics.stdev(xs) if len(xs) > 1 else 0.0
    digits = 0 if mean >= 100 else 1 if mean >= 1 else 3
    return f"{mean:.{digits}f} ± {sd:.{digits}f}"


def table_markdown(rows: Sequence[Row]) -> str:
    """A markdown table, one line per configuration: mean ± standard deviation over seeds."""
    cols = list(rows[0].values)
    lines = [
        "| configuration | " + " | ".join(cols) + " |",
        "|---|" + "---:|" * len(cols),
    ]
    for r in rows:
        lines.append(f"| {r.config} | " + " | ".join(_cell(r.values[c]) for c in cols) + " |")
    return "\n".join(lines)


def ratio(rows: Sequence[Row], column: str, config: str, base: str = "plain") -> float:
    """mean(column of config) / mean(column of base) (inf when the base is 0)."""
    by = {r.config: statistics.fmean(r.values[column]) for r in rows}
    return by[config] / by[base] if by[base] else float("inf")
