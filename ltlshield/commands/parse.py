"""``ltlshield parse FILE|FORMULA [--json]``: each safety formula normalized and classified.

Prints, per ``safety`` line, the formula as written (macros expanded), its normal form (the
NNF with bounded operators expanded, simplified: what the translator consumes), its Spot class
and its propositions split into state and action; then the conjoined specification. A spec
outside the safety fragment is printed too, then refused (exit status 2, the reason on stderr).
"""

from __future__ import annotations

import json
from typing import Any

import click


def _props(
    names: frozenset[str], state: tuple[str, ...], action: tuple[str, ...]
) -> dict[str, list[str]]:
    return {
        "state": [p for p in state if p in names],
        "action": [p for p in action if p in names],
        "undeclared": sorted(names - set(state) - set(action)),
    }


def _entry(
    name: str, formula: Any, state: tuple[str, ...], action: tuple[str, ...]
) -> dict[str, Any]:
    from ltlshield.logic.classify import safety_verdict

    verdict = safety_verdict(formula)
    return {
        "name": name,
        "formula": str(formula),
        "normalized": str(verdict.formula),
        "class": verdict.klass,
        "safety": verdict.ok,
        "reason": verdict.reason,
        "props": _props(formula.atomic_propositions(), state, action),
    }


def report(spec: Any) -> dict[str, Any]:
    """The JSON-ready summary of a parsed Spec (what ``--json`` prints)."""
    state, action = spec.state_props, spec.action_props
    lines = [_entry(name, f, state, action) for name, f in spec.safety]
    ranks = getattr(spec, "priorities", ()) or (1,) * len(lines)
    for line, rank in zip(lines, ranks, strict=True):
        line["priority"] = rank
    rep: dict[str, Any] = {
        "source": spec.source,
        "state_props": list(state),
        "action_props": list(action),
        "defines": {name: str(f) for name, f in spec.defines},
        "safety": lines,
        "spec": _entry("", spec.formula, state, action),
    }
    levels = getattr(spec, "levels", ())
    if len(levels) > 1:  # prioritized lines: the shield keeps level 1 first (lexicographic)
        rep["levels"] = [
            {"priority": lv.priority, "names": list(lv.names), "formula": str(lv.formula)}
            for lv in levels
        ]
    return rep


def _prop_text(props: dict[str, list[str]]) -> str:
    parts = []
    for kind in ("state", "action", "undeclared"):
        if props[kind]:
            parts.append(f"{kind} {', '.join(props[kind])}")
    return "; ".join(parts) if parts else "none"


def _human(rep: dict[str, Any]) -> str:
    out = [f"source: {rep['source']}"]
    if rep["state_props"] or rep["action_props"]:
        state = ", ".join(rep["state_props"]) or "-"
        action = ", ".join(rep["action_props"]) or "-"
        out.append(f"declared: state {state}; action {action}")
    for name, body in rep["defines"].items():
        out.append(f"define {name} = {body}")
    entries = rep["safety"] if len(rep["safety"]) > 1 else []
    for i, e in enumerate(entries, 1):
        rank = f"[{e['priority']}]" if rep.get("levels") else ""
        out.append(f"safety{rank} {e['name'] or '#' + str(i)}: {e['formula']}")
        out.append(f"  normalized:   {e['normalized']}")
        out.append(f"  class:        {e['class']}")
        out.append(f"  propositions: {_prop_text(e['props'])}")
    for lv in rep.get("levels", []):
        names = ", ".join(n or "(unnamed)" for n in lv["names"])
        out.append(f"priority {lv['priority']} ({names}): {lv['formula']}")
    e = rep["spec"]
    out.append(f"spec: {e['formula']}" + ("  (all levels conjoined)" if rep.get("levels") else ""))
    out.append(f"  normalized:   {e['normalized']}")
    out.append(f"  class:        {e['class']}" + ("" if e["safety"] else "  (not shieldable)"))
    out.append(f"  propositions: {_prop_text(e['props'])}")
    return "\n".join(out) + "\n"


@click.command(name="parse")
@click.argument("spec", metavar="FILE|FORMULA")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
def command(spec: str, as_json: bool) -> None:
    """Parse a spec file or formula; print it normalized, classified, with its propositions."""
    from ltlshield.errors import NotSafetyError
    from ltlshield.logic.parser import load_spec_or_formula

    parsed = load_spec_or_formula(spec)
    rep = report(parsed)
    click.echo(json.dumps(rep, indent=1) + "\n" if as_json else _human(rep), nl=False)
    bad = [e for e in rep["safety"] if not e["safety"]]
    if bad:
        e = bad[0]
        where = f"safety line {e['name']!r}" if e["name"] else parsed.source
        raise NotSafetyError(f"{where}: {e['reason']}")
