"""Cold start and decision cost (issue 14): what a user pays before the first decision.

In one run, each timing the best of ``--repeat`` fresh interpreters (the machine is shared):

1. ``python -c "import numpy"`` -- the floor every command pays;
2. ``python -m ltlshield.cli synth specs/gridworld.ltl --mdp specs/gridworld.counts.json``
   (81 MDP states, a few hundred product states) -- goal: <= 0.3 s above (1);
3. ``from ltlshield import Shield`` + ``Shield.load`` of that shield + 10^6 decisions
   (``choose`` among 3 candidates, then ``step`` along a recorded shielded walk) in a fresh
   interpreter -- goal: <= 1 µs per decision (the walk is recorded first, so only shield work
   is timed; wall time, with the process's CPU time beside it: on a shared machine the wall
   time carries other processes' load).

Commands run with Python's bytecode cache (a temp ``PYTHONPYCACHEPREFIX``, filled by an
untimed first run), as an installed package has it; the synth is also timed without it
(``PYTHONDONTWRITEBYTECODE=1``, as this machine's shells set it).

    python benchmarks/bench_coldstart.py [--repeat 5] [--decisions 1000000]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SPEC = ROOT / "specs" / "gridworld.ltl"
COUNTS = ROOT / "specs" / "gridworld.counts.json"

DECIDE = """
import sys, time
t0 = time.perf_counter()
from ltlshield import Shield
shield = Shield.load(sys.argv[1])
t_load = time.perf_counter() - t0
import random
rng = random.Random(0)
actions = list(shield.actions)
support = shield.support
n = int(sys.argv[2])
walk = []
shield.reset()
for k in range(n):
    c = rng.sample(actions, 3)
    a = shield.choose(c)
    succ = support[shield.state][a]
    walk.append((c, succ[rng.randrange(len(succ))]))
    shield.step(a, walk[-1][1])
shield.reset()
choose, step = shield.choose, shield.step
t, cpu = time.perf_counter(), time.process_time()
for c, s2 in walk:
    step(choose(c), s2)
per, per_cpu = (time.perf_counter() - t) / n, (time.process_time() - cpu) / n
print(t_load, per, per_cpu)
"""


def command_env(pycache: str, compiled: bool = True) -> dict[str, str]:
    """A measured command's environment: bytecode cached in ``pycache`` (as an installed
    package has it; ``PYTHONDONTWRITEBYTECODE`` removed, the source tree not written), or
    (``compiled=False``) ``PYTHONDONTWRITEBYTECODE=1``: every module compiled every time."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = pycache
    if not compiled:  # the interpreter's own caches only (stdlib, site-packages)
        env["PYTHONDONTWRITEBYTECODE"] = "1"
        del env["PYTHONPYCACHEPREFIX"]
    return env


def wall(cmd: list[str], repeat: int, env: dict[str, str]) -> float:
    """Best wall time of ``repeat`` runs of ``cmd`` (fails loudly if the command fails); one
    untimed run first (it fills the bytecode cache)."""
    best = math.inf
    subprocess.run(cmd, check=True, capture_output=True, env=env, cwd=ROOT)
    for _ in range(repeat):
        t = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=env, cwd=ROOT)
        best = min(best, time.perf_counter() - t)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--decisions", type=int, default=1_000_000)
    args = parser.parse_args()
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "shield.json")
        synth = [py, "-m", "ltlshield.cli", "synth", str(SPEC), "--mdp", str(COUNTS), "-o", out]
        env = command_env(os.path.join(tmp, "pycache"))
        t_numpy = wall([py, "-c", "import numpy"], args.repeat, env)
        t_synth = wall(synth, args.repeat, env)
        t_compiling = wall(synth, args.repeat, command_env(env["PYTHONPYCACHEPREFIX"], False))
        res = subprocess.run(
            [py, "-c", DECIDE, out, str(args.decisions)],
            check=True, capture_output=True, text=True, env=env, cwd=ROOT,
        )  # fmt: skip
        t_load, per, per_cpu = (float(x) for x in res.stdout.split())
    above = t_synth - t_numpy
    print(f"python -c 'import numpy'            {t_numpy:7.3f} s  (best of {args.repeat})")
    print(f"ltlshield synth (gridworld, cold)    {t_synth:7.3f} s  (best of {args.repeat})")
    print(
        f"  above the numpy import             {above:7.3f} s  goal <= 0.300 s: "
        f"{'ok' if above <= 0.3 else 'MISSED'} (ratio {above / 0.3:.2f})"
    )
    print(
        f"  without a bytecode cache           {t_compiling - t_numpy:7.3f} s above numpy"
        " (PYTHONDONTWRITEBYTECODE=1: every module compiled by every command)"
    )
    print(f"import ltlshield + Shield.load      {t_load:7.3f} s")
    print(
        f"choose + step, {args.decisions} decisions  {per * 1e6:7.3f} µs each  goal <= 1 µs: "
        f"{'ok' if per <= 1e-6 else 'MISSED'} (ratio {per / 1e-6:.2f}; CPU {per_cpu * 1e6:.3f} µs)"
    )
    print(
        "One run on a shared 2-core machine; each timing the best of fresh interpreters,"
        " bytecode cached (a temp PYTHONPYCACHEPREFIX) unless said otherwise."
    )


if __name__ == "__main__":
    main()
