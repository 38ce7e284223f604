"""``ltlshield dot shield.json [--product]``: the automaton (or product) view as DOT on stdout."""

from __future__ import annotations

import click

from ltlshield.shield.export import MAX_NODES, REGIONS


@click.command(name="dot")
@click.argument("shield_path", metavar="SHIELD", type=click.Path(dir_okay=False))
@click.option("--product", is_flag=True, help="The product view instead of the automaton.")
@click.option("--region", default="reachable", show_default=True,
              help=f"Product states to draw: {', '.join(REGIONS)} or state:NAME "
                   "(with their neighbourhood, see --radius).")  # fmt: skip
@click.option(
    "--radius",
    default=1,
    show_default=True,
    type=click.IntRange(0),
    help="Steps of neighbourhood drawn around the region.",
)
@click.option(
    "--max-nodes",
    default=MAX_NODES,
    show_default=True,
    type=click.IntRange(1),
    help="Refuse larger product views.",
)
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Write to a file.")
def command(
    shield_path: str, product: bool, region: str, radius: int, max_nodes: int, output: str | None
) -> None:
    """Print a shield's automaton (or, with --product, its product) as Graphviz DOT."""
    from ltlshield.shield.export import shield_dot
    from ltlshield.shield.runtime import Shield

    if region != "reachable" and not product:
        raise click.UsageError("--region applies to the product view: add --product")
    from ltlshield.atomic import check_outputs

    check_outputs({"-o": output}, [shield_path])  # before the work: never overwrite the shield
    text = shield_dot(
        Shield.load(shield_path), product=product, region=region, radius=radius,
        max_nodes=max_nodes,
    )  # fmt: skip
    if output:
        from ltlshield.atomic import write_text_atomic

        write_text_atomic(output, text)
    else:
        click.echo(text, nl=False)
