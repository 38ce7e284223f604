"""``ltlshield gridworld ...``: the Grid-world case study (export the MDP, draw, train, compare).

Heavy modules (gymnasium, matplotlib, the synthesis stack) are imported inside the commands.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from ltlshield.commands.gridworld_continuous import (
    check_tabular,
    compare_continuous,
    continuous_options,
    run_continuous,
)
from ltlshield.commands.options import PROBABILITY, FiniteFloatRange
from ltlshield.errors import UserError

if TYPE_CHECKING:
    from ltlshield.envs.gridmap import GridMap
    from ltlshield.experiments.config import TrainConfig
    from ltlshield.experiments.train import RunResult

F = TypeVar("F", bound=Callable[..., Any])

SPECS = Path(__file__).resolve().parents[2] / "specs"
DEFAULT_MAP = SPECS / "gridworld.map"
FIG2_MAP = SPECS / "gridworld-fig2.map"
FIG2_LONG_MAP = SPECS / "gridworld-fig2-long.map"
COMPARE_MAPS = (FIG2_MAP, FIG2_LONG_MAP)
# compare's default training steps per map (by map name): the long-detour map is larger and
# its learner alone needs longer to settle on a route (docs/gridworld.md); other maps: 300,000
COMPARE_STEPS = {"gridworld-fig2": 300_000, "gridworld-fig2-long": 1_500_000}
COMPARE_DEFAULT_STEPS = 300_000
DEFAULT_SPEC = SPECS / "gridworld.ltl"
CONFIGS = ("none", "offline", "online", "oracle")


def _order_option(value: str | None) -> tuple[str, ...] | None:
    if value is None:
        return None
    from ltlshield.envs.gridmap import NAMED_ORDERS

    if value in NAMED_ORDERS:
        return NAMED_ORDERS[value]
    return tuple(part.strip() for part in value.split(",") if part.strip())


def _load(map_path: Path, order: str | None) -> GridMap:
    from ltlshield.envs.gridmap import load_map, with_order

    gmap = load_map(map_path)
    new_order = _order_option(order)
    return with_order(gmap, new_order) if new_order else gmap


map_option = click.option(
    "--map",
    "map_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=DEFAULT_MAP,
    show_default="specs/gridworld.map",
    help="Map file (docs/gridworld.md).",
)
order_option = click.option(
    "--order",
    default=None,
    help="Goal order: 'report', 'original' or a comma-separated list of colours "
    "(default: the map's order).",
)


@click.group(name="gridworld")
def group() -> None:
    """The Grid-world case study: export the MDP, draw maps, train and compare shields."""


@group.command("export-mdp")
@map_option
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Output counts file (.json or .npz), e.g. specs/gridworld.counts.json.",
)
@click.option(
    "--model",
    type=click.Choice(["nominal", "true"]),
    default="nominal",
    show_default=True,
    help="nominal: moves succeed (count 1 each); true: the map's failure probabilities "
    "as counts out of --scale.",
)
@click.option("--scale", type=click.IntRange(1), default=100, show_default=True)
@click.option("--no-goal-labels", is_flag=True, help="Do not label goal cells with their colour.")
def export_mdp(map_path: Path, output: Path, model: str, scale: int, no_goal_labels: bool) -> None:
    """Write the map's MDP abstraction as counts (DESIGN.md's ltlshield.counts/1)."""
    from ltlshield.atomic import check_outputs
    from ltlshield.envs.abstraction import nominal_counts, true_counts
    from ltlshield.envs.gridmap import load_map
    from ltlshield.mdp.counts import save_counts

    check_outputs({"-o": output}, [map_path])  # before the work: never overwrite the map
    gmap = load_map(map_path)
    goal_labels = not no_goal_labels
    if model == "nominal":
        counts = nominal_counts(gmap, goal_labels=goal_labels)
    else:
        counts = true_counts(gmap, scale=scale, goal_labels=goal_labels)
    save_counts(counts, output)
    click.echo(
        f"wrote {output}: {counts.n_states} states, {counts.n_actions} actions, "
        f"{int(counts.count.shape[0])} transitions ({model} model)",
        err=True,
    )


@group.command("draw")
@map_option
@click.option(
    "-o", "--output", type=click.Path(dir_okay=False, path_type=Path), required=True,
    help="PNG file to write.",
)  # fmt: skip
def draw(map_path: Path, output: Path) -> None:
    """Draw a map (walls, bombs, goals, failure regions) as PNG."""
    from ltlshield.atomic import check_outputs
    from ltlshield.envs.gridmap import load_map
    from ltlshield.envs.render import save_map_png

    check_outputs({"-o": output}, [map_path])
    gmap = load_map(map_path)
    save_map_png(gmap, output, title=gmap.name)
    click.echo(f"wrote {output}", err=True)


# ------------------------------------------------------------------------------ training


def _shields(value: str) -> tuple[str, ...]:
    kinds = tuple(k.strip() for k in value.split(",") if k.strip())
    bad = [k for k in kinds if k not in CONFIGS]
    if bad or not kinds:
        raise UserError(
            f"--shield: unknown configuration {', '.join(bad) or repr(value)}; "
            f"expected one or more of {', '.join(CONFIGS)} (comma-separated)"
        )
    return kinds


def training_options(steps: int | None, seeds: int) -> Callable[[F], F]:
    """The options ``run`` and ``compare`` share (defaults differ in steps and seeds;
    ``steps=None``: compare's per-map default)."""
    from ltlshield.experiments.config import DEFAULT_DELTA, DEFAULT_HORIZON

    per_map = ", ".join(f"{v:,} on {k}" for k, v in COMPARE_STEPS.items())
    steps_help = (
        "Training steps per run."
        if steps is not None
        else f"Training steps per run, on every map (default: {per_map}, "
        f"{COMPARE_DEFAULT_STEPS:,} on other maps)."
    )
    opts = [
        click.option("--spec", "spec_path", type=click.Path(dir_okay=False, path_type=Path),
                     default=DEFAULT_SPEC, show_default="specs/gridworld.ltl",
                     help="Safety spec (.ltl)."),
        click.option("--steps", type=click.IntRange(1), default=steps,
                     show_default=steps is not None, help=steps_help),
        click.option("--seeds", type=click.IntRange(1), default=seeds, show_default=True,
                     help="Runs per configuration (seeds first-seed, first-seed+1, ...)."),
        click.option("--first-seed", type=click.IntRange(0), default=0, show_default=True),
        click.option("--max-risk", "delta", type=PROBABILITY, default=DEFAULT_DELTA,
                     show_default=True, help="Risk bound δ of the max-risk shields."),
        click.option("--horizon", type=click.IntRange(1), default=DEFAULT_HORIZON,
                     show_default=True, help="Horizon H of the safety values (>= 3)."),
        click.option("--episode-steps", type=click.IntRange(1), default=500, show_default=True,
                     help="Step limit of an episode (truncation)."),
        click.option("--alpha", type=FiniteFloatRange(0, 1, min_open=True), default=0.1,
                     show_default=True),
        click.option("--gamma", type=PROBABILITY, default=0.99, show_default=True),
        click.option("--epsilon", type=PROBABILITY, default=0.1, show_default=True),
        click.option("--initial-q", type=FiniteFloatRange(), default=1.0, show_default=True,
                     help="Initial Q value (optimistic by default)."),
        click.option("--prior-weight", type=FiniteFloatRange(0, min_open=True), default=10.0,
                     show_default=True, help="Online shield: pseudo-counts of the nominal prior."),
        click.option("--agent-sees-q", is_flag=True,
                     help="Give the learner the automaton state too (report §2.2.4)."),
        click.option("--jobs", "-j", type=click.IntRange(1), default=2, show_default=True,
                     help="Worker processes."),
        order_option,
    ]  # fmt: skip

    def decorate(fn: F) -> F:
        for opt in reversed(opts):
            fn = opt(fn)
        return fn

    return decorate


def _base_config(**kw: Any) -> TrainConfig:
    from ltlshield.experiments.config import TrainConfig

    return TrainConfig(
        steps=kw["steps"] if kw["steps"] is not None else COMPARE_DEFAULT_STEPS,
        delta=kw["delta"],
        horizon=kw["horizon"],
        max_episode_steps=kw["episode_steps"],
        alpha=kw["alpha"],
        gamma=kw["gamma"],
        epsilon=kw["epsilon"],
        initial_q=kw["initial_q"],
        prior_weight=kw["prior_weight"],
        observe_q=kw["agent_sees_q"],
    )


def _map_for_run(map_path: Path, order: str | None, out: Path) -> Path:
    """The map file the workers load: the given one, or a copy with another goal order."""
    if order is None:
        return map_path
    gmap = _load(map_path, order)  # validates the order
    from ltlshield.atomic import write_text_atomic

    text = map_path.read_text(encoding="utf-8")
    lines = [ln for ln in text.splitlines() if not ln.strip().startswith("order:")]
    out.mkdir(parents=True, exist_ok=True)
    copy = out / f"{map_path.stem}-order.map"
    write_text_atomic(copy, "order: " + ", ".join(gmap.order) + "\n" + "\n".join(lines) + "\n")
    return copy


def _train_all(
    map_path: Path, spec_path: Path, kinds: tuple[str, ...], out: Path, kw: dict[str, Any]
) -> tuple[list[RunResult], TrainConfig, dict[str, Any], float, str]:
    ((runs, base, doc),), seconds, command = _train_maps([(map_path, out)], spec_path, kinds, kw)
    return runs, base, doc, seconds, command


def _train_maps(
    maps: list[tuple[Path, Path]], spec_path: Path, kinds: tuple[str, ...], kw: dict[str, Any],
    steps_of: Callable[[Path], int] | None = None,
) -> tuple[list[tuple[list[RunResult], TrainConfig, dict[str, Any]]], float, str]:  # fmt: skip
    """Train every configuration on every (map, output folder) in one pool of workers."""
    import shlex
    import sys
    import time
    from dataclasses import replace

    from ltlshield.experiments.runner import expand, metrics_document, run_batches

    if kw["horizon"] < 3:
        click.echo("warning: a horizon below 3 cannot see the three-step bomb violation", err=True)
    bases = []
    batches = []
    for map_path, out in maps:
        base = _base_config(**kw)
        if steps_of is not None:
            base = replace(base, steps=steps_of(map_path))
        run_map = _map_for_run(map_path, kw.get("order"), out)
        save = kw.get("save_dir")
        batches.append((run_map, expand(base, kinds, kw["seeds"], kw["first_seed"]), save))
        bases.append(base)
    began = time.perf_counter()
    results = run_batches(batches, spec_path, jobs=kw["jobs"])
    seconds = time.perf_counter() - began
    command = "ltlshield " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    out_list = []
    for (map_path, _), base, runs in zip(maps, bases, results, strict=True):
        doc = metrics_document(
            runs, map_path=map_path, spec_path=spec_path, base=base, seconds=seconds,
            command=command,
        )  # fmt: skip
        out_list.append((runs, base, doc))
    return out_list, seconds, command


@group.command("run")
@map_option
@click.option(
    "--shield",
    "shield",
    default=None,
    show_default="none,offline,online,oracle; --continuous: none,offline,online,pseudo",
    help="Configurations, comma-separated: none, offline, online, oracle "
    "(--continuous: pseudo instead of oracle).",
)
@training_options(steps=100_000, seeds=5)
@continuous_options
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("runs/gridworld"),
    show_default=True,
    help="Folder for metrics.json, the plots and per-run Q tables and shields.",
)
def run(map_path: Path, shield: str | None, out: Path, spec_path: Path, **kw: Any) -> None:
    """Train Q-learning with the chosen shields; write metrics.json and PNG plots."""
    from ltlshield.experiments.report import console_table
    from ltlshield.experiments.runner import write_outputs
    from ltlshield.experiments.summary import summarize

    if kw.pop("continuous"):
        return run_continuous(map_path, shield, out, spec_path, kw)
    check_tabular(kw)
    kinds = _shields(shield or ",".join(CONFIGS))
    gmap = _load(map_path, kw.get("order"))
    kw["save_dir"] = out / "runs"
    runs, _base, doc, seconds, _ = _train_all(map_path, spec_path, kinds, out, kw)
    paths = write_outputs(runs, gmap, out, doc)
    click.echo(console_table(summarize(runs)))
    written = ", ".join(str(p) for p in paths.values())
    click.echo(f"{len(runs)} runs in {seconds:.1f} s; wrote {written}", err=True)


@group.command("compare")
@click.option(
    "--map",
    "map_paths",
    type=click.Path(dir_okay=False, path_type=Path),
    multiple=True,
    help="Map file; repeat the option for several maps, one results section each "
    "(default: specs/gridworld-fig2.map and specs/gridworld-fig2-long.map).",
)
@training_options(steps=None, seeds=5)
@continuous_options
@click.option(
    "--results",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Markdown page to write (default: <out>/results.md; plots in its folder's img/).",
)
@click.option(
    "--update-docs",
    is_flag=True,
    help="Write the project's own page, docs/results.md (run from the repository root).",
)
@click.option(
    "--img-prefix",
    default="results",
    show_default=True,
    help="Plots go to <results folder>/img/<prefix>-<map name>-curves.png and -heatmaps.png.",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("runs/compare"),
    show_default=True,
    help="Folder for <map name>/metrics.json.",
)
def compare(
    map_paths: tuple[Path, ...], results: Path | None, update_docs: bool, img_prefix: str,
    out: Path, spec_path: Path, **kw: Any,
) -> None:  # fmt: skip
    """Run all four configurations on the Fig. 2 maps; write a results page with the plots.

    It writes only where it is told: <out>/results.md (or --results), and docs/results.md only
    with --update-docs. ``--continuous``: the continuous Grid-world (docs/continuous.md).
    """
    from ltlshield.atomic import check_outputs, path_component, write_text_atomic

    if kw.pop("continuous"):
        page = _results_page(results, update_docs, out)
        return compare_continuous(map_paths, page, img_prefix, out, spec_path, kw, FIG2_MAP)
    check_tabular(kw)
    from ltlshield.experiments.metrics_io import write_metrics
    from ltlshield.experiments.plots import save_heatmaps, save_learning_curves
    from ltlshield.experiments.report import MapResults, console_table, results_markdown
    from ltlshield.experiments.risks import bomb_risks
    from ltlshield.experiments.routes import route_values
    from ltlshield.experiments.summary import summarize

    paths = list(dict.fromkeys(map_paths or COMPARE_MAPS))
    gmaps = [_load(p, kw.get("order")) for p in paths]
    names = [
        path_component(g.name, f"--map {p}: the map's name")
        for p, g in zip(paths, gmaps, strict=True)
    ]
    if len(set(names)) != len(names):
        raise UserError(f"--map: two maps have the same name ({', '.join(names)})")
    results = _results_page(results, update_docs, out)
    path_component(img_prefix, "--img-prefix")
    check_outputs({"--results": results}, [*paths, spec_path])
    steps = kw["steps"]

    def steps_of(path: Path) -> int:
        if steps is not None:
            return int(steps)
        return COMPARE_STEPS.get(_load(path, None).name, COMPARE_DEFAULT_STEPS)

    outs = [out / g.name for g in gmaps]
    trained, seconds, command = _train_maps(
        list(zip(paths, outs, strict=True)), spec_path, CONFIGS, kw, steps_of
    )
    img_dir = results.parent / "img"
    img_dir.mkdir(parents=True, exist_ok=True)
    sections = []
    written: list[Path] = []
    for path, gmap, map_out, (runs, base, doc) in zip(paths, gmaps, outs, trained, strict=True):
        written.append(write_metrics(map_out, doc))
        curves = img_dir / f"{img_prefix}-{gmap.name}-curves.png"
        heatmaps = img_dir / f"{img_prefix}-{gmap.name}-heatmaps.png"
        save_learning_curves(runs, curves)
        save_heatmaps(runs, gmap, heatmaps)
        written += [curves, heatmaps]
        summaries = summarize(runs)
        risks = bomb_risks(gmap, spec_path, base)
        routes = route_values(gmap, base.gamma)
        sections.append(
            MapResults(
                name=gmap.name, map_path=_rel(path), cfg=base, summaries=summaries,
                risks=risks, routes=routes,
                images={"curves": f"img/{curves.name}", "heatmaps": f"img/{heatmaps.name}"},
            )
        )  # fmt: skip
        click.echo(f"\n{gmap.name} ({_rel(path)}, {base.steps:,} steps per run, "
                   f"{kw['seeds']} seeds per configuration)")  # fmt: skip
        click.echo(console_table(summaries))
        for r in risks:
            click.echo(
                f"risk of {r.action} from {r.cell} onto the {r.region} bomb {r.bomb}: "
                f"{r.risk_true:.3f} (true model), {r.risk_nominal:.3f} (nominal)"
            )
        for rv in routes.routes:
            click.echo(
                f"route via {rv.route} from {rv.start[0]},{rv.start[1]}: value "
                f"{rv.value:.3f} = {rv.survival:.2f} x gamma^{rv.steps:.1f}"
            )
    text = results_markdown(
        sections, command=command, spec_path=_rel(spec_path), seeds=kw["seeds"],
        wall_seconds=seconds, jobs=kw["jobs"],
    )  # fmt: skip
    from ltlshield.experiments.continuous_report import keep_sections

    old = results.read_text(encoding="utf-8") if results.exists() else ""
    write_text_atomic(results, keep_sections(old, text + "\n"))  # marked sections stay
    n_runs = sum(len(r) for r, _, _ in trained)
    click.echo(f"\n{n_runs} runs on {len(paths)} map(s) in {seconds:.1f} s wall "
               f"({kw['jobs']} worker processes)")  # fmt: skip
    click.echo(f"wrote {results}, " + ", ".join(str(p) for p in written), err=True)


def _results_page(results: Path | None, update_docs: bool, out: Path) -> Path:
    """Where compare writes its page: --results, docs/results.md (--update-docs), or <out>."""
    if update_docs and results is not None:
        raise click.UsageError("--results and --update-docs exclude each other")
    if not update_docs:
        page = results if results is not None else out / "results.md"
        try:
            page.parent.mkdir(parents=True, exist_ok=True)  # with img/ beside it, as told
        except OSError as err:
            from ltlshield.atomic import OutputError

            raise OutputError(page.parent, err) from None
        return page
    docs = Path("docs")
    if not (docs / "results.md").is_file():
        raise click.UsageError(
            "--update-docs: no docs/results.md here; run it from the repository root"
        )
    return docs / "results.md"


def _rel(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(path)
