"""Product build benchmark (issue 14: <= 1 s at 10^6 MDP states, <= 64 B per transition).

Both grids of the solver benchmarks at each size: bench_solver's kind grid
(``grid_mdp(slip=0.1, crash=0.001)``) and bench_hard's pit grid (``pit_grid_mdp``), with the
3-state monitor of ``G !crash & G !(hazard & X hazard & X X hazard)`` and ``restarts=True``
(what synthesis builds). Per model: the wall and CPU time of one ``build_product`` call (after
one warm-up call on the same model, so page-cache and import effects are out) with the
compiled ``product_rows`` synthesis passes (``kernel=native.kernels()``; the numpy path when
the extension is not built) and by the numpy path alone, and the peak of numpy allocations
during the numpy path's build (tracemalloc; the kernel's own buffers are not traced) plus the
MDP's arrays, per product transition. ``--reference`` also times the original chunked
construction kept as the test oracle (tests/product_reference.py) in the same process, for
the before/after ratio (against the compiled build's CPU).

    python benchmarks/bench_product.py                       # 10^5 and 10^6 cells
    python benchmarks/bench_product.py --sizes 1e6 --reference
"""

from __future__ import annotations

import argparse
import gc
import math
import sys
import time
import tracemalloc
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

from bench_solver import monitor

from ltlshield.mdp.generate import grid_mdp, pit_grid_mdp
from ltlshield.mdp.model import MDP
from ltlshield.product import build_product

GOAL_SECONDS, GOAL_BYTES = 1.0, 64.0


def models(n_cells: int) -> list[tuple[str, MDP]]:
    side = max(2, round(math.sqrt(n_cells)))
    return [
        ("kind grid", grid_mdp(side, side, slip=0.1, crash=0.001, seed=1)),
        ("pit grid", pit_grid_mdp(side, side, seed=1)),
    ]


def timed(build: Callable[..., Any], mdp: MDP) -> tuple[float, float, Any]:
    """Wall and CPU seconds of one build (after a warm-up build) and its product."""
    build(monitor(), mdp, restarts=True)
    gc.collect()
    wall, cpu = time.perf_counter(), time.process_time()
    product = build(monitor(), mdp, restarts=True)
    return time.perf_counter() - wall, time.process_time() - cpu, product


def peak_bytes(mdp: MDP) -> tuple[float, int, int]:
    """Peak numpy allocations of one build plus the MDP's arrays, per product transition."""
    gc.collect()
    tracemalloc.start()
    base = tracemalloc.get_traced_memory()[0]
    product = build_product(monitor(), mdp, restarts=True)
    peak = tracemalloc.get_traced_memory()[1] - base
    tracemalloc.stop()
    mdp_bytes = mdp.row_ptr.nbytes + mdp.succ.nbytes + mdp.prob.nbytes + mdp.known.nbytes
    n_tr = product.n_transitions
    return (peak + mdp_bytes) / max(n_tr, 1), product.n_states, n_tr


def compiled_build() -> tuple[str, Callable[..., Any]]:
    """``build_product`` as synthesis calls it (shield/synthesis.py: ``kernel=``), named."""
    from ltlshield.solve import native

    kernels = native.kernels()
    if kernels is None:
        return "numpy (no kernels)", build_product
    return "compiled", partial(build_product, kernel=kernels)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", nargs="*", type=float, default=[1e5, 1e6])
    parser.add_argument("--reference", action="store_true", help="time the original too")
    args = parser.parse_args()
    reference = None
    if args.reference:
        sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
        from product_reference import reference_product

        reference = reference_product
    old_cols = f" {'old wall':>8} {'old cpu':>7} {'new/old':>7}" if reference else ""
    path, build = compiled_build()
    print(f"wall s / cpu s: build_product {path} (as synthesis calls it); numpy wall / cpu: the "
          "numpy path alone; B/trans: the numpy path's peak")  # fmt: skip
    print(
        f"{'model':<10} {'MDP st.':>9} {'prod st.':>9} {'prod tr.':>10} {'wall s':>7}"
        f" {'cpu s':>6} {'numpy wall':>10} {'cpu':>6} {'B/trans':>7}{old_cols}"
    )
    for n in args.sizes:
        for name, mdp in models(int(n)):
            wall, cpu, product = timed(build, mdp)
            del product
            np_wall, np_cpu, product = timed(build_product, mdp)
            del product
            per, n_st, n_tr = peak_bytes(mdp)
            line = (
                f"{name:<10} {mdp.n_states:>9} {n_st:>9} {n_tr:>10} {wall:>7.3f} {cpu:>6.3f}"
                f" {np_wall:>10.3f} {np_cpu:>6.3f} {per:>7.1f}"
            )
            if reference is not None:
                old_wall, old_cpu, old = timed(reference, mdp)
                line += f" {old_wall:>8.3f} {old_cpu:>7.3f} {cpu / old_cpu:>7.2f}"
                del old
            print(line, flush=True)
    print(
        f"Goals: build <= {GOAL_SECONDS} s at 10^6 MDP states, <= {GOAL_BYTES:.0f} B per product"
        " transition. One build per model after a warm-up build; shared 2-core machine."
    )


if __name__ == "__main__":
    main()
