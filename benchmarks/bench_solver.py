"""Solver benchmark: slippery grid MDPs with a per-step crash probability, 10^3 .. 10^6 states.

For each size: the times of building the product with a 3-state monitor (G !crash and never
three hazard steps in a row), the almost-sure region, V_H for H = 10 and H = 100, and the
unbounded value; peak memory of our side (tracemalloc: numpy's allocations) per product
transition; and, when stormpy is installed, Storm's times on the same product MDP (with the
absorbing "bad" state) in the same run, with the ratio ours / Storm.

    python benchmarks/bench_solver.py                 # 10^3, 10^4, 10^5, 10^6
    python benchmarks/bench_solver.py --sizes 1e3 1e5  # a subset
"""

from __future__ import annotations

import argparse
import gc
import math
import time
import tracemalloc
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from ltlshield.automata.safety import Edge, SafetyAutomaton
from ltlshield.mdp.generate import grid_mdp
from ltlshield.product import build_product
from ltlshield.solve import almost_sure_region, safety_values

TASKS = ("product", "almost-sure", "H=10", "H=100", "unbounded")


def monitor() -> SafetyAutomaton:
    """G !crash & G !(hazard & X hazard & X X hazard): q counts consecutive hazard steps."""
    free = ((0, False), (1, False))
    haz = ((0, True), (1, False))
    edges = (
        Edge(0, (free,), 0), Edge(0, (haz,), 1), Edge(1, (free,), 0),
        Edge(1, (haz,), 2), Edge(2, (free,), 0),
    )  # fmt: skip
    spec = "G !crash & G !(hazard & X hazard & X X hazard)"
    return SafetyAutomaton(("hazard", "crash"), 3, 0, edges, formula=spec)


REPEAT = 2  # best of REPEAT runs per task: the machine is shared, minima are the stable figure


def timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    best, out = math.inf, None
    for _ in range(REPEAT):
        out = None  # free the previous result first: memory is measured too
        gc.collect()
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def storm_times(product: Any) -> dict[str, float]:
    """Storm's times for the same questions on the product with the absorbing "bad" state."""
    import stormpy

    from ltlshield.solve.storm import to_storm

    model = to_storm(product)
    out: dict[str, float] = {}

    def prob01(prop: Any) -> Any:
        return stormpy.analysis.compute_prob01_states(model, prop)

    def check(prop: Any) -> Any:
        return stormpy.model_checking(model, prop, only_initial_states=False)

    props = {
        "almost-sure": None,
        "H=10": 'Pmin=? [F<=11 "bad"]',
        "H=100": 'Pmin=? [F<=101 "bad"]',
        "unbounded": 'Pmin=? [F "bad"]',
    }
    for task, text in props.items():  # Storm's default precision is 1e-6 (relative)
        if text is None:
            prop = stormpy.parse_properties('Pmin=? [F "bad"]')[0]
            out[task], _ = timed(partial(prob01, prop))
        else:
            prop = stormpy.parse_properties(text)[0]
            out[task], _ = timed(partial(check, prop))
    return out


def run(n_cells: int, with_storm: bool) -> dict[str, Any]:
    side = max(2, round(math.sqrt(n_cells)))
    mdp = grid_mdp(side, side, slip=0.1, crash=0.001, seed=1)
    aut = monitor()
    gc.collect()
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    ours: dict[str, float] = {}
    ours["product"], product = timed(lambda: build_product(aut, mdp))
    ours["almost-sure"], _ = timed(lambda: almost_sure_region(product))
    ours["H=10"], _ = timed(lambda: safety_values(product, 10))
    ours["H=100"], h100 = timed(lambda: safety_values(product, 100))
    ours["unbounded"], unb = timed(lambda: safety_values(product, None))
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    mdp_bytes = mdp.row_ptr.nbytes + mdp.succ.nbytes + mdp.prob.nbytes + mdp.known.nbytes
    row = {
        "mdp_states": mdp.n_states,
        "mdp_transitions": mdp.n_transitions,
        "states": product.n_states,
        "transitions": product.n_transitions,
        "ours": ours,
        "bytes_per_transition": (peak + mdp_bytes) / product.n_transitions,
        "iterations": (h100.iterations, unb.iterations),
        "v0": (float(h100.V[product.initial]), float(unb.V[product.initial])),
    }
    if with_storm:
        row["storm"] = storm_times(product)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="*", type=float, default=[1e3, 1e4, 1e5, 1e6])
    parser.add_argument("--no-storm", action="store_true")
    parser.add_argument("--repeat", type=int, default=REPEAT, help="best of N runs per task")
    args = parser.parse_args()
    globals()["REPEAT"] = max(1, args.repeat)
    try:
        import stormpy  # noqa: F401

        with_storm = not args.no_storm
    except ImportError:
        with_storm = False
    head = f"{'MDP states':>10} {'prod states':>11} {'prod trans':>11} {'B/trans':>7}"
    print(head + "".join(f" {t:>22}" for t in TASKS))
    print(" " * len(head) + "".join(f" {'ours s / Storm s = ratio':>22}" for _ in TASKS))
    for n in args.sizes:
        r = run(int(n), with_storm)
        cells = []
        for t in TASKS:
            ours = r["ours"][t]
            storm = r.get("storm", {}).get(t)
            if storm:
                cells.append(f"{ours:6.3f}/{storm:6.3f}={ours / storm:5.2f}")
            else:
                cells.append(f"{ours:8.3f}")
        print(
            f"{r['mdp_states']:>10} {r['states']:>11} {r['transitions']:>11} "
            f"{r['bytes_per_transition']:>7.1f}" + "".join(f" {c:>22}" for c in cells),
            flush=True,
        )
        print(
            f"{'':>10} iterations H=100: {r['iterations'][0]}, unbounded: {r['iterations'][1]}; "
            f"V(initial) H=100 {r['v0'][0]:.6f}, unbounded {r['v0'][1]:.6f}",
            flush=True,
        )
    if with_storm:
        print(
            "Storm: almost-sure = prob0 of Pmin [F bad]; H=k = Pmin [F<=k+1 bad]; unbounded ="
            " Pmin [F bad]; stormpy's default (sound) environment, precision 1e-6 relative."
            " Ours: unbounded within 1e-10 absolute (the library default). Best of"
            f" {REPEAT} runs per task."
        )
    np.set_printoptions()


if __name__ == "__main__":
    main()
