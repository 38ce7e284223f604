"""Run many (configuration, seed) trainings, in parallel worker processes, and write
``metrics.json`` and the plots. Results do not depend on the number of workers: each run
seeds its own environment and learner."""

from __future__ import annotations

import multiprocessing
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

from ltlshield.envs.gridmap import GridMap, load_map
from ltlshield.experiments.config import TrainConfig
from ltlshield.experiments.metrics_io import json_finite, write_metrics
from ltlshield.experiments.summary import summarize
from ltlshield.experiments.train import RunResult, train

METRICS_FORMAT = "ltlshield.gridworld-metrics/1"

_worker_inputs: dict[tuple[str, str], tuple[GridMap, Any]] = {}  # per process


def _load_inputs(map_path: str, spec_path: str) -> tuple[GridMap, Any]:
    key = (map_path, spec_path)
    if key not in _worker_inputs:
        from ltlshield.automata.translate import translate
        from ltlshield.logic.parser import load_spec_or_formula

        spec = load_spec_or_formula(spec_path)
        translate(spec)  # fail early on a spec outside the safety fragment
        _worker_inputs[key] = (load_map(map_path), spec)
    return _worker_inputs[key]


def _run_one(task: tuple[int, str, str, TrainConfig, str | None]) -> tuple[int, RunResult]:
    index, map_path, spec_path, cfg, out = task
    gmap, spec = _load_inputs(map_path, spec_path)
    out_dir = None if out is None else Path(out) / f"{cfg.shield}-seed{cfg.seed}"
    return index, train(gmap, spec, cfg, out_dir=out_dir)


def expand(
    base: TrainConfig, shields: Sequence[str], seeds: int, first_seed: int = 0
) -> list[TrainConfig]:
    """One configuration per (shield, seed), seeds ``first_seed .. first_seed + seeds - 1``."""
    return [
        replace(base, shield=kind, seed=first_seed + k) for kind in shields for k in range(seeds)
    ]


# relative cost of a training step per configuration, to start the slowest runs first
_COST = {"none": 1.0, "offline": 1.5, "oracle": 1.5, "online": 2.5}


def run_all(
    map_path: Path,
    spec_path: Path,
    configs: Sequence[TrainConfig],
    *,
    jobs: int = 1,
    save_dir: Path | None = None,
    progress: bool | None = None,
) -> list[RunResult]:
    """Train every configuration; a rich progress bar (by runs and steps) on a terminal only."""
    return run_batches([(map_path, configs, save_dir)], spec_path, jobs=jobs, progress=progress)[0]


def run_batches(
    batches: Sequence[tuple[Path, Sequence[TrainConfig], Path | None]],
    spec_path: Path,
    *,
    jobs: int = 1,
    progress: bool | None = None,
) -> list[list[RunResult]]:
    """Train several (map, configurations, save folder) batches in one pool of workers, the
    most expensive runs first; returns the results per batch, in the configurations' order."""
    if progress is None:
        progress = sys.stderr.isatty()
    tasks: list[tuple[int, str, str, TrainConfig, str | None]] = []
    where: list[tuple[int, int]] = []
    for b, (map_path, configs, save_dir) in enumerate(batches):
        _load_inputs(str(map_path), str(spec_path))  # bad input fails here, in the parent
        for i, cfg in enumerate(configs):
            out = None if save_dir is None else str(save_dir)
            tasks.append((len(tasks), str(map_path), str(spec_path), cfg, out))
            where.append((b, i))
    tasks.sort(key=lambda t: -t[3].steps * _COST.get(t[3].shield, 1.0))
    total = sum(t[3].steps for t in tasks)
    flat: list[RunResult | None] = [None] * len(tasks)
    advance: Callable[[int], None] = lambda n: None  # noqa: E731
    bar: Any = None
    if progress:
        bar, advance = _progress_bar(total)
    try:
        if jobs <= 1:
            for task in tasks:
                i, map_s, spec_s, cfg, out = task
                gmap, spec = _load_inputs(map_s, spec_s)
                out_dir = None if out is None else Path(out) / f"{cfg.shield}-seed{cfg.seed}"
                flat[i] = train(gmap, spec, cfg, progress=advance, out_dir=out_dir)
        else:
            ctx = multiprocessing.get_context("fork" if os.name == "posix" else "spawn")
            with ctx.Pool(processes=min(jobs, len(tasks))) as pool:
                for i, result in pool.imap_unordered(_run_one, tasks):
                    flat[i] = result
                    advance(result.steps)
    finally:
        if bar is not None:
            bar.stop()
    out_batches: list[list[RunResult]] = [[] for _ in batches]
    for i, (b, _) in sorted(enumerate(where), key=lambda e: e[1]):
        done = flat[i]
        assert done is not None
        out_batches[b].append(done)
    return out_batches


def _progress_bar(total: int) -> tuple[Any, Callable[[int], None]]:
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    bar = Progress(
        "training",
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=True,
    )
    bar.start()
    task = bar.add_task("training", total=total)
    return bar, lambda n: bar.advance(task, n)


def metrics_document(
    runs: Sequence[RunResult], *, map_path: Path, spec_path: Path, base: TrainConfig,
    seconds: float, command: str,
) -> dict[str, Any]:  # fmt: skip
    """The metrics.json object: settings, one entry per run, and per-configuration summaries."""
    settings = base.to_dict()
    for key in ("shield", "seed"):
        settings.pop(key)
    return {
        "format": METRICS_FORMAT,
        "command": command,
        "map": str(map_path),
        "spec": str(spec_path),
        "settings": settings,
        "wall_seconds": round(seconds, 3),
        "summary": json_finite({s.shield: s.to_dict() for s in summarize(runs)}),
        "runs": json_finite([r.to_dict() for r in runs]),
    }


def write_outputs(
    runs: Sequence[RunResult], gmap: GridMap, out: Path, doc: dict[str, Any], *, prefix: str = ""
) -> dict[str, Path]:
    """metrics.json and the two PNGs in ``out``; returns their paths."""
    from ltlshield.experiments.plots import save_heatmaps, save_learning_curves

    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "metrics": out / "metrics.json",
        "curves": out / f"{prefix}curves.png",
        "heatmaps": out / f"{prefix}heatmaps.png",
    }
    write_metrics(out, doc)
    save_learning_curves(runs, paths["curves"])
    save_heatmaps(runs, gmap, paths["heatmaps"])
    return paths
