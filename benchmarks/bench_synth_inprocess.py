"""The whole synthesis in one process against Storm's model checking of the same product.

Issue 14's goal: counts -> shield table (estimate, product, solve, rule, table: a
``ShieldTable`` ready to step, no file written) in at most Storm's model-checking time on the
same product, with the table build a fraction of the solve. The model is the hard grid
``mdp/generate.pit_grid_mdp`` (see bench_hard.py) given as in-memory counts (each probability
times 1000, at least 1: bench_synth_e2e.py's counts), the spec ``G !crash & G !(hazard & X hazard
& X X hazard)`` with ``--max-risk 0.1``, H = 10 and unbounded. Per size and horizon: one
``Synthesizer.run`` (stages from its ``stats["timings"]``; "stats" is the rest of the call: the
reachability and counts of ``stats``), then what stepping pays once on top ("index": the
runtime's per-automaton-state index {MDP state name: product state}, built after a row's
first few lookups, here for every row by ``ShieldTable.build_index``; per-state entries are
compiled on first visit, ~1 µs each, not counted), then Storm on the synthesis's own product
exported as DRN (``solve/storm.product_to_drn``; stormpy's default environment; Storm's time is
its ``model_checking`` call only, reading the DRN is not counted). One run each, shared machine.

    python benchmarks/bench_synth_inprocess.py                 # 10^5 and 10^6 cells
    python benchmarks/bench_synth_inprocess.py --sizes 1e5 --no-storm
    python benchmarks/bench_synth_inprocess.py --cpu-stages --repeat 3   # CPU per stage, min of 3

``--cpu-stages`` prints each stage's process (CPU) time instead of its wall time (the stage
timer is wrapped here, so it also runs against an older tree on PYTHONPATH: before/after
figures with one script); ``--repeat N`` keeps each column's minimum over N runs.
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from ltlshield.mdp.counts_value import Counts
from ltlshield.mdp.generate import pit_grid_mdp
from ltlshield.product import ProductMDP
from ltlshield.shield.rule import Rule
from ltlshield.shield.synthesis import Synthesizer

SPEC = "state hazard, crash\nsafety pit: G !crash & G !(hazard & X hazard & X X hazard)\n"
STAGES = ("mdp", "product", "solve", "rule", "table")
HORIZONS: tuple[int | None, ...] = (10, None)


def grid_counts(n_cells: int) -> Counts:
    """The hard grid of ``n_cells`` cells as counts (probability x 1000, at least 1)."""
    side = max(2, round(math.sqrt(n_cells)))
    mdp = pit_grid_mdp(side, side, seed=1)
    row = np.repeat(np.arange(mdp.n_states * mdp.n_actions), np.diff(mdp.row_ptr))
    count = np.maximum(1, np.round(mdp.prob * 1000)).astype(np.int64)
    empty = np.zeros(0, dtype=np.int64)
    return Counts(
        mdp.states, mdp.actions, mdp.initial, mdp.label_sets, mdp.label_of,
        row, mdp.succ, count, empty, empty.astype(np.int32), np.zeros(0),
    )  # fmt: skip


STAGE_CPU: dict[str, float] = {}  # --cpu-stages: process time of each stage of the last run


def time_stage_cpu() -> None:
    """Wrap the synthesis stage timer so that it also records each stage's process time."""
    from ltlshield.shield import stages as stage_module

    timer = stage_module._Stages.stage

    @contextmanager
    def stage(self: Any, name: str) -> Iterator[None]:
        start = time.process_time()
        with timer(self, name):
            yield
        STAGE_CPU[name] = time.process_time() - start

    stage_module._Stages.stage = stage  # type: ignore[method-assign,assignment]


def synthesize_once(counts: Counts, horizon: int | None) -> tuple[float, dict[str, float], Any]:
    """Wall time of one cold ``Synthesizer.run``, its stage timings (CPU with --cpu-stages;
    and "index": the row indices stepping builds on first use, every row's), and the product."""
    synth = Synthesizer(SPEC, Rule.max_risk(0.1, horizon=horizon))
    gc.collect()
    STAGE_CPU.clear()
    t, cpu = time.perf_counter(), time.process_time()
    table = synth.run(counts, warm=False)
    wall = time.perf_counter() - t
    stages = {k: float(table.stats["timings"].get(k, 0.0)) for k in STAGES}
    stages["stats"] = max(0.0, wall - sum(stages.values()))
    stages["cpu"] = time.process_time() - cpu
    if STAGE_CPU:
        stages.update({k: STAGE_CPU.get(k, 0.0) for k in STAGES})
        stages["stats"] = max(0.0, stages["cpu"] - sum(stages[k] for k in STAGES))
    t = time.perf_counter()
    table.cursor()  # the initial state's entry
    table.build_index()  # every row's index (stepping builds them on demand)
    stages["index"] = time.perf_counter() - t
    assert synth.state is not None
    return wall, stages, synth.state.product


def storm_check(product: ProductMDP, horizon: int | None) -> tuple[float, float]:
    """Storm's model-checking time of Pmin [F<=H+1 "bad"] (unbounded: F "bad"): wall and CPU
    (process time: on a shared machine the fairer comparison, as ours is taken alike)."""
    import stormpy

    from ltlshield.solve.storm import product_to_drn

    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "product.drn")
        with open(path, "w", encoding="utf-8") as f:
            f.write(product_to_drn(product))
        model = stormpy.build_model_from_drn(path)
    bound = "" if horizon is None else f"<={horizon + 1}"
    prop = stormpy.parse_properties(f'Pmin=? [F{bound} "bad"]')[0]
    gc.collect()
    t, cpu = time.perf_counter(), time.process_time()
    stormpy.model_checking(model, prop, only_initial_states=False)
    return time.perf_counter() - t, time.process_time() - cpu


def best_of(
    counts: Counts, horizon: int | None, repeat: int
) -> tuple[float, dict[str, float], Any]:
    """``synthesize_once`` ``repeat`` times: each figure's minimum, the last product."""
    wall, stages, product = synthesize_once(counts, horizon)
    for _ in range(repeat - 1):
        del product
        w, more, product = synthesize_once(counts, horizon)
        wall = min(wall, w)
        stages = {k: min(v, more[k]) for k, v in stages.items()}
    return wall, stages, product


def run(n_cells: int, with_storm: bool, repeat: int = 1) -> None:
    counts = grid_counts(n_cells)
    for horizon in HORIZONS:
        wall, stages, product = best_of(counts, horizon, repeat)
        name = "unbounded" if horizon is None else f"H={horizon}"
        head = f"{counts.n_states:>9} {product.n_states:>9} {product.n_transitions:>10} {name:>9}"
        cells = "".join(f" {stages[k]:>7.3f}" for k in (*STAGES, "stats"))
        line = f"{head}{cells} {wall:>7.3f} {stages['table'] / stages['solve']:>6.2f}"
        line += f" {stages['index']:>7.3f}"
        if with_storm:
            storm, storm_cpu = storm_check(product, horizon)
            ready = wall + stages["index"]
            line += f" {storm:>7.3f} {wall / storm:>6.2f} {ready / storm:>6.2f}"
            line += f" {stages['cpu']:>7.3f} {storm_cpu:>7.3f} {stages['cpu'] / storm_cpu:>6.2f}"
        print(line, flush=True)
        del product


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="*", type=float, default=[1e5, 1e6])
    parser.add_argument("--no-storm", action="store_true")
    parser.add_argument("--cpu-stages", action="store_true", help="stage columns in CPU time")
    parser.add_argument("--repeat", type=int, default=1, help="minimum of N runs per figure")
    args = parser.parse_args()
    if args.cpu_stages:
        time_stage_cpu()
    try:
        import stormpy  # noqa: F401

        with_storm = not args.no_storm
    except ImportError:
        with_storm = False
    # large products use scipy.sparse in every stage, and csgraph for the reachability of
    # stats (shield/reach.py): imported first, out of the figures
    import scipy.sparse.csgraph  # noqa: F401

    synthesize_once(grid_counts(100), 10)  # imports and first calls out of the figures
    cols = (*STAGES, "stats")
    print(
        f"{'MDP st.':>9} {'prod st.':>9} {'prod tr.':>10} {'horizon':>9}"
        + "".join(f" {c:>7}" for c in cols)
        + f" {'whole':>7} {'tb/sv':>6} {'index':>7}"
        + (
            f" {'Storm':>7} {'ratio':>6} {'+index':>6} {'cpu':>7} {'St.cpu':>7} {'ratio':>6}"
            if with_storm
            else ""
        )
    )
    for n in args.sizes:
        run(int(n), with_storm, max(1, args.repeat))
    print(
        f"Seconds, {f'the minimum of {args.repeat} runs' if args.repeat > 1 else 'one run'}"
        f" each{'; stage columns in CPU time (whole and index: wall)' if args.cpu_stages else ''}."
        " mdp = counts -> MDP estimate; whole = the Synthesizer.run call;"
        " tb/sv = table / solve; index = the runtime's row indices, built on demand by"
        " stepping (every row here); Storm = its model_checking of the same product (default"
        " environment, 1e-6 relative); ratio = whole / Storm (goal <= 1); +index = (whole +"
        " index) / Storm; cpu, St.cpu = process time of the Synthesizer.run call and of Storm's"
        " check, ratio of the two (the load-robust comparison on a shared machine)."
    )


if __name__ == "__main__":
    main()
