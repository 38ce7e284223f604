"""Solver benchmark on the hard grid: values strictly between 0 and 1 almost everywhere.

The model is ``mdp/generate.pit_grid_mdp`` (independent of ``grid_mdp``): every move slips to
each side cell with probability 0.1 and falls into an absorbing pit with probability 0.01,
2 % hazard cells, 2 % shelters where ``stay`` is safe; the monitor is bench_solver's
``G !crash & G !(hazard & X hazard & X X hazard)``. Graph analysis decides only the shelters
(value 1) and the pit (value 0); every other state is iterated.

For each size, in one process: our times for the almost-sure region, V_H for H = 10 and 100
and the unbounded value (library default: sound, 1e-10 absolute; and with tol = 1e-6
absolute, still sound, at Storm's default precision), wall and CPU time (best of
``--repeat``), then Storm's on the *same product
exported as DRN* (``solve/storm.product_to_drn``, read with ``stormpy.build_model_from_drn``)
with stormpy's default environment (topological min-max method, precision 1e-6 relative,
not sound) -- and, with ``--storm-sound``, Storm's sound environment at 1e-6 absolute.
Ratios are ours / Storm (goal: <= 0.5 for the finite horizons and the unbounded value);
the largest difference between our values and Storm's over all states is printed too.
The unbounded rows run the default solver (on these sizes: modified policy iteration inside
optimistic value iteration, ``solve/policy_chain.py``, with the compiled kernels of
``ltlshield/_kernels.c`` when they are built); ``unb. numpy`` the same solver with the kernels
turned off (``solve/native.disabled()``: its numpy/scipy paths); the ``unb. sweeps`` rows the
same bounds by the previous method, Gauss-Seidel sweeps over all actions
(``solve/layout.py``), for a before/after from one run.

    python benchmarks/bench_hard.py                    # 10^5 and 10^6 cells
    python benchmarks/bench_hard.py --sizes 1e5 --repeat 3 --storm-sound
"""

from __future__ import annotations

import argparse
import functools
import gc
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

from bench_solver import monitor

import ltlshield.solve.values as values_mod
from ltlshield.mdp.generate import pit_grid_mdp
from ltlshield.product import ProductMDP, build_product
from ltlshield.solve import almost_sure_region, native, safety_values
from ltlshield.solve.storm import product_to_drn

GOAL = 0.5
TASKS = ("almost-sure", "H=10", "H=100", "unbounded", "unbounded 1e-6", "unb. numpy",
         "unb. sweeps", "unb. sweeps 1e-6")  # fmt: skip
STORM_TASK = {"unbounded 1e-6": "unbounded", "unb. numpy": "unbounded",
              "unb. sweeps": "unbounded", "unb. sweeps 1e-6": "unbounded"}  # fmt: skip


def best(fn: Callable[[], Any], repeat: int) -> tuple[float, Any]:
    """Minimum wall time of ``repeat`` calls (the machine is shared) and the last result; the
    minimum CPU time of this process over the same calls goes to ``CPU[id(fn)]``."""
    t_best, c_best, out = math.inf, math.inf, None
    for _ in range(repeat):
        out = None
        gc.collect()
        c = time.process_time()
        t = time.perf_counter()
        out = fn()
        t_best = min(t_best, time.perf_counter() - t)
        c_best = min(c_best, time.process_time() - c)
    LAST_CPU[0] = c_best
    return t_best, out


LAST_CPU = [0.0]  # CPU seconds of the last ``best`` call (both sides run in this process)


def ours(product: ProductMDP, repeat: int) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    times: dict[str, float] = {}
    values: dict[str, np.ndarray] = {}
    times["almost-sure"], w = best(lambda: almost_sure_region(product), repeat)
    CPU["ours", "almost-sure"] = LAST_CPU[0]
    values["almost-sure"] = w
    for task, h, tol in (("H=10", 10, 0.0), ("H=100", 100, 0.0), ("unbounded", None, 1e-10),
                         ("unbounded 1e-6", None, 1e-6)):  # fmt: skip
        times[task], r = best(functools.partial(safety_values, product, h, tol=tol), repeat)
        CPU["ours", task] = LAST_CPU[0]
        values[task] = r.V
    with native.disabled():  # the same solver on its numpy paths (no compiled kernels)
        times["unb. numpy"], r = best(lambda: safety_values(product, None), repeat)
        CPU["ours", "unb. numpy"] = LAST_CPU[0]
        values["unb. numpy"] = r.V
    default = values_mod.POLICY_CHAIN_MIN_TRANSITIONS
    values_mod.POLICY_CHAIN_MIN_TRANSITIONS = 2**62  # the Gauss-Seidel sweeps over all actions
    try:
        for task, tol in (("unb. sweeps", 1e-10), ("unb. sweeps 1e-6", 1e-6)):
            times[task], r = best(functools.partial(safety_values, product, None, tol=tol), repeat)
            CPU["ours", task] = LAST_CPU[0]
            values[task] = r.V
    finally:
        values_mod.POLICY_CHAIN_MIN_TRANSITIONS = default
    return times, values


CPU: dict[tuple[str, str], float] = {}  # (side, task) -> best CPU seconds


def storm(
    product: ProductMDP, repeat: int, sound: bool
) -> tuple[dict[str, float], dict[str, np.ndarray], float]:
    """Storm's times and values on the product read back from our DRN export."""
    import stormpy

    from ltlshield.solve.storm import storm_environment

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "product.drn")
        with open(path, "w", encoding="utf-8") as f:
            f.write(product_to_drn(product))
        t = time.perf_counter()
        model = stormpy.build_model_from_drn(path)
        load = time.perf_counter() - t
    env = storm_environment(1e-6) if sound else stormpy.Environment()
    times: dict[str, float] = {}
    values: dict[str, np.ndarray] = {}
    prop = stormpy.parse_properties('Pmin=? [F "bad"]')[0]
    times["almost-sure"], (prob0, _) = best(
        lambda: stormpy.analysis.compute_prob01_states(model, prop), repeat
    )
    CPU["Storm", "almost-sure"] = LAST_CPU[0]
    values["almost-sure"] = np.array([prob0.get(i) for i in range(product.n_states)])
    for task, bound in (("H=10", "<=11"), ("H=100", "<=101"), ("unbounded", "")):
        p = stormpy.parse_properties(f'Pmin=? [F{bound} "bad"]')[0]
        times[task], res = best(
            functools.partial(
                stormpy.model_checking, model, p, only_initial_states=False, environment=env
            ),
            repeat,
        )
        CPU["Storm", task] = LAST_CPU[0]
        values[task] = 1.0 - np.asarray(res.get_value_vector())[: product.n_states]
    for task, same in STORM_TASK.items():
        times[task], values[task] = times[same], values[same]
        CPU["Storm", task] = CPU["Storm", same]
    return times, values, load


def run(n_cells: int, repeat: int, with_storm: bool, sound: bool) -> None:
    side = max(2, round(math.sqrt(n_cells)))
    mdp = pit_grid_mdp(side, side, seed=1)
    t = time.perf_counter()
    product = build_product(monitor(), mdp)
    t_prod = time.perf_counter() - t
    o_times, o_vals = ours(product, repeat)
    v = o_vals["unbounded"]
    inner = float(np.mean((v > 1e-9) & (v < 1 - 1e-9)))
    print(
        f"\n{mdp.n_states} MDP states, {product.n_states} product states, "
        f"{product.n_transitions} product transitions (product built in {t_prod:.2f} s); "
        f"{100 * inner:.1f} % of the states have an unbounded value in (1e-9, 1 - 1e-9)",
        flush=True,
    )
    s_times: dict[str, float] = {}
    s_vals: dict[str, np.ndarray] = {}
    if with_storm:
        s_times, s_vals, load = storm(product, repeat, sound)
        print(f"Storm read the DRN export in {load:.2f} s", flush=True)
    print(
        f"{'task':<16}{'ours s':>9}{'Storm s':>9}{'ratio':>7}  {'goal':<8}{'max |diff|':>11}"
        f"{'cpu ratio':>10}"
    )
    for task in TASKS:
        line = f"{task:<16}{o_times[task]:>9.3f}"
        if task in s_times:
            ratio = o_times[task] / s_times[task]
            if task == "almost-sure":
                diff = float(np.count_nonzero(o_vals[task] != s_vals[task].astype(bool)))
                goal = "-"
            else:
                diff = float(np.abs(o_vals[task] - s_vals[task]).max())
                goal = "ok" if ratio <= GOAL else "MISSED"
            line += f"{s_times[task]:>9.3f}{ratio:>7.2f}  {goal:<8}{diff:>11.2g}"
            line += f"{CPU['ours', task] / max(CPU['Storm', task], 1e-9):>10.2f}"
        print(line, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="*", type=float, default=[1e5, 1e6])
    parser.add_argument("--repeat", type=int, default=2, help="best of N runs per task")
    parser.add_argument("--no-storm", action="store_true")
    parser.add_argument("--storm-sound", action="store_true", help="Storm's sound environment")
    args = parser.parse_args()
    try:
        import stormpy  # noqa: F401

        with_storm = not args.no_storm
    except ImportError:
        with_storm = False
    print(
        "Precision: ours 'H=k' exact Jacobi iterates (float64); 'unbounded' sound optimistic"
        " value iteration, |V - value| <= 1e-10 (library default); 'unbounded 1e-6' the same"
        " with tol = 1e-6 (both by modified policy iteration, compiled kernels "
        + ("built" if native.kernels() is not None else "NOT built")
        + "); 'unb. numpy' the first without the kernels; 'unb. sweeps' the same bounds"
        " by Gauss-Seidel sweeps over all actions (the solver before). Storm: "
        + (
            "sound environment, 1e-6 absolute."
            if args.storm_sound
            else "stormpy default environment (min-max method topological, precision 1e-6"
            " relative, not sound); its rows below 'unbounded' repeat 'unbounded'."
        )
        + f" Almost-sure: diff = states where the regions differ. Best of {args.repeat} runs"
        " per task, one process, shared 2-core machine; 'cpu ratio': the same ratio of the"
        " best CPU times of this process (robust against waiting for a core under load)."
    )
    for n in args.sizes:
        run(int(n), max(1, args.repeat), with_storm, args.storm_sound)
        print("load average (1, 5, 15 min): {:.1f} {:.1f} {:.1f}".format(*os.getloadavg()))


if __name__ == "__main__":
    main()
