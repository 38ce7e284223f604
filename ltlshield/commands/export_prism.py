"""``ltlshield export-prism counts.json [--spec SPEC] [-o FILE]``: the MDP (or product) as DRN.

DRN is Storm's explicit format (``storm --explicit-drn FILE``, ``stormpy.build_model_from_drn``).
With ``--spec`` the product with the specification's monitor is written, plus an absorbing
state labelled ``bad`` that violating (or unknown) actions lead to, so that Storm's
``1 - Pmin=? [F<=H+1 "bad"]`` is our V_H and ``1 - Pmin=? [F "bad"]`` the unbounded value.
A spec with prioritized ``safety[N]`` lines is exported with the monitor of their conjunction
("bad" = any line violated).
"""

from __future__ import annotations

import click


@click.command(name="export-prism")
@click.argument("counts", type=click.Path(dir_okay=False))
@click.option("--spec", metavar="SPEC|FORMULA", help="Write the product with this spec's monitor.")
@click.option("-o", "--output", type=click.Path(dir_okay=False), help="Write here (atomically).")
def command(counts: str, spec: str | None, output: str | None) -> None:
    """Write the MDP estimated from COUNTS (or its product with SPEC) in Storm's DRN format."""
    from ltlshield.atomic import check_outputs
    from ltlshield.mdp.counts import load_counts
    from ltlshield.mdp.drn import mdp_to_drn
    from ltlshield.mdp.estimate import estimate
    from ltlshield.solve.storm import product_to_drn

    check_outputs({"-o": output}, [counts, spec])  # before the work: never overwrite an input
    mdp = estimate(load_counts(counts))
    if spec is None:
        text = mdp_to_drn(mdp)
    else:
        import warnings

        from ltlshield.product import build_product
        from ltlshield.shield.synthesis import check_fit, load_spec_parts

        parts = load_spec_parts(spec)
        with warnings.catch_warnings(record=True) as caught:  # the checks synth makes
            warnings.simplefilter("always")
            check_fit(parts, mdp)
        for w in caught:
            click.echo(f"ltlshield: warning: {w.message}", err=True)
        automaton = parts.automaton
        if parts.monitor is not None:  # safety[N] lines: Storm checks their conjunction
            from ltlshield.automata.translate import translate
            from ltlshield.logic.parser import parse_formula

            automaton = translate(parse_formula(parts.text))
        text = product_to_drn(build_product(automaton, mdp))
    if output is None:
        click.echo(text, nl=False)
    else:
        from ltlshield.atomic import write_text_atomic

        write_text_atomic(output, text)
