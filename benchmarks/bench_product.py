"""Product build benchmark (issue 14: <= 1 s at 10^6 MDP states, <= 64 B per transition).

Both grids of the solver benchmarks at each size: bench_solver's kind grid
(``grid_mdp(slip=0.1, crash=0.001)``) and bench_hard's pit grid (``pit_grid_mdp``), with the
3-state monitor of ``G !crash & G !(hazard & X hazard & X X hazard)`` and ``restarts=True``
(what synthesis builds). Per model: the wall and CPU time of one ``build_product`` call (after
one warm-up call on the same model, so page-cache and import effects are out) with the
compiled ``product_rows`` synthesis passes (``kernel=native.kernels()``; the numpy path when
the extension is not built) and by the numpy path alone, and the peak of numpy allocations
during the numpy path's build (tracemalloc; the kernel's own buffers are not traced) plus the
MDP's arrays, per product transition. Beside it, each path's peak resident memory (``rss``):
a child process builds the MDP, then (after a small warm-up build) only that path's product,
and reports its peak RSS (``VmHWM``, reset by ``/proc/self/clear_refs`` just before the build)
minus its RSS just before, plus the MDP's arrays, per product transition -- the only figure
that sees the compiled ``product_rows``' own ``malloc``. The children run with glibc's mmap
and trim thresholds fixed at 128 KiB (``MALLOC_MMAP_THRESHOLD_``, ``MALLOC_TRIM_THRESHOLD_``),
so that freed large blocks leave the process and a build cannot reuse pages the MDP's
generation left resident (which would hide part of its peak); pages reserved but never
written are not resident, so they do not count. Linux only (``--no-rss`` skips it).
``--reference`` also times the original chunked
construction kept as the test oracle (tests/product_reference.py) in the same process, for
the before/after ratio (against the compiled build's CPU).

    python benchmarks/bench_product.py                       # 10^5 and 10^6 cells
    python benchmarks/bench_product.py --sizes 1e6 --reference
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import subprocess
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
    n_tr = product.n_transitions
    return (peak + mdp_bytes(mdp)) / max(n_tr, 1), product.n_states, n_tr


def mdp_bytes(mdp: MDP) -> int:
    """The bytes of the MDP's arrays (counted in every per-transition figure here)."""
    return mdp.row_ptr.nbytes + mdp.succ.nbytes + mdp.prob.nbytes + mdp.known.nbytes


# One build in a fresh process: the MDP of ``models(n)[i]``, a warm-up build on a small one
# (imports, first calls), then the peak RSS of this path's build over the RSS before it.
RSS_CHILD = """
import gc, json, re, sys
from bench_product import compiled_build, mdp_bytes, models, monitor
from ltlshield.product import build_product

def status(key):
    with open("/proc/self/status") as f:
        return int(re.search(key + r":\\s+(\\d+) kB", f.read()).group(1)) * 1024

path, n, i = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
build = compiled_build()[1] if path == "compiled" else build_product
mdp = models(n)[i][1]
build(monitor(), models(64)[i][1], restarts=True)
gc.collect()
with open("/proc/self/clear_refs", "w") as f:
    f.write("5")  # VmHWM := VmRSS
before = status("VmRSS")
product = build(monitor(), mdp, restarts=True)
peak = status("VmHWM")
print(json.dumps({"extra": peak - before, "mdp": mdp_bytes(mdp), "n_tr": product.n_transitions}))
"""


def rss_per_transition(path: str, n_cells: int, index: int) -> float:
    """Peak RSS of one ``path`` ("compiled" or "numpy") build of ``models(n_cells)[index]``
    over the RSS before it, plus the MDP's arrays, per product transition (a child process;
    see the module docstring); nan when /proc/self/clear_refs is not there (not Linux)."""
    if not os.path.exists("/proc/self/clear_refs"):
        return math.nan
    here = str(Path(__file__).resolve().parent)
    env = {**os.environ, "MALLOC_MMAP_THRESHOLD_": "131072", "MALLOC_TRIM_THRESHOLD_": "131072"}
    env["PYTHONPATH"] = os.pathsep.join(p for p in (here, env.get("PYTHONPATH", "")) if p)
    res = subprocess.run(
        [sys.executable, "-c", RSS_CHILD, path, str(n_cells), str(index)],
        check=True, capture_output=True, text=True, env=env,
    )  # fmt: skip
    got = json.loads(res.stdout)
    return (got["extra"] + got["mdp"]) / max(got["n_tr"], 1)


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
    parser.add_argument("--no-rss", action="store_true", help="no child process per path")
    args = parser.parse_args()
    reference = None
    if args.reference:
        sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
        from product_reference import reference_product

        reference = reference_product
    old_cols = f" {'old wall':>8} {'old cpu':>7} {'new/old':>7}" if reference else ""
    path, build = compiled_build()
    rss = not args.no_rss
    rss_cols = f" {'rss B/tr':>8} {'numpy rss':>9}" if rss else ""
    rss_note = "; rss B/tr, numpy rss: each path's peak RSS in a child process" if rss else ""
    print(f"wall s / cpu s: build_product {path} (as synthesis calls it); numpy wall / cpu: the "
          f"numpy path alone; B/trans: the numpy path's peak (tracemalloc){rss_note}")  # fmt: skip
    print(
        f"{'model':<10} {'MDP st.':>9} {'prod st.':>9} {'prod tr.':>10} {'wall s':>7}"
        f" {'cpu s':>6} {'numpy wall':>10} {'cpu':>6} {'B/trans':>7}{rss_cols}{old_cols}"
    )
    for n in args.sizes:
        for index, (name, mdp) in enumerate(models(int(n))):
            wall, cpu, product = timed(build, mdp)
            del product
            np_wall, np_cpu, product = timed(build_product, mdp)
            del product
            per, n_st, n_tr = peak_bytes(mdp)
            line = (
                f"{name:<10} {mdp.n_states:>9} {n_st:>9} {n_tr:>10} {wall:>7.3f} {cpu:>6.3f}"
                f" {np_wall:>10.3f} {np_cpu:>6.3f} {per:>7.1f}"
            )
            if rss:
                kind = "compiled" if path == "compiled" else "numpy"
                line += f" {rss_per_transition(kind, int(n), index):>8.1f}"
                line += f" {rss_per_transition('numpy', int(n), index):>9.1f}"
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
