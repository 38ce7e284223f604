"""Runtime and synthesis benchmarks for the shield (issue 5, "Speed"); not a timed test.

    python benchmarks/bench_runtime.py [--states N] [--json out.json]

1. ``Shield.choose`` + ``step`` per decision on the grid-world shield (goal: < 5 µs median);
2. shield.json size, synthesis and ``Shield.load`` time at ~10^5 product states (random MDP);
3. ``ltlshield synth specs/gridworld.ltl --mdp specs/gridworld.counts.json`` wall time with
   interpreter start (goal: < 0.5 s).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "specs" / "gridworld.ltl"
COUNTS = ROOT / "specs" / "gridworld.counts.json"
BOMBS = "G !(bomb & X bomb & X X bomb)"


def decision_cost(shield, decisions: int = 200_000, batch: int = 1000) -> dict[str, float]:
    """Median and quartiles (µs) of choose([3 candidates]) + step over batches of decisions."""
    rng = np.random.default_rng(0)
    actions = list(shield.actions)
    support = shield.support
    cands = [[actions[i] for i in rng.permutation(len(actions))[:3]] for _ in range(4096)]
    picks = rng.random(decisions).tolist()
    shield.reset()
    # a shielded random walk, recorded first so that the timed loop does only shield work
    walk: list[tuple[list[str], str]] = []
    for k in range(decisions):
        c = cands[k % 4096]
        a = shield.choose(c)
        succ = support[shield.state][a]
        s2 = succ[int(picks[k] * len(succ))]
        walk.append((c, s2))
        shield.step(a, s2)
    shield.reset()
    per_batch = []
    choose, step = shield.choose, shield.step
    for start in range(0, decisions, batch):
        chunk = walk[start : start + batch]
        t0 = time.perf_counter_ns()
        for c, s2 in chunk:
            step(choose(c), s2)
        per_batch.append((time.perf_counter_ns() - t0) / len(chunk) / 1000.0)
    q = statistics.quantiles(per_batch, n=4)
    return {"median_us": statistics.median(per_batch), "q1_us": q[0], "q3_us": q[2]}


def random_mdp(n_states: int, seed: int = 0):
    """A random MDP (2 successors per row, 30 % bomb states) built directly as CSR arrays."""
    from ltlshield.mdp.model import MDP

    rng = np.random.default_rng(seed)
    actions = ("a", "b", "c", "d", "e")
    n_rows = n_states * len(actions)
    succ = rng.integers(0, n_states, size=(n_rows, 2))
    succ.sort(axis=1)
    succ[:, 1] = np.where(succ[:, 1] == succ[:, 0], (succ[:, 0] + 1) % n_states, succ[:, 1])
    succ.sort(axis=1)
    p = rng.random(n_rows) * 0.9 + 0.05
    prob = np.stack([p, 1.0 - p], axis=1)
    label_of = (rng.random(n_states) < 0.3).astype(np.int32)
    label_of[0] = 0
    return MDP(
        states=tuple(f"s{i}" for i in range(n_states)),
        actions=actions,
        initial=0,
        label_sets=(frozenset(), frozenset({"bomb"})),
        label_of=label_of,
        row_ptr=np.arange(0, 2 * n_rows + 1, 2, dtype=np.int64),
        succ=succ.reshape(-1).astype(np.int32),
        prob=prob.reshape(-1),
        known=np.ones(n_rows, dtype=bool),
    )


def large_shield(n_states: int, folder: Path) -> dict[str, float]:
    from ltlshield.shield.runtime import Shield
    from ltlshield.shield.synthesis import synthesize

    mdp = random_mdp(n_states)
    t0 = time.perf_counter()
    shield = synthesize(BOMBS, mdp, mode="max-risk", delta=0.05, horizon=10)
    synth = time.perf_counter() - t0
    path = folder / "large.json"
    t0 = time.perf_counter()
    shield.save(path)
    save = time.perf_counter() - t0
    loads = []
    for _ in range(3):
        t0 = time.perf_counter()
        Shield.load(path)
        loads.append(time.perf_counter() - t0)
    doc = json.loads(path.read_text())
    del doc["support"]
    bare = folder / "large-nosupport.json"
    bare.write_text(json.dumps(doc, separators=(",", ":")))
    bare_loads = []
    for _ in range(3):
        t0 = time.perf_counter()
        Shield.load(bare)
        bare_loads.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    json.loads(path.read_text())
    parse = time.perf_counter() - t0
    return {
        "mdp_states": n_states,
        "product_states": shield.stats["product_states"],
        "synth_s": synth,
        "synth_stages_s": shield.stats["timings"],
        "save_s": save,
        "file_mb": path.stat().st_size / 1e6,
        "load_s": min(loads),
        "json_parse_only_s": parse,
        "file_without_support_mb": bare.stat().st_size / 1e6,
        "load_without_support_s": min(bare_loads),
    }


def synth_wall(folder: Path, runs: int = 5) -> dict[str, float]:
    cmd = [sys.executable, "-m", "ltlshield.cli", "synth", str(SPEC), "--mdp", str(COUNTS),
           "-o", str(folder / "g.json"), "--dot", str(folder / "g.dot"), "-q"]  # fmt: skip
    subprocess.run(cmd, check=True)  # warm the file cache and .pyc files
    walls = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True)
        walls.append(time.perf_counter() - t0)
    start = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True)
        start.append(time.perf_counter() - t0)
    return {"median_s": statistics.median(walls), "min_s": min(walls),
            "bare_python_s": statistics.median(start)}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=35_000, help="MDP states of the large case")
    parser.add_argument("--json", type=Path, help="also write the figures as JSON")
    args = parser.parse_args()
    from ltlshield.shield.synthesis import synthesize

    results: dict[str, object] = {"python": sys.version.split()[0], "cpus": os.cpu_count()}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        grid = synthesize(SPEC, COUNTS)
        results["decision"] = decision = decision_cost(grid)
        print(f"choose+step per decision: {decision['median_us']:.2f} µs median")
        results["large"] = large = large_shield(args.states, folder)
        print(f"{large['product_states']} product states: synth {large['synth_s']:.2f} s, "
              f"shield.json {large['file_mb']:.1f} MB, load {large['load_s']:.2f} s "
              f"(json.loads alone {large['json_parse_only_s']:.2f} s; without 'support' "
              f"{large['file_without_support_mb']:.1f} MB, "
              f"{large['load_without_support_s']:.2f} s)")  # fmt: skip
        results["synth_cli"] = cli = synth_wall(folder)
        print(f"ltlshield synth gridworld: {cli['median_s']:.3f} s wall (median), "
              f"bare python {cli['bare_python_s']:.3f} s")  # fmt: skip
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
