"""``ltlshield gym ...``: shield a Gymnasium environment through its adapter (docs/gym.md).

``ltlshield gym compare frozenlake --map 8x8 --steps 200000 --seeds 3 --out DIR`` trains
tabular Q-learning with no shield, the online shield (per-cell and pooled counts) and the
oracle (where the adapter has a true model); writes DIR/metrics.json, DIR/curves.png and
DIR/results.md (a results section); ``--update-docs PAGE`` also puts that section into PAGE
between ``<!-- section:gym-ADAPTER-MAP -->`` markers (nothing else on the page changes).
Heavy modules are imported inside the command.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from ltlshield.commands.options import PROBABILITY, FiniteFloatRange
from ltlshield.errors import UserError

CONFIGS = ("none", "online", "online-pooled", "oracle")


@click.group(name="gym")
def group() -> None:
    """Shield Gymnasium environments through their adapters (FrozenLake, MiniGrid)."""


def _configs(value: str) -> tuple[str, ...]:
    kinds = tuple(k.strip() for k in value.split(",") if k.strip())
    bad = [k for k in kinds if k not in CONFIGS]
    if bad or not kinds:
        raise UserError(
            f"--shield: unknown configuration {', '.join(bad) or repr(value)}; expected one or "
            f"more of {', '.join(CONFIGS)} (comma-separated)"
        )
    return kinds


@group.command("compare")
@click.argument("adapter", type=click.Choice(["frozenlake", "minigrid"]))
@click.option(
    "--map",
    "map_name",
    default=None,
    help="frozenlake: 4x4, 8x8 (default) or a file of SFHG rows; minigrid: an env "
    "such as LavaGapS7 (default), LavaCrossingS9N1.",
)
@click.option("--steps", type=click.IntRange(1), default=100_000, show_default=True)
@click.option("--seeds", type=click.IntRange(1), default=3, show_default=True)
@click.option("--first-seed", type=click.IntRange(0), default=0, show_default=True)
@click.option(
    "--shield",
    "shields",
    default=",".join(CONFIGS),
    show_default=True,
    help="Configurations, comma-separated.",
)
@click.option("--max-risk", "delta", type=PROBABILITY, default=0.1, show_default=True)
@click.option("--horizon", type=click.IntRange(1), default=5, show_default=True)
@click.option(
    "--noise",
    type=PROBABILITY,
    default=0.1,
    show_default=True,
    help="minigrid: probability that another action is executed.",
)
@click.option("--not-slippery", is_flag=True, help="frozenlake: a lake without slipping.")
@click.option(
    "--prior-weight",
    type=FiniteFloatRange(0, min_open=True),
    default=10.0,
    show_default=True,
    help="Pseudo-counts of the nominal prior per row.",
)
@click.option("--epsilon", type=PROBABILITY, default=0.1, show_default=True)
@click.option(
    "--eval-episodes",
    type=click.IntRange(0),
    default=100,
    show_default=True,
    help="Greedy deployment episodes per run after training.",
)
@click.option("--jobs", "-j", type=click.IntRange(1), default=2, show_default=True)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder for metrics.json, curves.png, results.md and per-run Q tables/shields.",
)
@click.option("--update-docs", "update_docs", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Also put the results section into this page (e.g. "
              "docs/results.md), between its markers.")  # fmt: skip
def compare(adapter: str, map_name: str | None, shields: str, out: Path, **kw: Any) -> None:
    """Train with each configuration on an adapter's env; write metrics, plot and section."""
    import shlex
    import sys
    import time

    from ltlshield.experiments.gym_compare import (
        expand,
        metrics_document,
        run_configs,
        save_curves,
        section_markdown,
        summarize_gym,
        update_page,
    )  # fmt: skip
    from ltlshield.experiments.gym_setup import GymConfig, make_env
    from ltlshield.experiments.metrics_io import write_metrics

    kinds = _configs(shields)
    base = GymConfig(
        adapter=adapter, map=map_name or "", steps=kw["steps"], delta=kw["delta"],
        horizon=kw["horizon"], noise=kw["noise"], slippery=not kw["not_slippery"],
        prior_weight=kw["prior_weight"], epsilon=kw["epsilon"],
        eval_episodes=kw["eval_episodes"],
    )  # fmt: skip
    adapter_value, _ = make_env(base)  # bad --map fails here, before any training
    if "oracle" in kinds and adapter_value.true_model is None:
        raise UserError(f"--shield: {adapter_value.name} has no true model for the oracle")
    configs = expand(base, kinds, kw["seeds"], kw["first_seed"])
    began = time.perf_counter()
    runs = run_configs(configs, jobs=kw["jobs"], save_dir=out / "runs")
    seconds = time.perf_counter() - began
    command = "ltlshield " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    written = [write_metrics(out, metrics_document(runs, base, seconds=seconds, command=command))]
    title = _title(base)
    marker = f"gym-{adapter}-{Path(base.map).stem}"
    image_name = f"{marker}-curves.png"
    save_curves(runs, out / "curves.png", title)
    written.append(out / "curves.png")
    image = "curves.png"
    if kw["update_docs"] is not None:
        img = kw["update_docs"].parent / "img" / image_name
        save_curves(runs, img, title)
        written.append(img)
        image = f"img/{image_name}"
    section = section_markdown(runs, base, title=title, command=command, image=image,
                               seconds=seconds, jobs=kw["jobs"])  # fmt: skip
    from ltlshield.atomic import write_text_atomic

    write_text_atomic(out / "results.md", section.replace(image, "curves.png") + "\n")
    written.append(out / "results.md")
    if kw["update_docs"] is not None:
        update_page(kw["update_docs"], marker, section)
        written.append(kw["update_docs"])
    for s in summarize_gym(runs):
        click.echo(
            f"{s.shield:14s} violations {s.violations.text(0):>14s}  success "
            f"{100 * s.success_rate.mean:5.1f} %  greedy: {s.eval_violations.mean:.2f} "
            f"violations/episode, {100 * s.eval_success.mean:5.1f} % success"
        )
    click.echo(f"{len(runs)} runs in {seconds:.1f} s; wrote " + ", ".join(map(str, written)),
               err=True)  # fmt: skip


def _title(cfg: Any) -> str:
    if cfg.adapter == "frozenlake":
        slip = "slippery" if cfg.slippery else "not slippery"
        return f"FrozenLake {Path(cfg.map).stem} ({slip})"
    return f"MiniGrid {cfg.map} with {100 * cfg.noise:.0f} % action noise"
