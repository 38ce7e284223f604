"""Side by side with Storm on peers' own models: stormpy's MDP examples and a slippery grid.

For each model: read it with ``load_model`` (Storm builds it, we convert it), synthesize a
shield for a bounded-safety spec (horizon H), and compare the values with Storm's on

* **our product** (``solve/storm.py``: the product plus an absorbing ``bad`` state):
  V_H = 1 - Pmin=? [F<=H+1 "bad"] on every product state (the largest difference is shown);
* **Storm's own model**: the shield's value at the initial state against the PCTL property
  that says the same on the model Storm built from the PRISM file itself (no ltlshield code
  involved): 1 - Pmin=? [F<=H "p"] for ``G !p``, Pmax=? [F<=K "p"] for ``F[0..K] p`` and
  Pmax=? [!"h" U<=K "g"] for ``G !h & F[0..K] g`` (the grid's goal corner is safe forever).

Times: Storm's build of the PRISM model, our conversion (``load_model`` minus the build),
our synthesis (product, solve, rule, table), and Storm's check of the same product (matrix
build + bounded Pmin). One run on a shared 2-core machine.

    python benchmarks/bench_models.py                 # all models
    python benchmarks/bench_models.py --quick         # the small ones only
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ltlshield.mdp.storm_models import load_model
from ltlshield.shield.synthesis import solver_state, synthesize
from ltlshield.solve.storm import storm_environment, storm_values, to_storm

ROOT = Path(__file__).resolve().parent.parent
GRID = str(ROOT / "specs" / "slippery-grid.prism")


@dataclass(frozen=True)
class Case:
    """One model, its constants, the spec and horizon, and a PCTL property whose value Storm
    computes on its own model and which equals V_H at the initial state (``1 - value`` when
    ``complement``); None when the spec has no such one-formula form."""

    name: str
    path: str
    spec: str
    horizon: int
    constants: str | None = None
    choice_names: str = "labels"
    direct: str | None = None
    complement: bool = False
    big: bool = False


def storm_file(name: str) -> str:
    import stormpy.examples.files as files

    return str(Path(files.testfile_dir) / "mdp" / name)


def never(prop: str, h: int) -> tuple[str, int, str, bool]:
    """``G !p`` checked over H steps: V_H = 1 - Pmin=? [F<=H "p"]."""
    return f"G !{prop}", h, f'Pmin=? [F<={h} "{prop}"]', True


def within(prop: str, k: int) -> tuple[str, int, str, bool]:
    """``F[0..K] p`` (a bounded guarantee is a safety property): V_K = Pmax=? [F<=K "p"]."""
    return f"F[0..{k}] {prop}", k, f'Pmax=? [F<={k} "{prop}"]', False


def reach_avoid(avoid: str, goal: str, k: int) -> tuple[str, int, str, bool]:
    """``G !avoid & F[0..K] goal`` (goal absorbing-safe): V_K = Pmax=? [!avoid U<=K goal]."""
    return f"G !{avoid} & F[0..{k}] {goal}", k, f'Pmax=? [!"{avoid}" U<={k} "{goal}"]', False


def case(name: str, path: str, form: tuple[str, int, str, bool], **kw: Any) -> Case:
    spec, h, direct, complement = form
    return Case(name, path, spec, h, direct=direct, complement=complement, **kw)


def cases() -> list[Case]:
    idx: dict[str, Any] = {"choice_names": "index"}
    g8: dict[str, Any]
    g30: dict[str, Any]
    g100: dict[str, Any]
    g8, g30, g100 = (
        {"constants": "W=8,H=8"},
        {"constants": "W=30,H=30"},
        {"constants": "W=100,H=100"},
    )
    return [
        case("coin2-2 (consensus)", storm_file("coin2-2.nm"), within("finished", 40), **idx),
        case("two_dice", storm_file("two_dice.nm"), never("seven", 10), **idx),
        case("die_selection", storm_file("die_selection.nm"), within("six", 4), **idx),
        case("slipgrid", storm_file("slipgrid.nm"), within("goal", 7)),
        case("csma2-2", storm_file("csma2-2.nm"), never("collision_max_backoff", 60), **idx),
        case("leader4", storm_file("leader4.nm"), within("elected", 30), **idx),
        case("firewire (delay=3)", storm_file("firewire.nm"), within("elected", 150),
             constants="delay=3,fast=0.5", **idx),
        case("slippery-grid 8x8", GRID, reach_avoid("hole", "goal", 20), **g8),
        Case("slippery-grid 8x8, ice", GRID, "G !hole & G !(ice & X ice & X X ice)", 20, **g8),
        case("slippery-grid 30x30", GRID, reach_avoid("hole", "goal", 80), **g30),
        case("slippery-grid 100x100", GRID, never("hole", 100), big=True, **g100),
        Case("slippery-grid 300x300, ice", GRID, "G !hole & G !(ice & X ice & X X ice)", 100,
             constants="W=300,H=300", big=True),
    ]  # fmt: skip


def storm_build(case: Case) -> tuple[float, Any]:
    """Storm's own build of the model (as ``load_model`` does it), timed."""
    import stormpy

    t = time.perf_counter()
    if case.path.endswith(".drn"):
        model = stormpy.build_model_from_drn(case.path)
    else:
        program = stormpy.parse_prism_program(case.path)
        if case.constants:
            program, _ = stormpy.instantiate_constants(program, case.constants)
        model = stormpy.build_model(program)
    return time.perf_counter() - t, model


def storm_direct(model: Any, case: Case) -> tuple[float, float]:
    """Storm's value of ``case.direct`` at the initial state of its own model, and the time."""
    import stormpy

    formula = stormpy.parse_properties(case.direct)[0]
    t = time.perf_counter()
    result = stormpy.model_checking(model, formula, only_initial_states=False)
    elapsed = time.perf_counter() - t
    value = float(result.get_value_vector()[int(model.initial_states[0])])
    return (1.0 - value if case.complement else value), elapsed


def run(case: Case) -> dict[str, Any]:
    t_build, storm_model = storm_build(case)
    t = time.perf_counter()
    mdp = load_model(case.path, constants=case.constants, choice_names=case.choice_names)
    t_load = time.perf_counter() - t
    t = time.perf_counter()
    shield = synthesize(case.spec, mdp, mode="max-risk", delta=0.05, horizon=case.horizon)
    t_synth = time.perf_counter() - t
    state = solver_state(shield)
    assert state is not None and state.product is not None
    product = state.product
    t = time.perf_counter()
    sm = to_storm(product)
    theirs = storm_values(sm, case.horizon, storm_environment(1e-12))
    t_storm = time.perf_counter() - t
    ours = state.V
    row: dict[str, Any] = {
        "model": case.name,
        "spec": case.spec,
        "H": case.horizon,
        "states": mdp.n_states,
        "transitions": mdp.n_transitions,
        "product": product.n_states,
        "V_init": float(ours[int(product.initial)]),
        "max_diff": float(np.max(np.abs(ours - theirs))),
        "strict": int(np.count_nonzero((ours > 1e-12) & (ours < 1 - 1e-12))),
        "storm_build": t_build,
        "convert": max(t_load - t_build, 0.0),
        "synth": t_synth,
        "storm_check": t_storm,
    }
    if case.direct is not None:
        direct, t_direct = storm_direct(storm_model, case)
        row["storm_direct"] = direct
        row["direct_diff"] = abs(direct - row["V_init"])
        row["storm_direct_check"] = t_direct
    return row


def table(rows: list[dict[str, Any]]) -> str:
    head = (
        "| model | spec | H | MDP states / transitions | product states (0 < V < 1) "
        "| V_H(init), ours | Storm on its own model | max abs. diff. vs Storm on our "
        "product | Storm build | our conversion | our synthesis | Storm check (our product) |"
    )
    lines = [head, "|" + "---|" * 12]
    for r in rows:
        direct = f"{r['storm_direct']:.6f}" if "storm_direct" in r else "—"
        lines.append(
            f"| {r['model']} | `{r['spec']}` | {r['H']} | {r['states']} / {r['transitions']} "
            f"| {r['product']} ({r['strict']}) | {r['V_init']:.6f} | {direct} "
            f"| {r['max_diff']:.1e} "
            f"| {r['storm_build']:.3f} s | {r['convert']:.3f} s | {r['synth']:.3f} s "
            f"| {r['storm_check']:.3f} s |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="Skip the large grids.")
    args = parser.parse_args()
    rows = [run(c) for c in cases() if not (args.quick and c.big)]
    print(table(rows))


if __name__ == "__main__":
    main()
