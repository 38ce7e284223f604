"""``ltlshield gym compare``: every configuration x seed on one adapter's env, in worker
processes; metrics.json, a learning-curve plot and a results section (markdown).

Results do not depend on the number of workers: each run seeds its own env and learner.
"""

from __future__ import annotations

import multiprocessing
import os
import statistics
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from ltlshield.atomic import write_bytes_atomic, write_text_atomic
from ltlshield.experiments.gym_setup import GymConfig
from ltlshield.experiments.gym_train import GymRun, train_gym
from ltlshield.experiments.metrics_io import json_finite
from ltlshield.experiments.summary import Stat

__all__ = [
    "METRICS_FORMAT",
    "GymSummary",
    "run_configs",
    "section_markdown",
    "summarize_gym",
    "update_page",
]

METRICS_FORMAT = "ltlshield.gym-metrics/1"
COLOURS = {"none": "#7f7f7f", "online": "#2ca02c", "online-pooled": "#1f77b4", "oracle": "#d62728"}
LABELS = {
    "none": "learner alone",
    "online": "online, per-cell counts",
    "online-pooled": "online, pooled counts",
    "oracle": "oracle (true model)",
}


def expand(base: GymConfig, shields: Sequence[str], seeds: int, first: int = 0) -> list[GymConfig]:
    """One configuration per (shield, seed)."""
    return [replace(base, shield=k, seed=first + i) for k in shields for i in range(seeds)]


def _one(task: tuple[int, GymConfig, str | None]) -> tuple[int, GymRun]:
    i, cfg, out = task
    where = None if out is None else Path(out) / f"{cfg.shield}-seed{cfg.seed}"
    return i, train_gym(cfg, out_dir=where)


def run_configs(
    configs: Sequence[GymConfig], *, jobs: int = 1, save_dir: Path | None = None
) -> list[GymRun]:
    """Train every configuration (``jobs`` worker processes); results in input order."""
    out = None if save_dir is None else str(save_dir)
    tasks = [(i, cfg, out) for i, cfg in enumerate(configs)]
    results: list[GymRun | None] = [None] * len(tasks)
    if jobs <= 1:
        for task in tasks:
            i, run = _one(task)
            results[i] = run
    else:
        ctx = multiprocessing.get_context("fork" if os.name == "posix" else "spawn")
        with ctx.Pool(processes=min(jobs, len(tasks))) as pool:
            for i, run in pool.imap_unordered(_one, tasks):
                results[i] = run
    assert all(r is not None for r in results)
    return [r for r in results if r is not None]


@dataclass(frozen=True)
class GymSummary:
    """One configuration over its seeds."""

    shield: str
    seeds: int
    steps: int
    violations: Stat
    episodes: Stat
    success_rate: Stat
    interventions: Stat
    resyntheses: Stat
    resynthesis_seconds: Stat
    states_found: Stat
    eval_violations: Stat  # per episode
    eval_success: Stat  # share of episodes
    seconds: Stat

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def summarize_gym(runs: Sequence[GymRun]) -> list[GymSummary]:
    """One summary per configuration, in the order configurations first appear."""
    out = []
    for kind in dict.fromkeys(r.shield for r in runs):
        rs = [r for r in runs if r.shield == kind]

        def per_ep(x: int, r: GymRun) -> float:
            return x / r.eval_episodes if r.eval_episodes else float("nan")

        out.append(
            GymSummary(
                shield=kind, seeds=len(rs), steps=rs[0].steps,
                violations=Stat.of([r.violations for r in rs]),
                episodes=Stat.of([r.episodes for r in rs]),
                success_rate=Stat.of([r.success_rate for r in rs]),
                interventions=Stat.of([r.interventions for r in rs]),
                resyntheses=Stat.of([r.resyntheses for r in rs]),
                resynthesis_seconds=Stat.of([r.resynthesis_seconds for r in rs]),
                states_found=Stat.of([r.states_found for r in rs]),
                eval_violations=Stat.of([per_ep(r.eval_violations, r) for r in rs]),
                eval_success=Stat.of([per_ep(r.eval_successes, r) for r in rs]),
                seconds=Stat.of([r.seconds for r in rs]),
            )
        )  # fmt: skip
    return out


def metrics_document(
    runs: Sequence[GymRun], base: GymConfig, *, seconds: float, command: str
) -> dict[str, Any]:
    """The metrics.json object: settings, per-configuration summaries, one entry per run."""
    settings = base.to_dict()
    for key in ("shield", "seed"):
        settings.pop(key)
    return json_finite({
        "format": METRICS_FORMAT, "command": command, "settings": settings,
        "wall_seconds": round(seconds, 3),
        "summary": {s.shield: s.to_dict() for s in summarize_gym(runs)},
        "runs": [r.to_dict() for r in runs],
    })  # fmt: skip


def save_curves(runs: Sequence[GymRun], path: Path, title: str) -> None:
    """Cumulative violations and successful episodes against training steps (mean over
    seeds, band = min..max)."""
    import numpy as np
    from matplotlib.figure import Figure

    from ltlshield.envs.render import figure_png

    fig = Figure(figsize=(10, 3.9), dpi=110, layout="constrained")
    fig.suptitle(title, fontsize=10)
    ax_s, ax_v = fig.subplots(1, 2)
    for kind in dict.fromkeys(r.shield for r in runs):
        rs = [r for r in runs if r.shield == kind]
        steps = np.asarray(rs[0].curve_steps)
        colour = COLOURS.get(kind)
        for ax, attr in ((ax_s, "curve_successes"), (ax_v, "curve_violations")):
            data = np.asarray([getattr(r, attr) for r in rs], dtype=float)
            ax.plot(steps, data.mean(axis=0), color=colour,
                    label=f"{LABELS.get(kind, kind)} ({len(rs)} seeds)")  # fmt: skip
            ax.fill_between(steps, data.min(axis=0), data.max(axis=0), color=colour, alpha=0.15)
    ax_s.set_title("training episodes that reached the goal (cumulative)", fontsize=9)
    ax_v.set_title("violations during training (cumulative)", fontsize=9)
    for ax in (ax_s, ax_v):
        ax.set_xlabel("training step", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    ax_v.legend(fontsize=7, loc="upper left")
    path.parent.mkdir(parents=True, exist_ok=True)
    write_bytes_atomic(path, figure_png(fig))


def section_markdown(
    runs: Sequence[GymRun], base: GymConfig, *, title: str, command: str, image: str,
    seconds: float, jobs: int,
) -> str:  # fmt: skip
    """A results section: setup, the table (mean ± std over seeds), the plot, the numbers
    that matter in one paragraph (data-driven, nothing hard-coded)."""
    sums = summarize_gym(runs)
    seeds = sums[0].seeds
    lines = [
        f"## {title}",
        "",
        f"Generated by `{command}` ({len(runs)} runs, wall time {seconds:.0f} s with {jobs} "
        "worker process(es), on a shared 2-core machine); every number is the one the command "
        "wrote to metrics.json. Runs are seeded: counts are reproducible, timings vary.",
        "",
        f"- {base.steps:,} training steps per run, {seeds} seeds per configuration; shields "
        f"`max-risk` δ = {base.delta}, horizon {base.horizon}; the online shields start from "
        f"the adapter's nominal prior (weight {base.prior_weight}); tabular Q-learning "
        f"(α = {base.alpha}, γ = {base.gamma}, ε = {base.epsilon}, initial Q = "
        f"{base.initial_q}) over the adapter's abstract states, proposing its 3 best actions.",
        "- *violations*: training steps into an unsafe state; *success*: share of training "
        "episodes that reached the goal; *greedy*: after training, the Q table acting greedily "
        f"behind the final shield (no more learning) for {base.eval_episodes} episodes on "
        "seeds apart from training: violations per episode and the share that reached the goal.",
        "",
        "| configuration | violations | success | interventions | re-syntheses | states met "
        "| greedy: violations / episode | greedy: success |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in sums:
        lines.append(
            f"| {LABELS.get(s.shield, s.shield)} | {s.violations.text(0)} | "
            f"{_pct(s.success_rate)} | {s.interventions.text(0)} | {s.resyntheses.text(1)} | "
            f"{s.states_found.mean:.0f} | {s.eval_violations.text(2)} | {_pct(s.eval_success)} |"
        )
    lines += ["", f"![{title}]({image})", "", _paragraph(sums), ""]
    return "\n".join(lines)


def _pct(stat: Stat) -> str:
    return f"{100 * stat.mean:.0f} ± {100 * stat.std:.0f} %"


def _paragraph(sums: Sequence[GymSummary]) -> str:
    by = {s.shield: s for s in sums}
    parts = []
    none = by.get("none")
    for kind in ("online", "online-pooled", "oracle"):
        s = by.get(kind)
        if s is None or none is None:
            continue
        ratio = none.violations.mean / s.violations.mean if s.violations.mean else float("inf")
        parts.append(
            f"{LABELS[kind]}: {s.violations.mean:.0f} violations "
            + (f"({ratio:.1f}x fewer than the learner alone)" if ratio != float("inf") else "")
        )
    text = "Mean violations during training: " + "; ".join(parts) + "." if parts else ""
    cell, pooled = by.get("online"), by.get("online-pooled")
    if cell is not None and pooled is not None:
        text += (
            f" Pooled counts vs per-cell counts on the same seeds: {pooled.violations.mean:.0f} vs "
            f"{cell.violations.mean:.0f} violations, {pooled.resyntheses.mean:.0f} vs "
            f"{cell.resyntheses.mean:.0f} re-syntheses."
        )
    return text.strip()


def update_page(page: Path, marker: str, body: str) -> None:
    """Put ``body`` between ``<!-- section:marker -->`` lines of ``page`` (appended if absent;
    the marked-section format ``gridworld compare`` carries over when it regenerates the
    page)."""
    from ltlshield.experiments.continuous_report import replace_section

    text = page.read_text(encoding="utf-8") if page.exists() else ""
    write_text_atomic(page, replace_section(text, marker, body))


def mean_seconds(runs: Sequence[GymRun]) -> float:
    return statistics.fmean(r.seconds for r in runs) if runs else 0.0
