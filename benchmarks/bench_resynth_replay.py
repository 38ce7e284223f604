"""The re-syntheses of one MiniGrid training run, captured and replayed (issue 14).

A training run (bench_online.py's MiniGrid LavaCrossingS9N1 configuration, skip test on)
is run once with ``Synthesizer.run`` wrapped: every re-synthesis that names its changed rows
(what ``OnlineShield`` asks: "new state" and "violation" ones) has its solver state, start
states, counts and rows kept. Then each is replayed ``--repeat`` times from that state
(the solver states are immutable, so every replay does the same work) with the cyclic
garbage collector paused, and the best CPU time of each is kept: the cost of the
re-synthesis itself, without the training loop's cache and collector noise. Printed: how
many took the incremental path, their mean CPU time (all, the first 14 and the rest, the
last 10), the mean stage timings (``stats["timings"]``, wall) and the product's size; then
the same for the "new state" ones alone (states were found: a new layout's).

    python benchmarks/bench_resynth_replay.py [--minigrid-steps 30000] [--repeat 7]
                                              [--unbounded]

Run it on two trees back to back for a before/after comparison of the re-synthesis alone.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import time
from dataclasses import replace
from typing import Any

import ltlshield.shield.synthesis as synthesis


def capture(steps: int, unbounded: bool) -> tuple[Any, list[tuple[Any, ...]]]:
    """The synthesizer and the (state, start states, counts, rows) of each re-synthesis."""
    from ltlshield.experiments.gym_setup import GymConfig, build_shield
    from ltlshield.experiments.gym_train import train_gym
    from ltlshield.shield.online import OnlineShield

    calls: list[tuple[Any, ...]] = []
    owner: list[Any] = []
    real = synthesis.Synthesizer.run

    def run(self: Any, model: Any, *, changed_rows: Any = None, **kw: Any) -> Any:
        if changed_rows is not None:
            calls.append((self.state, self.initial_states, model, changed_rows))
            owner[:] = [self]
        return real(self, model, changed_rows=changed_rows, **kw)

    base = GymConfig(adapter="minigrid", map="LavaCrossingS9N1", shield="online",
                     steps=steps, eval_episodes=0)  # fmt: skip

    def shield_fn(adapter: Any) -> Any:
        plain = build_shield(adapter, base)
        assert isinstance(plain, OnlineShield)
        return OnlineShield(
            spec=plain._parts, prior=plain.prior, actions=plain.actions, labels=plain.labels,
            prior_weight=plain.prior_weight, min_new_samples=plain.min_new_samples,
            rule=replace(plain.rule, horizon=None) if unbounded else plain.rule,
        )  # fmt: skip

    synthesis.Synthesizer.run = run  # type: ignore[method-assign]
    try:
        train_gym(base, shield_fn=shield_fn)
    finally:
        synthesis.Synthesizer.run = real  # type: ignore[method-assign]
    return owner[0], calls


def replay(synth: Any, calls: list[tuple[Any, ...]], repeat: int) -> list[dict[str, Any]]:
    """Best CPU time of each captured re-synthesis over ``repeat`` replays, with its path."""
    out = []
    for state, starts, model, rows in calls:
        best = float("inf")
        for _ in range(repeat):
            synth.state, synth.initial_states = state, starts
            gc.disable()
            try:
                t = time.process_time()
                table = synth.run(model, changed_rows=rows)
                best = min(best, time.process_time() - t)
            finally:
                gc.enable()
        info = table.stats["warm_start"]
        before = None if state is None or state.product is None else state.product.mdp.n_states
        out.append({"cpu": best, "incremental": bool(info.get("incremental_run")),
                    "states": int(table.stats["product_states"]),
                    "new_state": before is not None and model.n_states > before,
                    "timings": dict(table.stats["timings"])})  # fmt: skip
    return out


def ms(xs: list[float]) -> str:
    return f"{1e3 * statistics.fmean(xs):.2f} ms" if xs else "-"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minigrid-steps", type=int, default=30_000)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--unbounded", action="store_true", help="unbounded rules (horizon None)")
    args = ap.parse_args()
    try:
        import minigrid  # noqa: F401
    except ImportError:
        print("MiniGrid: not installed (pip install 'ltlshield[minigrid]'), skipped")
        return
    synth, calls = capture(args.minigrid_steps, args.unbounded)
    got = replay(synth, calls, args.repeat)
    cpu = [g["cpu"] for g in got]
    inc = sum(g["incremental"] for g in got)
    print(f"MiniGrid LavaCrossingS9N1, {args.minigrid_steps:,} steps, H = "
          f"{'unbounded' if args.unbounded else 5}: {len(got)} re-syntheses replayed "
          f"(best of {args.repeat}, CPU), {inc} incremental; product "
          f"{max(g['states'] for g in got):,} states at the end")  # fmt: skip
    print(f"  all {ms(cpu)}; runs 1-14 {ms(cpu[:14])}; runs 15- {ms(cpu[14:])}; "
          f"last 10 {ms(cpu[-10:])}")  # fmt: skip
    stages = ("mdp", "product", "solve", "rule", "table", "stats")
    print("  stages (wall, mean): " + ", ".join(
        f"{k} {1e3 * statistics.fmean(g['timings'].get(k, 0.0) for g in got):.2f}"
        for k in stages
    ))  # fmt: skip
    new = [g for g in got if g["new_state"]]  # states found: a new layout's
    if new:
        cpu_new = [g["cpu"] for g in new]
        print(f"  new state ({len(new)}): {ms(cpu_new)} (median "
              f"{1e3 * statistics.median(cpu_new):.2f} ms); stages (wall, mean): " + ", ".join(
                  f"{k} {1e3 * statistics.fmean(g['timings'].get(k, 0.0) for g in new):.2f}"
                  for k in stages))  # fmt: skip


if __name__ == "__main__":
    main()
