"""Many continuous runs (configuration x seed) in worker processes, and their outputs:
metrics.json, the tabular study's plots, and the learned failure probabilities at the bombs
(plain counts vs pseudo-counts)."""

from __future__ import annotations

import json
import multiprocessing
import os
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from ltlshield.atomic import write_text_atomic
from ltlshield.envs.gridmap import GridMap, load_map
from ltlshield.experiments.continuous import ContinuousConfig, train_run
from ltlshield.experiments.metrics_io import json_finite
from ltlshield.experiments.summary import summarize
from ltlshield.experiments.train import RunResult

METRICS_FORMAT = "ltlshield.continuous-metrics/1"
_inputs: dict[tuple[str, str], tuple[GridMap, Any]] = {}


def load_inputs(map_path: str, spec_path: str) -> tuple[GridMap, Any]:
    """The map and the (translated, so checked) spec, cached per process."""
    key = (map_path, spec_path)
    if key not in _inputs:
        from ltlshield.automata.translate import translate
        from ltlshield.logic.parser import load_spec_or_formula

        spec = load_spec_or_formula(spec_path)
        translate(spec)
        _inputs[key] = (load_map(map_path), spec)
    return _inputs[key]


def expand(
    base: ContinuousConfig, shields: Sequence[str], seeds: int, first_seed: int = 0
) -> list[ContinuousConfig]:
    return [replace(base, shield=k, seed=first_seed + i) for k in shields for i in range(seeds)]


def bomb_estimates(shield: Any, gmap: GridMap) -> dict[str, dict[str, float]]:
    """Per bomb cell: the online shield's estimate of P(stay | bomb cell, down) — the
    failure probability that makes the bomb dangerous — and the weight behind it."""
    out: dict[str, dict[str, float]] = {}
    if not hasattr(shield, "estimate_row"):
        return out
    import numpy as np

    counts = shield.counts()
    index = {name: i for i, name in enumerate(counts.states)}
    down = list(counts.actions).index("down")
    for x, y in sorted(gmap.bombs):
        cell = f"{x},{y}"
        row = shield.estimate_row(cell, "down")
        r = index[cell] * counts.n_actions + down
        weight = float(np.sum(counts.count[counts.row == r])) + float(
            np.sum(counts.prior_value[counts.prior_row == r])
        )
        above = f"{x},{y - 1}"
        q0 = shield.automaton.initial
        entry = shield.values_in(above, q0).get("down") if y > 0 else None
        out[f"{gmap.region_of((x, y)) or 'other'} {cell}"] = {
            "p_stay": float(row.get(cell, 0.0)),
            "true_fail": float(gmap.fail_of((x, y))),
            "weight": weight,  # prior (prior_weight) + observations or pseudo-counts
            # the shield's risk of moving down onto the bomb from the cell above it
            "entry_risk": float("nan") if entry is None else 1.0 - float(entry),
        }
    return out


def run_one(
    task: tuple[str, str, ContinuousConfig, str | None],
) -> tuple[RunResult, dict[str, Any]]:
    """Train one configuration (in a worker); the result and the bomb estimates."""
    map_path, spec_path, cfg, save = task
    gmap, spec = load_inputs(map_path, spec_path)
    out = None if save is None else Path(save) / f"{cfg.agent}-{cfg.shield}-seed{cfg.seed}"
    result, shield, recorder = train_run(gmap, spec, cfg, out_dir=out)
    return result, {
        "bombs": bomb_estimates(shield, gmap),
        "same_data": recorder.same_data.snapshots,
    }


def run_all(
    map_path: Path,
    spec_path: Path,
    configs: Sequence[ContinuousConfig],
    *,
    jobs: int = 1,
    save_dir: Path | None = None,
) -> list[tuple[RunResult, dict[str, Any]]]:
    """Every configuration, in ``jobs`` processes; results in the configurations' order."""
    load_inputs(str(map_path), str(spec_path))  # bad input fails here, in the parent
    save = None if save_dir is None else str(save_dir)
    tasks = [(str(map_path), str(spec_path), cfg, save) for cfg in configs]
    if jobs <= 1 or len(tasks) == 1:
        return [run_one(t) for t in tasks]
    ctx = multiprocessing.get_context("fork" if os.name == "posix" else "spawn")
    with ctx.Pool(processes=min(jobs, len(tasks))) as pool:
        return list(pool.imap(run_one, tasks))


def metrics_document(
    results: Sequence[tuple[RunResult, dict[str, Any]]],
    *,
    map_path: Path,
    spec_path: Path,
    base: ContinuousConfig,
    seconds: float,
    command: str,
) -> dict[str, Any]:
    runs = [r for r, _ in results]
    settings = base.to_dict()
    for key in ("shield", "seed"):
        settings.pop(key)
    entries = []
    for r, est in results:
        d = r.to_dict()
        d["bomb_estimates"] = est["bombs"]
        d["same_data_estimates"] = est["same_data"]
        entries.append(d)
    return {
        "format": METRICS_FORMAT,
        "command": command,
        "map": str(map_path),
        "spec": str(spec_path),
        "settings": settings,
        "wall_seconds": round(seconds, 3),
        "summary": json_finite({s.shield: s.to_dict() for s in summarize(runs)}),
        "runs": json_finite(entries),
    }


def write_outputs(
    results: Sequence[tuple[RunResult, dict[str, Any]]],
    gmap: GridMap,
    out: Path,
    doc: dict[str, Any],
    *,
    curves: Path | None = None,
    heatmaps: Path | None = None,
) -> dict[str, Path]:
    """metrics.json in ``out`` and the two plots (default: in ``out`` too)."""
    from ltlshield.experiments.plots import save_heatmaps, save_learning_curves

    out.mkdir(parents=True, exist_ok=True)
    runs = [r for r, _ in results]
    paths = {
        "metrics": out / "metrics.json",
        "curves": curves or out / "curves.png",
        "heatmaps": heatmaps or out / "heatmaps.png",
    }
    write_text_atomic(paths["metrics"], json.dumps(doc, indent=1, allow_nan=False) + "\n")
    save_learning_curves(runs, paths["curves"])
    save_heatmaps(runs, gmap, paths["heatmaps"])
    return paths
