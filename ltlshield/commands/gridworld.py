"""``ltlshield gridworld ...``: the Grid-world case study (export the MDP, draw, train, compare).

Heavy modules (gymnasium, matplotlib, the synthesis stack) are imported inside the commands.
"""

from __future__ import annotations

from pathlib import Path

import click

from ltlshield.errors import UserError

SPECS = Path(__file__).resolve().parents[2] / "specs"
DEFAULT_MAP = SPECS / "gridworld.map"
FIG2_MAP = SPECS / "gridworld-fig2.map"
DEFAULT_SPEC = SPECS / "gridworld.ltl"
CONFIGS = ("none", "offline", "online", "oracle")


def _order_option(value: str | None) -> tuple[str, ...] | None:
    if value is None:
        return None
    from ltlshield.envs.gridmap import NAMED_ORDERS

    if value in NAMED_ORDERS:
        return NAMED_ORDERS[value]
    return tuple(part.strip() for part in value.split(",") if part.strip())


def _load(map_path: Path, order: str | None):  # type: ignore[no-untyped-def]
    from ltlshield.envs.gridmap import load_map, with_order

    gmap = load_map(map_path)
    new_order = _order_option(order)
    return with_order(gmap, new_order) if new_order else gmap


map_option = click.option(
    "--map",
    "map_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=DEFAULT_MAP,
    show_default=True,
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
    default=SPECS / "gridworld.counts.json",
    show_default=True,
    help="Output counts file (.json or .npz).",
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
    from ltlshield.envs.abstraction import nominal_counts, true_counts
    from ltlshield.envs.gridmap import load_map
    from ltlshield.mdp.counts import save_counts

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
    from ltlshield.envs.gridmap import load_map
    from ltlshield.envs.render import save_map_png

    gmap = load_map(map_path)
    save_map_png(gmap, output, title=gmap.name)
    click.echo(f"wrote {output}", err=True)


def _fail(message: str) -> UserError:
    return UserError(message)
