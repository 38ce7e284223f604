"""Online re-synthesis cost proportional to what changed (issue 14, first goal).

Part 1, generated grids as counts of ``--samples`` observations per row: the hard pit grid
(``mdp.generate.pit_grid_mdp``: values strictly between 0 and 1) and the kind grid of
bench_solver.py (``grid_mdp``, 0.001 crash rate, shelters), with the 3-state monitor
``G !crash & G !(hazard & X hazard & X X hazard)`` of bench_solver.py, max-risk δ = 0.1, for
H = 10 and unbounded:

- single updates (the issue's latency goal, a single incremental update <= 10 ms at 10^4
  product states): each round adds one observation to each of ``--changed`` random rows and
  re-synthesizes incrementally (``Synthesizer.run(counts, changed_rows=...)``); printed: the
  median against the goal (ratio; wall and CPU time of the thread), the stages of the run
  (``stats["timings"]``: estimate, product, solve, rule, table, stats), the skip test, the
  solve stage (almost-sure region and actions, values: updated, against a fresh
  synthesis's), the whole run against a fresh ``Synthesizer``, and in how many rounds the
  allowed sets differ from the fresh synthesis's (must be 0); ``--profile`` adds a cProfile;
- growth (``bench_growth.py``; ``--skip-growth`` leaves it out): each round the product gains
  a component disjoint from it (a new 13x13 pit-grid room with a start state, ~200 product
  states: an online shield's new layout) and ``--changed`` rows one observation each; the
  incremental run against a fresh synthesis, allowed sets compared;
- ``--crossover``: on small pit grids, the incremental run against the warm full pipeline
  (where ``resynth.MIN_PRODUCT_STATES`` switches between them);
- random-walk rounds: each round adds the observations of a ``--walk``-step random walk, then
  the skip test as ``OnlineShield`` asks it (``OnlineSkipper``: finite horizons the bound,
  then the exact cone check; unbounded rules the incremental unbounded solve) and, unless
  skipped, the incremental re-synthesis; whether it changed a decision (allowed sets against
  the previous table), and that every skip was right (a full synthesis gives the previous
  allowed sets). Twice: skips absorbed into the solver state (shield/absorb.py) and not
  (their rows tested again; unbounded rules by the fixed-point bound).

Part 2, training loops: bench_online.py's re-synthesis share section (the Fig. 2 grid world
and MiniGrid LavaCrossingS9N1, skip test on and off: the bare environment step, the amortized
re-synthesis cost per training step as % of it, the share of re-syntheses that changed a
decision, and at every skip a full synthesis checking that no decision was lost).

    python benchmarks/bench_incremental.py [--sizes 1e4 1e5] [--rounds 30] [--changed 3]
        [--steps 60000] [--minigrid-steps 30000] [--skip-grids] [--skip-training]
        [--skip-rounds] [--skip-growth] [--profile] [--crossover]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ltlshield.mdp.counts import Counts, canonical_coo
from ltlshield.mdp.generate import grid_mdp, pit_grid_mdp
from ltlshield.mdp.model import MDP
from ltlshield.shield.rule import Rule
from ltlshield.shield.skipaudit import allowed_sets
from ltlshield.shield.skipbound import Skipper
from ltlshield.shield.skipunbounded import OnlineSkipper
from ltlshield.shield.synthesis import Synthesizer

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))


# ------------------------------------------------------------------ part 1: generated grids


class Model:
    """Counts on the true pit grid: Poisson(``samples`` · p) per entry to start (at least one
    per row), then the observations of random walks."""

    def __init__(self, true: MDP, samples: int, rng: np.random.Generator) -> None:
        self.true, self.rng = true, rng
        row = np.repeat(np.arange(true.n_states * true.n_actions), np.diff(true.row_ptr))
        count = rng.poisson(true.prob * samples)
        empty = np.flatnonzero(np.bincount(row, weights=count, minlength=row.max() + 1) == 0)
        count[true.row_ptr[empty]] += 1
        self.row, self.succ, self.count = row, true.succ.astype(np.int64), count
        self.added: dict[int, dict[int, int]] = {}

    def walk(self, steps: int) -> set[int]:
        """Observations of a random walk of ``steps`` steps; the rows it changed."""
        t, n_a = self.true, self.true.n_actions
        s = int(self.rng.integers(t.n_states - 1))
        rows = set()
        for _ in range(steps):
            r = s * n_a + int(self.rng.integers(n_a))
            lo, hi = int(t.row_ptr[r]), int(t.row_ptr[r + 1])
            s2 = int(t.succ[lo + self.rng.choice(hi - lo, p=t.prob[lo:hi])])
            add = self.added.setdefault(r, {})
            add[s2] = add.get(s2, 0) + 1
            rows.add(r)
            s = s2
        return rows

    def counts(self) -> Counts:
        extra = [(r, j, c) for r, d in self.added.items() for j, c in d.items()]
        er, ej, ec = np.array(extra, dtype=np.int64).reshape(-1, 3).T
        t = self.true
        rr, jj, cc = canonical_coo(
            np.concatenate([self.row, er]), np.concatenate([self.succ, ej]),
            np.concatenate([self.count, ec]), t.n_states, np.int64,
        )  # fmt: skip
        empty = (np.zeros(0, np.int64), np.zeros(0, np.int32), np.zeros(0))
        return Counts(t.states, t.actions, 0, t.label_sets, t.label_of, rr,
                      jj.astype(np.int32), cc, *empty)  # fmt: skip

    def weights(self, r: int) -> dict[int, float]:
        lo, hi = int(self.true.row_ptr[r]), int(self.true.row_ptr[r + 1])
        out = {int(j): float(c) for j, c in zip(self.succ[lo:hi], self.count[lo:hi], strict=True)}
        for j, c in self.added.get(r, {}).items():
            out[j] = out.get(j, 0.0) + c
        return out


def timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    t = time.perf_counter()
    out = fn()
    return time.perf_counter() - t, out


STAGES = ("mdp", "product", "solve", "rule", "table", "stats")
GOAL_MS = 10.0  # issue 14: a single incremental update <= 10 ms at 10^4 product states


def add_rows(model: Model, k: int) -> list[int]:
    """One new observation (sampled from the true row) in each of ``k`` random rows."""
    t = model.true
    rows = set()
    for r in model.rng.choice(t.n_states * t.n_actions - t.n_actions, size=k, replace=False):
        lo, hi = int(t.row_ptr[r]), int(t.row_ptr[r + 1])
        j = int(t.succ[lo + model.rng.choice(hi - lo, p=t.prob[lo:hi])])
        add = model.added.setdefault(int(r), {})
        add[j] = add.get(j, 0) + 1
        rows.add(int(r))
    return sorted(rows)


def single_updates(
    model: Model, rule: Rule, rounds: int, k: int, profile: Any = None
) -> dict[str, list[float]]:
    """Goal (a): one new observation in each of ``k`` random rows per round, every round
    re-synthesized: the skip test, the incremental values and whole run against scratch,
    the incremental run's stages (``stats["timings"]``), and whether its allowed sets are a
    fresh synthesis's (``mismatch``: 1.0 per differing round)."""
    from bench_solver import monitor

    aut = monitor()
    synth = Synthesizer(aut, rule)
    synth.run(model.counts())
    skipper = Skipper()
    keys = ("skip", "inc_v", "full_v", "inc", "cpu", "full", "mismatch", "graph", *STAGES)
    out: dict[str, list[float]] = {key: [] for key in keys}
    for _ in range(rounds):
        rows = add_rows(model, k)
        hint = set(rows)
        out["skip"].append(timed(lambda: skipper.check(synth, hint, model.weights, hint))[0])  # noqa: B023  # noqa: B023
        counts = model.counts()
        fresh = Synthesizer(aut, rule)
        t_full, full_table = timed(lambda: fresh.run(counts))  # noqa: B023
        out["full"].append(t_full)
        assert synth.state is not None and fresh.state is not None
        old_graph = synth.state.product.mdp.succ.size  # type: ignore[union-attr]
        if profile is not None:
            profile.enable()
        cpu = time.thread_time()
        t_inc, table = timed(lambda: synth.run(counts, changed_rows=rows))  # noqa: B023
        cpu = time.thread_time() - cpu
        if profile is not None:
            profile.disable()
        out["inc"].append(t_inc)
        out["cpu"].append(cpu)
        out["inc_v"].append(table.stats["timings"]["solve"])
        out["full_v"].append(full_table.stats["timings"]["solve"])
        out["graph"].append(float(synth.state.product.mdp.succ.size != old_graph))  # type: ignore[union-attr]
        for stage in STAGES:
            out[stage].append(table.stats["timings"].get(stage, 0.0))
        out["mismatch"].append(float(allowed_sets(table) != allowed_sets(full_table)))
    out["states"] = [float(table.stats["product_states"])]
    return out


def grid_rounds(
    model: Model, rule: Rule, rounds: int, walk: int, absorb: bool = True
) -> dict[str, Any]:
    """Random-walk rounds with the skip test as ``OnlineShield`` asks it (``OnlineSkipper``:
    absorbed skips, unbounded rules by the incremental solve; ``absorb=False``: the rows of
    a skip stay to be tested again, unbounded rules by the fixed-point bound)."""
    from bench_solver import monitor

    aut = monitor()
    synth = Synthesizer(aut, rule)
    table = synth.run(model.counts())
    skipper = OnlineSkipper(absorb=absorb)
    out: dict[str, list[float]] = {k: [] for k in ("skip", "inc", "full")}
    keys = ("skipped", "absorbed", "resynth", "changed", "lost", "incremental", "mismatch")
    tally = dict.fromkeys(keys, 0)
    pending: set[int] = set()  # rows new to the last table (the re-synthesis' hint)
    untested: set[int] = set()  # rows of skips not absorbed (tested again)
    for _ in range(rounds):
        fresh = model.walk(walk)
        rows = fresh | pending
        test = fresh | untested
        t_skip, check = timed(lambda: skipper.check(synth, test, model.weights, fresh))  # noqa: B023
        out["skip"].append(t_skip)
        counts = model.counts()
        fresh_synth = Synthesizer(aut, rule)
        t_full, full_table = timed(lambda: fresh_synth.run(counts))  # noqa: B023
        out["full"].append(t_full)
        assert synth.state is not None and fresh_synth.state is not None
        same = allowed_sets(full_table) == allowed_sets(table)
        if check.fixed:
            tally["skipped"] += 1
            tally["absorbed"] += check.absorbed
            tally["lost"] += not same  # a skip a full solve would have turned into a change
            pending, untested = rows, set() if check.absorbed else test
            continue

        def resynthesize() -> Any:  # as OnlineShield does: settle deferred absorptions first
            skipper.settle(synth)
            return synth.run(counts, changed_rows=sorted(rows))  # noqa: B023

        t_inc, table_new = timed(resynthesize)
        info = table_new.stats["warm_start"]
        tally["incremental"] += bool(info.get("used") or info.get("incremental"))
        out["inc"].append(t_inc)
        tally["resynth"] += 1
        tally["changed"] += allowed_sets(table_new) != allowed_sets(table)
        tally["mismatch"] += allowed_sets(table_new) != allowed_sets(full_table)
        table, pending, untested = table_new, set(), set()
    return {"times": out, "tally": tally, "product": synth.state.product.n_states}  # type: ignore[union-attr]


def ms(xs: list[float]) -> str:
    return f"{1e3 * statistics.median(xs):.2f}" if xs else "-"


def grid_models(size: float) -> list[tuple[str, MDP]]:
    """The hard pit grid (values strictly between 0 and 1) and the kind grid of
    bench_solver.py (0.001 crash rate, shelters: graph analysis decides most states)."""
    side = max(2, round(math.sqrt(size)))
    return [
        (f"{side}x{side} pit grid (hard)", pit_grid_mdp(side, side, seed=1)),
        (f"{side}x{side} kind grid", grid_mdp(side, side, slip=0.1, crash=0.001, seed=1)),
    ]


def grids(args: argparse.Namespace) -> None:
    print(f"generated grids, counts of {args.samples} samples per row, max-risk δ = 0.1 "
          "(medians, ms; one run)")  # fmt: skip
    profile = None
    if args.profile:
        import cProfile

        profile = cProfile.Profile()
    for size in args.sizes:
        for name, true in grid_models(size):
            for horizon in (10, None):
                rule = Rule.max_risk(0.1, horizon=horizon)
                h = "unbounded" if horizon is None else f"H = {horizon}"
                model = Model(true, args.samples, np.random.default_rng(7))
                t = single_updates(model, rule, args.rounds, args.changed, profile)
                stages = ", ".join(f"{st} {ms(t[st])}" for st in STAGES)
                inc = statistics.median(t["inc"]) * 1e3
                n = int(t["states"][0])
                at = "" if n <= 20_000 else " (the goal is stated at 10^4 product states)"
                print(
                    f"{name}, {n:,} product states, {h}, {args.changed} rows with one new "
                    f"observation each "
                    f"({sum(t['graph']):.0f} of {args.rounds} rounds added a successor):\n"
                    f"    single incremental update {inc:.2f} ms wall = {inc / GOAL_MS:.2f}x the "
                    f"{GOAL_MS:.0f} ms goal ({ms(t['cpu'])} ms CPU = "
                    f"{statistics.median(t['cpu']) * 1e3 / GOAL_MS:.2f}x; max "
                    f"{1e3 * max(t['inc']):.2f} wall){at}; stages: {stages}\n"
                    f"    skip test {ms(t['skip'])}; solve stage (W, actions, values) "
                    f"incremental {ms(t['inc_v'])} vs fresh {ms(t['full_v'])} "
                    f"({ratio(t['inc_v'], t['full_v'])}); "
                    f"whole re-synthesis incremental {ms(t['inc'])} vs fresh {ms(t['full'])} "
                    f"({ratio(t['inc'], t['full'])}); rounds whose allowed sets differ from "
                    f"a fresh synthesis: {sum(t['mismatch']):.0f}"
                )
                if args.skip_rounds:
                    continue
                for absorb in (True, False):
                    model = Model(true, args.samples, np.random.default_rng(7))
                    res = grid_rounds(model, rule, args.rounds, args.walk, absorb)
                    t, k = res["times"], res["tally"]
                    share = 100 * k["changed"] / k["resynth"] if k["resynth"] else float("nan")
                    print(
                        f"    {'absorbing' if absorb else 'not absorbing'}: "
                        f"{res['product']:,} product states; {args.rounds} rounds of a "
                        f"{args.walk}-step random walk: {k['skipped']} skipped "
                        f"({k['absorbed']} absorbed; skip test {ms(t['skip'])}), "
                        f"{k['resynth']} re-syntheses ({k['incremental']} incremental, "
                        f"{ms(t['inc'])} each), {k['changed']} changed a decision "
                        f"({share:.0f} %); decisions lost by skips: {k['lost']}; "
                        f"tables differing from a full synthesis: {k['mismatch']}"
                    )
    if profile is not None:
        import pstats

        print("\nprofile of the single incremental updates (cumulative):")
        pstats.Stats(profile).sort_stats("cumulative").print_stats(40)


def crossover(args: argparse.Namespace) -> None:
    """The incremental run against the warm full pipeline on small products (where
    ``resynth.MIN_PRODUCT_STATES`` switches between them): CPU time of the thread, medians.
    Three runs per size: incremental (threshold 0), what a product below the threshold gets
    (the estimate incremental, then the full pipeline when only probabilities moved, else
    incremental: ``resynth.small_same_graph``), and the warm full pipeline (no incremental
    stage at all)."""
    from bench_solver import monitor

    from ltlshield.shield import resynth, synthesis

    print(f"\nsize threshold (resynth.MIN_PRODUCT_STATES = {resynth.MIN_PRODUCT_STATES}): "
          f"pit grids, H = 10, {args.changed} rows per round, {args.rounds} rounds, CPU ms "
          "medians, incremental / below the threshold / warm full pipeline")  # fmt: skip
    keep, step = resynth.MIN_PRODUCT_STATES, synthesis.model_step
    modes = {"incremental": (0, step), "below": (1 << 62, step), "full": (0, _no_step)}
    try:
        for side in (10, 20, 32, 45, 64):
            got = {}
            for mode, (minimum, model_step) in modes.items():
                resynth.MIN_PRODUCT_STATES = minimum
                synthesis.model_step = model_step
                model = Model(pit_grid_mdp(side, side, seed=1), args.samples,
                              np.random.default_rng(7))  # fmt: skip
                synth = Synthesizer(monitor(), Rule.max_risk(0.1, horizon=10))
                synth.run(model.counts())
                cpu = []
                for _ in range(args.rounds):
                    rows = add_rows(model, args.changed)
                    counts = model.counts()
                    start = time.thread_time()
                    table = synth.run(counts, changed_rows=rows)
                    cpu.append(time.thread_time() - start)
                got[mode] = statistics.median(cpu)
            n = table.stats["product_states"]
            inc, below, full = got["incremental"], got["below"], got["full"]
            print(f"    {n:,} product states: {1e3 * inc:.2f} / {1e3 * below:.2f} / "
                  f"{1e3 * full:.2f} ms ({inc / full:.2f}x, {below / full:.2f}x)")  # fmt: skip
    finally:
        resynth.MIN_PRODUCT_STATES, synthesis.model_step = keep, step


def _no_step(*args: Any, **kwargs: Any) -> None:
    """``resynth.model_step`` that never applies (the warm full pipeline)."""
    return None


def monitor_of() -> Any:
    from bench_solver import monitor

    return monitor()


def ratio(a: list[float], b: list[float]) -> str:
    return f"{statistics.median(a) / statistics.median(b):.2f}x" if a and b else "-"


# ------------------------------------------------------------------ part 2: training loops


def training(args: argparse.Namespace) -> None:
    """Part 2: bench_online.py's re-synthesis share section (one implementation of those runs)."""
    import bench_online

    share = argparse.Namespace(
        map=ROOT / "specs" / "gridworld-fig2.map", share_steps=args.steps, seeds=args.seeds,
        minigrid_steps=args.minigrid_steps, unbounded=False, no_check=False, stages=False,
        margins=False,
    )  # fmt: skip
    bench_online.share_gridworld(share)
    bench_online.share_minigrid(share)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=float, nargs="*", default=[1e4, 1e5])
    ap.add_argument("--rounds", type=int, default=30)
    ap.add_argument("--walk", type=int, default=20)
    ap.add_argument("--changed", type=int, default=3)
    ap.add_argument("--samples", type=int, default=10)
    ap.add_argument("--steps", type=int, default=60_000)
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--minigrid-steps", type=int, default=30_000)
    ap.add_argument("--skip-grids", action="store_true")
    ap.add_argument("--skip-training", action="store_true")
    ap.add_argument("--skip-rounds", action="store_true", help="single updates only")
    ap.add_argument("--skip-growth", action="store_true", help="leave out the growth rounds")
    ap.add_argument("--profile", action="store_true", help="cProfile the single updates")
    ap.add_argument(
        "--crossover", action="store_true", help="incremental vs full run on small products"
    )
    args = ap.parse_args()
    if not args.skip_grids:
        grids(args)
    if not args.skip_growth:
        import bench_growth

        bench_growth.growth(args.sizes, 10, args.changed, args.samples)
    if args.crossover:
        crossover(args)
    if not args.skip_training:
        training(args)


if __name__ == "__main__":
    main()
