"""``ltlshield translate SPEC|FORMULA [--hoa|--dot|--json] [-o FILE]``: print the minimal monitor.

HOA v1 (as Spot writes monitors) on stdout by default; a formula outside the safety fragment
is refused with exit status 2 and one line saying why (raised as ``NotSafetyError``).
"""

from __future__ import annotations

import json

import click


@click.command(name="translate")
@click.argument("spec", metavar="SPEC|FORMULA")
@click.option("--hoa", "fmt", flag_value="hoa", default=True, help="HOA v1 monitor (default).")
@click.option("--dot", "fmt", flag_value="dot", help="Graphviz DOT (render with dot -Tpng).")
@click.option("--json", "fmt", flag_value="json", help="The 'automaton' object of shield.json.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Write here (atomically).")
def command(spec: str, fmt: str, output: str | None) -> None:
    """Translate a safety formula (or a spec file's safety lines) into a minimal monitor."""
    from ltlshield.automata.translate import translate_spec
    from ltlshield.logic.parser import load_spec_or_formula

    aut = translate_spec(load_spec_or_formula(spec))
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
