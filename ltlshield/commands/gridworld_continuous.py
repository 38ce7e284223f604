"""``ltlshield gridworld run/compare --continuous``: the continuous Grid-world (docs/continuous.md).

``gridworld.py`` adds ``continuous_options`` to ``run`` and ``compare`` and hands over to
``run_continuous`` / ``compare_continuous`` when ``--continuous`` is given. The shared
training options (steps, seeds, δ, H, α, γ, ε, ...) mean the same as in the tabular study.
"""

from __future__ import annotations

import shlex
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import click

from ltlshield.commands.options import FiniteFloatRange
from ltlshield.errors import UserError

F = TypeVar("F", bound=Callable[..., Any])

CONTINUOUS_SHIELDS = "none,offline,online,pseudo"
SECTION = "continuous"
ONLY = ("agent", "noise", "kernel_decay", "cells_per_unit", "eval_episodes")


def continuous_options(fn: F) -> F:
    """``--continuous`` and the options only it uses."""
    opts = [
        click.option(
            "--continuous",
            is_flag=True,
            help="The continuous Grid-world: a point agent with Gaussian move noise, "
            "shielded over abstract cells (docs/continuous.md); --max-risk defaults to 0.1 there.",
        ),
        click.option(
            "--agent",
            type=click.Choice(["q", "ppo"]),
            default=None,
            help="--continuous: tabular Q-learning on abstract cells (q, default) or "
            "MaskablePPO (ppo; needs the 'deep' extra).",
        ),
        click.option(
            "--noise",
            type=FiniteFloatRange(0),
            default=None,
            help="--continuous: standard deviation of a move's noise [default: 0.1].",
        ),
        click.option(
            "--kernel-decay",
            type=FiniteFloatRange(0, 1),
            default=None,
            help="--continuous, shield 'pseudo': weight of a neighbouring cell in "
            "the pseudo-count kernel [default: 0.25].",
        ),
        click.option(
            "--eval-episodes",
            type=click.IntRange(0),
            default=None,
            help="--continuous: deployment episodes after training (greedy agent, final "
            "shield) [default: 20].",
        ),
        click.option(
            "--cells-per-unit",
            type=click.IntRange(1),
            default=None,
            help="--continuous: abstract cells per map cell along each axis [default: 1].",
        ),
    ]
    for opt in reversed(opts):
        fn = opt(fn)
    return fn


def check_tabular(kw: dict[str, Any]) -> None:
    """Refuse the continuous-only options without ``--continuous``."""
    given = [k for k in ONLY if kw.get(k) is not None]
    if given:
        names = ", ".join("--" + k.replace("_", "-") for k in given)
        raise UserError(f"{names}: only with --continuous")


def _shields(value: str) -> tuple[str, ...]:
    from ltlshield.experiments.continuous import SHIELDS

    kinds = tuple(k.strip() for k in value.split(",") if k.strip())
    bad = [k for k in kinds if k not in SHIELDS]
    if bad or not kinds:
        hint = " (no oracle: the abstraction has no exact model)" if "oracle" in bad else ""
        raise UserError(
            f"--shield: unknown continuous configuration {', '.join(bad) or repr(value)}"
            f"{hint}; expected one or more of {', '.join(SHIELDS)} (comma-separated)"
        )
    return kinds


def base_config(kw: dict[str, Any], steps: int) -> Any:
    from ltlshield.experiments.continuous import ContinuousConfig

    if kw.get("agent_sees_q"):
        raise UserError("--agent-sees-q is not available with --continuous")
    if kw.get("order") is not None:
        raise UserError("--order: with --continuous, set the order in the map file")
    agent = kw.get("agent") or "q"
    return ContinuousConfig(
        agent=agent,
        steps=steps,
        delta=_delta(kw["delta"]),
        horizon=kw["horizon"],
        max_episode_steps=kw["episode_steps"],
        alpha=kw["alpha"],
        gamma=kw["gamma"],
        epsilon=kw["epsilon"],
        initial_q=kw["initial_q"],
        prior_weight=kw["prior_weight"],
        noise=0.1 if kw.get("noise") is None else kw["noise"],
        kernel_decay=0.25 if kw.get("kernel_decay") is None else kw["kernel_decay"],
        cells_per_unit=kw.get("cells_per_unit") or 1,
        per_goal_reward=agent == "ppo",
        eval_episodes=20 if kw.get("eval_episodes") is None else kw["eval_episodes"],
    )


def _delta(given: float) -> float:
    """``--max-risk`` as given, or the continuous default when it was left at the tabular one."""
    from ltlshield.experiments.continuous import CONTINUOUS_DELTA

    ctx = click.get_current_context(silent=True)
    source = ctx.get_parameter_source("delta") if ctx is not None else None
    if source is None or source == click.core.ParameterSource.DEFAULT:
        return CONTINUOUS_DELTA
    return given


def _check_agent(agent: str) -> None:
    if agent == "ppo":
        from ltlshield.agents.ppo import MISSING, deep_available

        if not deep_available():
            raise UserError(MISSING)


def _train(
    map_path: Path, spec_path: Path, shields: str, steps: int, kw: dict[str, Any], save: Path | None
) -> tuple[list[Any], Any, dict[str, Any], float]:
    from ltlshield.experiments.continuous_runs import expand, metrics_document, run_all

    base = base_config(kw, steps)
    _check_agent(base.agent)
    kinds = _shields(shields)
    configs = expand(base, kinds, kw["seeds"], kw["first_seed"])
    began = time.perf_counter()
    results = run_all(map_path, spec_path, configs, jobs=kw["jobs"], save_dir=save)
    seconds = time.perf_counter() - began
    command = "ltlshield " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    doc = metrics_document(
        results, map_path=map_path, spec_path=spec_path, base=base, seconds=seconds, command=command
    )
    return results, base, doc, seconds


def run_continuous(
    map_path: Path, shield: str | None, out: Path, spec_path: Path, kw: dict[str, Any]
) -> None:
    """``gridworld run --continuous``: train, print the table, write metrics.json + plots."""
    from ltlshield.envs.gridmap import load_map
    from ltlshield.experiments.continuous_runs import write_outputs
    from ltlshield.experiments.report import console_table
    from ltlshield.experiments.summary import summarize

    gmap = load_map(map_path)
    results, _base, doc, seconds = _train(
        map_path, spec_path, shield or CONTINUOUS_SHIELDS, kw["steps"], kw, out / "runs"
    )
    paths = write_outputs(results, gmap, out, doc)
    click.echo(console_table(summarize([r for r, _ in results])))
    click.echo(estimates_text(results))
    written = ", ".join(str(p) for p in paths.values())
    click.echo(f"{len(results)} runs in {seconds:.1f} s; wrote {written}", err=True)


def compare_continuous(
    map_paths: tuple[Path, ...],
    results_path: Path,
    img_prefix: str,
    out: Path,
    spec_path: Path,
    kw: dict[str, Any],
    default_map: Path,
) -> None:
    """``gridworld compare --continuous``: all four configurations on one map; the section
    between the continuous markers of the results page is replaced (or appended)."""
    from ltlshield.atomic import write_text_atomic
    from ltlshield.envs.gridmap import load_map
    from ltlshield.experiments.continuous_report import continuous_section, replace_section
    from ltlshield.experiments.continuous_runs import write_outputs
    from ltlshield.experiments.report import console_table
    from ltlshield.experiments.summary import summarize

    if len(map_paths) > 1:
        raise UserError("--map: compare --continuous takes one map")
    map_path = map_paths[0] if map_paths else default_map
    gmap = load_map(map_path)
    steps = kw["steps"] if kw["steps"] is not None else 100_000
    results, base, doc, seconds = _train(map_path, spec_path, CONTINUOUS_SHIELDS, steps, kw, None)
    tag = f"{img_prefix}-continuous-{base.agent}-{gmap.name}"
    img_dir = results_path.parent / "img"
    img_dir.mkdir(parents=True, exist_ok=True)
    paths = write_outputs(
        results,
        gmap,
        out / f"continuous-{base.agent}-{gmap.name}",
        doc,
        curves=img_dir / f"{tag}-curves.png",
        heatmaps=img_dir / f"{tag}-heatmaps.png",
    )
    section = continuous_section(
        results,
        base,
        map_path=_rel(map_path),
        spec_path=_rel(spec_path),
        command=doc["command"],
        seconds=seconds,
        jobs=kw["jobs"],
        seeds=kw["seeds"],
        images={
            "curves": f"img/{paths['curves'].name}",
            "heatmaps": f"img/{paths['heatmaps'].name}",
        },
    )
    old = results_path.read_text(encoding="utf-8") if results_path.exists() else ""
    write_text_atomic(results_path, replace_section(old, f"{SECTION}-{base.agent}", section))
    click.echo(console_table(summarize([r for r, _ in results])))
    click.echo(estimates_text(results))
    click.echo(f"{len(results)} runs in {seconds:.1f} s wall ({kw['jobs']} worker processes)")
    written = ", ".join(str(p) for p in (results_path, *paths.values()))
    click.echo(f"wrote {written}", err=True)


def estimates_text(results: list[Any]) -> str:
    """One line per (configuration, bomb): the learned P(stay | bomb, down), mean over seeds."""
    from ltlshield.experiments.continuous_report import estimate_rows

    return "\n".join(
        f"{kind}: P(stay | {bomb}, down) learned {p:.3f} (true fail {true:.1f}), weight {w:.0f}"
        for kind, bomb, p, true, w in estimate_rows(results)
    )


def _rel(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(path)
