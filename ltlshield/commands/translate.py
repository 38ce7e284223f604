"""``ltlshield translate SPEC|FORMULA [--hoa|--dot|--json] [-o FILE]``: print the minimal monitor.

HOA v1 (as Spot writes monitors) on stdout by default; a formula outside the safety fragment
is refused with exit status 2 and one line saying why (raised as ``NotSafetyError``).
"""

from __future__ import annotations

import json

import click

from ltlshield.automata.limits import DEFAULT_MAX_STATES


@click.command(name="translate")
@click.argument("spec", metavar="SPEC|FORMULA")
@click.option("--hoa", is_flag=True, help="HOA v1 monitor (the default).")
@click.option("--dot", is_flag=True, help="Graphviz DOT (render with dot -Tpng).")
@click.option("--json", "as_json", is_flag=True, help="The 'automaton' object of shield.json.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Write here (atomically).")
@click.option(
    "--max-states",
    type=click.IntRange(1),
    default=DEFAULT_MAX_STATES,
    show_default=True,
    help="Refuse formulas whose monitor grows beyond this many states.",
)
def command(
    spec: str, hoa: bool, dot: bool, as_json: bool, output: str | None, max_states: int
) -> None:
    """Translate a safety formula (or a spec file's safety lines) into a minimal monitor."""
    from ltlshield.automata.translate import translate_spec
    from ltlshield.logic.parser import load_spec_or_formula

    if hoa + dot + as_json > 1:
        raise click.UsageError("--hoa, --dot and --json exclude each other")
    fmt = "dot" if dot else "json" if as_json else "hoa"
    from ltlshield.atomic import check_outputs

    check_outputs({"-o": output}, [spec])  # before the work: never overwrite the spec
    aut = translate_spec(load_spec_or_formula(spec), max_states=max_states)
    if fmt == "dot":
        from ltlshield.automata.dot import write_dot

        text = write_dot(aut)
    elif fmt == "json":
        text = json.dumps(aut.to_json_obj(), indent=1) + "\n"
    else:
        from ltlshield.automata.hoa import write_hoa

        text = write_hoa(aut)
    if output is None:
        click.echo(text, nl=False)
    else:
        from ltlshield.atomic import write_text_atomic
        from ltlshield.errors import UserError

        try:
            write_text_atomic(output, text)
        except OSError as err:
            raise UserError(f"{output}: cannot write: {err.strerror or err}") from None
