"""The product growing by a disjoint component (issue 14: an online shield's new layout).

A hard pit grid of ``--sizes`` cells (``mdp.generate.pit_grid_mdp``, values strictly between
0 and 1) whose counts gain, each round, the states of a new 8x8 pit-grid room (170 states, a
component disjoint from everything before: about 190 product states) with a start state in
it, plus one new observation in each of ``--changed`` random rows of the big grid -- what a
MiniGrid training run's new random layout does to the product (state = (layout, cell)).
Each round re-synthesizes incrementally (``Synthesizer.run(counts, changed_rows=...)``) and
from scratch; printed: the incremental run's CPU time of the thread (medians) and its stages
(``stats["timings"]``), against a fresh synthesis, and in how many rounds the allowed sets
differ from the fresh synthesis's (must be 0).

    python benchmarks/bench_growth.py [--sizes 1e4 1e5] [--rounds 10] [--changed 3]

bench_incremental.py prints the same section (``growth``) after its single updates.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from ltlshield.mdp.counts import Counts, canonical_coo
from ltlshield.mdp.generate import pit_grid_mdp
from ltlshield.mdp.model import MDP
from ltlshield.shield.rule import Rule
from ltlshield.shield.skipaudit import allowed_sets
from ltlshield.shield.synthesis import Synthesizer

sys.path.insert(0, str(Path(__file__).resolve().parent))

STAGES = ("mdp", "product", "solve", "rule", "table", "stats")
ROOM = 13  # side of a room: 169 cells and its pit


class GrowingModel:
    """Counts on a big pit grid followed by rooms (disjoint pit grids) that become visible one
    at a time: Poisson(``samples`` · p) counts per entry (at least one per row)."""

    def __init__(self, big: MDP, rooms: int, samples: int, rng: np.random.Generator) -> None:
        parts = [big] + [pit_grid_mdp(ROOM, ROOM, seed=10 + i) for i in range(rooms)]
        names: list[str] = []
        codes: dict[frozenset[str], int] = {}
        label_of, rows, succ, count, ends = [], [], [], [], []
        offset = 0
        for i, m in enumerate(parts):
            names += [f"r{i}/{s}" for s in m.states] if i else list(m.states)
            remap = np.array([codes.setdefault(ls, len(codes)) for ls in m.label_sets])
            label_of.append(remap[np.asarray(m.label_of, dtype=np.int64)])
            row = np.repeat(np.arange(m.n_states * m.n_actions), np.diff(m.row_ptr))
            c = rng.poisson(m.prob * samples)
            empty = np.flatnonzero(np.bincount(row, weights=c, minlength=row.max() + 1) == 0)
            c[m.row_ptr[empty]] += 1
            rows.append(row + offset * m.n_actions)
            succ.append(m.succ.astype(np.int64) + offset)
            count.append(c)
            offset += m.n_states
            ends.append(offset)
        self.names, self.actions = names, big.actions
        self.label_sets = sorted(codes, key=codes.__getitem__)
        self.label_of = np.concatenate(label_of).astype(np.int32)
        self.row, self.succ = np.concatenate(rows), np.concatenate(succ)
        self.count = np.concatenate(count)
        self.ends, self.visible, self.rng = ends, 0, rng
        self.big = big

    def grow(self) -> str:
        """The next room becomes visible; its first cell's name (a new start state)."""
        first = self.ends[self.visible]
        self.visible += 1
        return self.names[first]

    def add_rows(self, k: int) -> list[int]:
        """One new observation (an existing entry's successor) in ``k`` random big-grid rows."""
        n_a = self.big.n_actions
        picks = self.rng.choice(self.ends[0] * n_a - n_a, size=k, replace=False)
        for r in picks.tolist():
            lo, hi = np.searchsorted(self.row, [r, r + 1])
            self.count[lo + int(self.rng.integers(hi - lo))] += 1
        return sorted(int(r) for r in picks)

    def counts(self) -> Counts:
        n = self.ends[self.visible]
        n_a = len(self.actions)
        keep = self.row < n * n_a
        r, j, c = canonical_coo(self.row[keep], self.succ[keep], self.count[keep], n, np.int64)
        used = int(self.label_of[:n].max()) + 1
        empty = (np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0))
        return Counts(tuple(self.names[:n]), self.actions, 0, tuple(self.label_sets[:used]),
                      self.label_of[:n], r, j.astype(np.int32), c, *empty)  # fmt: skip


def growth_rounds(size: float, rule: Rule, rounds: int, k: int, samples: int) -> dict[str, Any]:
    """``rounds`` growth rounds on a ``size``-cell pit grid (module docstring)."""
    from bench_solver import monitor

    side = max(2, round(math.sqrt(size)))
    model = GrowingModel(pit_grid_mdp(side, side, seed=1), rounds, samples,
                         np.random.default_rng(7))  # fmt: skip
    aut = monitor()
    starts = [model.names[0]]
    synth = Synthesizer(aut, rule, initial_states=starts)
    synth.run(model.counts())
    out: dict[str, list[float]] = {key: [] for key in ("cpu", "full", "added", *STAGES)}
    mismatch = incremental = 0
    for _ in range(rounds):
        before = synth.state.product.n_states  # type: ignore[union-attr]
        starts.append(model.grow())
        rows = model.add_rows(k)
        counts = model.counts()
        synth.initial_states = tuple(starts)
        cpu = time.thread_time()
        table = synth.run(counts, changed_rows=rows)
        out["cpu"].append(time.thread_time() - cpu)
        fresh = Synthesizer(aut, rule, initial_states=starts)
        cpu = time.thread_time()
        ref = fresh.run(counts)
        out["full"].append(time.thread_time() - cpu)
        out["added"].append(table.stats["product_states"] - before)
        for stage in STAGES:
            out[stage].append(table.stats["timings"].get(stage, 0.0))
        incremental += bool(table.stats["warm_start"].get("incremental_run"))
        mismatch += allowed_sets(table) != allowed_sets(ref)
    return {"t": out, "mismatch": mismatch, "incremental": incremental,
            "states": table.stats["product_states"]}  # fmt: skip


def growth(sizes: list[float], rounds: int, k: int, samples: int) -> None:
    """The growth section (module docstring)."""
    ms = lambda xs: f"{1e3 * statistics.median(xs):.2f}"  # noqa: E731
    print(f"\nproduct growth by a disjoint component per round (a new {ROOM}x{ROOM} pit-grid room "
          f"with a start state) + {k} big-grid rows with one new observation each, max-risk "
          f"δ = 0.1; CPU ms of the thread, medians of {rounds} rounds (one run)")  # fmt: skip
    for size in sizes:
        for horizon in (10, None):
            rule = Rule.max_risk(0.1, horizon=horizon)
            got = growth_rounds(size, rule, rounds, k, samples)
            t = got["t"]
            stages = ", ".join(f"{st} {ms(t[st])}" for st in STAGES)
            h = "unbounded" if horizon is None else f"H = {horizon}"
            print(
                f"  {round(math.sqrt(size))}^2 pit grid, {got['states']:,} product states at the "
                f"end, {h}: +{statistics.median(t['added']):.0f} product states per round; "
                f"incremental {ms(t['cpu'])} vs fresh {ms(t['full'])} "
                f"({statistics.median(t['cpu']) / statistics.median(t['full']):.3f}x); stages "
                f"(wall): {stages}; {got['incremental']} of {rounds} rounds incremental; rounds "
                f"whose allowed sets differ from a fresh synthesis: {got['mismatch']}"
            )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=float, nargs="*", default=[1e4, 1e5])
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--changed", type=int, default=3)
    ap.add_argument("--samples", type=int, default=10)
    args = ap.parse_args()
    growth(args.sizes, args.rounds, args.changed, args.samples)


if __name__ == "__main__":
    main()
