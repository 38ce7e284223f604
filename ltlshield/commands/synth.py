"""``ltlshield synth SPEC (--mdp counts.json | --model FILE)``: write a shield (shield.json).

Imports stay lean (no matplotlib, gymnasium or networkx; rich only for a terminal's progress
bar) so that the grid-world job, interpreter start included, takes well under a second.
"""

from __future__ import annotations

import sys
import warnings
from typing import Any

import click

from ltlshield.commands.options import OPEN_PROBABILITY, PROBABILITY
from ltlshield.errors import UserError

CONFIDENCE = OPEN_PROBABILITY


def parse_horizon(value: str) -> int | None:
    """``--horizon``: a non-negative integer, or ``inf``/``unbounded`` for the unbounded value."""
    if value.strip().lower() in ("inf", "unbounded", "none"):
        return None
    try:
        h = int(value)
    except ValueError:
        raise click.BadParameter(f"expected an integer >= 0 or 'inf', got {value!r}") from None
    if h < 0:
        raise click.BadParameter(f"expected an integer >= 0 or 'inf', got {h}")
    return h


def resolve_mode(mode: str | None, max_risk: float | None, threshold: float | None) -> str:
    """The mode from --mode / --max-risk / --threshold, refusing contradictions."""
    if max_risk is not None and threshold is not None:
        raise click.UsageError("--max-risk and --threshold exclude each other")
    implied = "max-risk" if max_risk is not None else "threshold" if threshold is not None else None
    if mode is not None and implied is not None and mode != implied:
        flag = "--max-risk" if implied == "max-risk" else "--threshold"
        raise click.UsageError(f"--mode {mode} contradicts {flag}")
    chosen = mode or implied or "almost-sure"
    if chosen == "max-risk" and max_risk is None:
        raise click.UsageError("--mode max-risk needs --max-risk D (the allowed risk in [0, 1])")
    if chosen == "threshold" and threshold is None:
        raise click.UsageError("--mode threshold needs --threshold L (a fraction in [0, 1])")
    return chosen


def summary(shield: Any, output: str) -> str:
    """The short report printed after synthesis."""
    st = shield.stats
    t = st.get("timings", {}).get("total", 0.0)
    lines = [
        f"wrote {output}: {shield.mode.describe()}",
        f"  product: {st['product_states']} states (of {st['mdp_states']} MDP states x "
        f"{st['automaton_states']} automaton states), "
        f"{st['product_transitions']} transitions",
        f"  unsafe (no almost-sure-safe action): {st['unsafe_states']} states, "
        f"{st['shielded_unsafe_states']} reachable under the shield",
        f"  fallback (no action meets the rule): {st['fallback_states']} states, "
        f"{st['shielded_fallback_states']} reachable under the shield",
        f"  initial value {st['initial_value']:.6g}; synthesis {t:.3f} s",
    ]
    for i, lv in enumerate(st.get("levels", []), 1):  # a prioritized (lexicographic) shield
        lines.append(
            f"  level {i} {lv['name']}: initial value {lv['initial_value']:.6g}, "
            f"{lv['fallback_states']} fallback states"
        )
    return "\n".join(lines)


def check_model_options(
    mdp_path: str | None,
    model_path: str | None,
    constants: str | None,
    confidence: float | None,
    choice_names: str,
) -> None:
    """Exactly one of --mdp / --model; --const and --choice-names only with --model."""
    if (mdp_path is None) == (model_path is None):
        raise click.UsageError("give exactly one of --mdp counts.json and --model FILE")
    if model_path is None and constants is not None:
        raise click.UsageError("--const applies to a --model (PRISM constants)")
    if model_path is None and choice_names != "labels":
        raise click.UsageError("--choice-names applies to a --model")
    if model_path is not None and confidence is not None:
        raise click.UsageError(
            "--confidence needs counts (--mdp); a known model (--model) is used as it is"
        )


def known_model(spec: str, model_path: str, constants: str | None, choice_names: str) -> Any:
    """(Spec, MDP) for ``--model``: the spec's declared actions fix the MDP's action order."""
    from ltlshield.logic.parser import load_spec_or_formula
    from ltlshield.mdp.storm_models import load_model

    the_spec = load_spec_or_formula(spec)
    declared = tuple(getattr(the_spec, "action_props", ())) or None
    mdp = load_model(model_path, constants=constants, actions=declared, choice_names=choice_names)
    return the_spec, mdp


@click.command(name="synth")
@click.argument("spec")
@click.option(
    "--mdp",
    "mdp_path",
    type=click.Path(dir_okay=False),
    help="counts.json (or .npz) with the learned or nominal MDP.",
)
@click.option(
    "--model",
    "model_path",
    type=click.Path(dir_okay=False),
    help="A known model: PRISM (.prism/.nm/.pm), DRN (.drn) or explicit .tra (+ .lab); "
    "needs stormpy.",
)
@click.option(
    "--const",
    "constants",
    metavar="N=5,...",
    help="Values of the PRISM model's undefined constants.",
)
@click.option(
    "--choice-names",
    type=click.Choice(["labels", "index"]),
    default="labels",
    show_default=True,
    help="Actions of a --model: its choice labels, or c0, c1, ... per state (unlabelled models).",
)
@click.option(
    "--mode",
    type=click.Choice(["almost-sure", "max-risk", "threshold"]),
    help="Shield rule (default almost-sure; implied by --max-risk / --threshold).",
)
@click.option(
    "--max-risk",
    type=PROBABILITY,
    metavar="D",
    help="Allow an action iff its risk 1 - Q_H is at most D.",
)
@click.option(
    "--threshold", type=PROBABILITY, metavar="L", help="Allow an action iff Q_H >= L * V_H."
)
@click.option(
    "--horizon",
    default="10",
    show_default=True,
    metavar="H",
    help="Steps checked ahead; 'inf' for the unbounded value.",
)
@click.option(
    "--confidence",
    type=CONFIDENCE,
    metavar="C",
    help="Robust values over confidence intervals at level C.",
)
@click.option(
    "--support",
    type=click.Choice(["observed", "unknown"]),
    help="With --confidence: successors never seen are impossible (observed, the default) "
    "or possible and a violation (unknown). See docs/solver.md.",
)
@click.option(
    "-o",
    "--output",
    default="shield.json",
    show_default=True,
    type=click.Path(dir_okay=False),
    help="Where to write the shield.",
)
@click.option(
    "--dot",
    "dot_path",
    type=click.Path(dir_okay=False),
    help="Also write the automaton view as Graphviz DOT.",
)
@click.option(
    "--product-dot",
    "product_dot_path",
    type=click.Path(dir_okay=False),
    help="Also write the product view (reachable states) as Graphviz DOT.",
)
@click.option(
    "--no-support",
    is_flag=True,
    help="Leave the MDP successors out of shield.json (smaller; no product view).",
)
@click.option(
    "--strict",
    is_flag=True,
    help="Refuse spec propositions that appear in no MDP label (default: warn).",
)
@click.option("-q", "--quiet", is_flag=True, help="No summary.")
def command(
    spec: str,
    mdp_path: str | None,
    model_path: str | None,
    constants: str | None,
    choice_names: str,
    mode: str | None,
    max_risk: float | None,
    threshold: float | None,
    horizon: str,
    confidence: float | None,
    support: str | None,
    output: str,
    dot_path: str | None,
    product_dot_path: str | None,
    no_support: bool,
    strict: bool,
    quiet: bool,
) -> None:
    """Synthesize a shield from SPEC (spec file or formula) and an MDP."""  # fmt: skip
    chosen = resolve_mode(mode, max_risk, threshold)
    h = parse_horizon(horizon)
    check_model_options(mdp_path, model_path, constants, confidence, choice_names)
    if support is not None and confidence is None:
        raise click.UsageError("--support applies to robust shields: give --confidence too")
    from ltlshield.atomic import check_outputs, write_text_atomic

    # Refuse a bad path, or one naming an input, before the work, so nothing is written.
    outs = {"-o": output, "--dot": dot_path, "--product-dot": product_dot_path}
    check_outputs(outs, [spec, mdp_path, model_path])
    from ltlshield.shield.export import product_dot, shield_dot
    from ltlshield.shield.synthesis import synthesize

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        the_spec: Any = spec
        the_mdp: Any = mdp_path
        if model_path is not None:
            the_spec, the_mdp = known_model(spec, model_path, constants, choice_names)
        shield = synthesize(
            the_spec, the_mdp, mode=chosen, horizon=h, delta=max_risk, lam=threshold,
            confidence=confidence, support=support, progress=sys.stderr.isatty(), strict=strict,
        )  # fmt: skip
    for w in caught:
        click.echo(f"ltlshield: warning: {w.message}", err=True)
    # everything that can fail is built before anything is written; shield.json is written
    # by ``save`` from the byte pieces of the table's arrays (never held twice)
    texts: dict[str, str] = {}
    if dot_path:
        texts[dot_path] = shield_dot(shield)
    if product_dot_path:
        try:
            texts[product_dot_path] = product_dot(shield)
        except UserError as err:
            raise UserError(f"--product-dot: {err}") from None
    shield.save(output, support=not no_support)
    for path, text in texts.items():
        write_text_atomic(path, text)
    if not quiet:
        click.echo(summary(shield, output))
