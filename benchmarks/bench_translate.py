"""Benchmark of the LTL -> minimal safety automaton translation (times, sizes, memory).

Prints one line per formula: translation CPU time (process time, robust on a shared machine;
safety check + simplification + BDD
progression + minimization + guard covers; parsing excluded; best of --repeat runs), the
automaton's states and edges, the total number of guard cubes, and the peak Python heap during
one more run (tracemalloc; BDD nodes live in CUDD's C heap, reported once at the end as the
process's peak RSS). Goals (issue 3): a typical spec < 20 ms, every family member < 2 s.

    python benchmarks/bench_translate.py            # full sizes (a minute or two)
    python benchmarks/bench_translate.py --quick    # small sizes, a few seconds
"""

from __future__ import annotations

import argparse
import gc
import resource
import sys
import time
import tracemalloc
from collections.abc import Iterator

from ltlshield.automata.translate import translate
from ltlshield.logic.parser import parse_formula

PATTERNS = [
    # Dwyer et al. specification patterns, safety variants, and shield-style specs.
    "G !p",
    "G(q -> G !p)",
    "!p W r",
    "G((q & !r) -> (!p W r))",
    "G(p -> X q)",
    "G(p -> (q W r))",
    "G((q & !r) -> (p W r))",
    "G(p -> X X q) & G(q -> X !p)",
    "G !(c1 & c2) & G(t1 -> (!c2 W c1)) & G(t2 -> X(c2 | t2))",
    "G(req -> F[0..5] grant) & G(grant -> X !grant)",
    "G !wall & G !outside & G !(bomb & X bomb & X X bomb)",
    "G((Xp0 -> p0) -> (p1 <-> Xp1))",
    "((p1 R p2) R p3) R p4",
    "!p0 W (p0 W (!p0 W (p0 W G!p0)))",
    "G(a -> (b W (c & X d))) & G(e -> X X !f) & (g R h)",
    "G((up -> X !down) & (down -> X !up) & (left -> X !right) & (right -> X !left))",
]

# 20 state labels and 5 actions, written as grid-world shields are: invariants on labels,
# a few short temporal constraints (each one multiplies the automaton's size).
SPEC_25 = " & ".join(
    [
        "G !wall",
        "G !outside",
        "G !lava",
        "G !pit",
        "G !hole",
        "G !acid",
        "G !(bomb & X bomb & X X bomb)",
        "G(alarm -> X stay)",
        "G(door -> key)",
        "G(fire -> !water)",
        "G(trap -> X(!trap W light))",
        "G((smoke | gas) -> !heat)",
        "G(ice -> (left | right | stay))",
        "G(noise -> X !up)",
        "G(goal -> X !down)",
    ]
)


def families(quick: bool) -> Iterator[tuple[str, str]]:
    """(family label, formula) for the scalable families of issue 3."""
    ns = [1, 2, 5, 10] if quick else [1, 2, 5, 10, 20, 30, 40, 50]
    for n in ns:
        ors = " | ".join(("X" * i + " q").strip() for i in range(n + 1))
        yield f"or-chain n={n}", f"G(p -> ({ors}))"
    for n in ns:
        ands = " & ".join(("X" * i + " q").strip() for i in range(n + 1))
        yield f"and-chain n={n}", f"G(p -> ({ands}))"
    for n in range(1, (6 if quick else 10) + 1):
        yield f"or-of-G n={n}", " | ".join(f"G p{i}" for i in range(1, n + 1))
    ks = [1, 5, 10, 20] if quick else [1, 5, 10, 20, 50, 100, 150, 200]
    for k in ks:
        yield f"G-bounded k={k}", f"G(a -> G[0..{k}] b)"
    for k in ks:
        yield f"F-bounded k={k}", f"G(a -> F[1..{k}] b)"
    for n in [10, 100] if quick else [100, 200, 400, 1000]:
        yield f"X-chain n={n}", f"G X[{n}] a"


def measure(text: str, repeat: int) -> tuple[float, int, int, int, int]:
    """(best CPU seconds, states, edges, guard cubes, peak Python heap bytes) for one formula."""
    f = parse_formula(text)
    best = float("inf")
    for _ in range(repeat):
        gc.collect()
        t0 = time.process_time()
        aut = translate(f)
        best = min(best, time.process_time() - t0)
    gc.collect()
    tracemalloc.start()
    translate(f)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    cubes = sum(len(e.guard) for e in aut.edges)
    return best, aut.n_states, len(aut.edges), cubes, peak


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small family sizes only")
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per formula (best)")
    args = parser.parse_args(argv)
    header = (
        f"{'formula':58s} {'ms':>9s} {'states':>6s} {'edges':>6s} {'cubes':>6s} {'heap KiB':>9s}"
    )
    rows: list[tuple[str, str]] = [("pattern", p) for p in PATTERNS]
    rows.append(("spec-25", SPEC_25))
    rows += list(families(args.quick))
    print(header)
    print("-" * len(header))
    worst_pattern = worst_family = 0.0
    for label, text in rows:
        repeat = args.repeat if label in ("pattern", "spec-25") else 1
        secs, states, edges, cubes, peak = measure(text, repeat)
        shown = text if label in ("pattern", "spec-25") else f"[{label}] {text}"
        if len(shown) > 58:
            shown = shown[:55] + "..."
        print(f"{shown:58s} {secs * 1e3:9.2f} {states:6d} {edges:6d} {cubes:6d} {peak / 1024:9.0f}")
        sys.stdout.flush()
        if label == "pattern":
            worst_pattern = max(worst_pattern, secs)
        else:
            worst_family = max(worst_family, secs)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    print("-" * len(header))
    print(f"slowest pattern formula: {worst_pattern * 1e3:.1f} ms (goal < 20 ms)")
    print(f"slowest family member / spec-25: {worst_family:.2f} s (goal < 2 s)")
    print(f"peak RSS of the process (Python + CUDD): {rss / 1024:.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
