"""End to end: ``ltlshield synth`` from counts to shield.json on the hard grid (issue 14).

The model is ``mdp/generate.pit_grid_mdp`` (see bench_hard.py) written as counts (each
probability times 1000, at least 1) with the monitor ``G !crash & G !(hazard & X hazard &
X X hazard)`` and ``--max-risk 0.1`` (H = 10). In one run, each command in a fresh
interpreter (as a user runs it):

1. counts.json and counts.npz of ``--cells`` cells (default 10^5): the whole command's wall
   time against its own solve time (goal: whole <= 2x solve), the counts reading speed
   (file size / the "mdp" stage: read, validate, estimate; goal >= 50 MB/s), every stage
   (interpreter start, imports by ``-X importtime``, the synthesis stages from the shield's
   ``stats.timings``, the shield.json bytes and the file write timed in the process), the
   floor no such command can go below (``floor``: interpreter start, the numpy import,
   reading counts.json's bytes and writing as many bytes as shield.json has, fsync'd), and
   ``Shield.load`` of the shield.json (with the compiled scan of ``ltlshield._jsonio`` and
   without it); in one process, side by side: the writers (the bytes from the arrays by
   the compiled gather and by numpy cells, and the document as Python objects + orjson, as
   before), ``Shield.load`` with the compiled table scan, with orjson and with json alone,
   and ``load_counts`` of counts.json with its table scanned by the compiled pass, by numpy
   (``mdp/counts_scan``) and all of it parsed by orjson, and of the same counts as .npz
   (goal in process: >= 250 MB/s); the same with the unbounded rule
   (``--horizon inf``), whose solve is larger;
2. the scale figure: ``--scale-cells`` cells (default 5 * 10^5, >= 10^7 product
   transitions) from counts.npz to shield.json, with wall time and peak memory (max RSS of
   the synth process), and ``Shield.load`` of that shield.json in a fresh interpreter.

Every command runs with Python's bytecode cache, as an installed package has it (a temp
``PYTHONPYCACHEPREFIX``, filled by a first warm-up command; see ``command_env``), and the
counts.json command once more without it (``PYTHONDONTWRITEBYTECODE=1``, as this machine's
shells set it: every ltlshield module compiled again by every command).

    python benchmarks/bench_synth_e2e.py [--cells 1e5] [--scale-cells 5e5] [--no-scale]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling benchmarks
SPEC = "state hazard, crash\nsafety pit: G !crash & G !(hazard & X hazard & X X hazard)\n"

# The CLI in this interpreter, with timers around the two writing steps (the JSON bytes and
# the atomic file write) and the time from interpreter start to here; imports are timed by
# ``-X importtime`` (top-level cumulative times summed).
RUN = """
import time
T0 = time.perf_counter()
import resource, runpy, sys
import ltlshield.atomic as atomic
import ltlshield.shield.runtime as runtime
WRITE = {"json": 0.0, "file": 0.0}
def timed(fn, key):
    def inner(*a, **k):
        t = time.perf_counter()
        try:
            return fn(*a, **k)
        finally:
            WRITE[key] += time.perf_counter() - t
    return inner
for name in ("_json_pieces", "to_json"):  # (to_json: the writer before December 2026)
    if hasattr(runtime.ShieldTable, name):
        setattr(runtime.ShieldTable, name, timed(getattr(runtime.ShieldTable, name), "json"))
        break
atomic.write_bytes_atomic = timed(atomic.write_bytes_atomic, "file")
sys.argv = ["ltlshield"] + sys.argv[1:]
try:
    runpy.run_module("ltlshield.cli", run_name="__main__")
except SystemExit as e:
    if e.code:
        raise
use = resource.getrusage(resource.RUSAGE_SELF)
print("e2e_timers", WRITE["json"], WRITE["file"], time.perf_counter() - T0,
      use.ru_utime + use.ru_stime, file=sys.stderr)
# Peak RSS of this program: VmHWM (Linux) starts at exec; ru_maxrss would also count the
# benchmark's own memory, shared with the child between fork and exec.
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
try:
    with open("/proc/self/status") as f:
        peak = int(next(l for l in f if l.startswith("VmHWM:")).split()[1])
except (OSError, StopIteration):
    pass
print("maxrss_kb", peak, file=sys.stderr)
"""

LOAD = """
import sys, time
t = time.perf_counter()
from ltlshield import Shield
s = Shield.load(sys.argv[1])
print(time.perf_counter() - t, s.n_product_states)
"""


def write_counts(n_cells: int, folder: str) -> tuple[str, str]:
    """counts.json and counts.npz of the hard grid with ``n_cells`` cells (the counts of
    bench_synth_inprocess.py's ``grid_counts``)."""
    from bench_synth_inprocess import grid_counts

    from ltlshield.mdp.counts import save_counts

    counts = grid_counts(n_cells)
    paths = (os.path.join(folder, f"c{n_cells}.json"), os.path.join(folder, f"c{n_cells}.npz"))
    for p in paths:
        save_counts(counts, p)
    return paths


def _top_level_imports(stderr: str) -> dict[str, int]:
    """Top-level module -> cumulative microseconds, from ``-X importtime`` output."""
    out: dict[str, int] = {}
    for line in stderr.splitlines():
        parts = line.removeprefix("import time:").split("|")
        if not line.startswith("import time:") or len(parts) != 3:
            continue
        cum, name = parts[1].strip(), parts[2]
        if cum.isdigit() and name.startswith(" ") and not name.startswith("  "):
            out[name.strip()] = int(cum)
    return out


STARTUP = set(_top_level_imports(subprocess.run(
    [sys.executable, "-X", "importtime", "-c", "pass"], capture_output=True, text=True
).stderr))  # fmt: skip


def import_seconds(stderr: str) -> float:
    """Imports of the command (the interpreter's own start-up imports left out), in s."""
    found = _top_level_imports(stderr)
    return sum(us for name, us in found.items() if name not in STARTUP) / 1e6


def command_env(compiled: bool = True) -> dict[str, str]:
    """The environment of a measured command: bytecode cached as an installed package has it
    (``PYTHONDONTWRITEBYTECODE`` removed, ``PYTHONPYCACHEPREFIX`` in a temp folder, so the
    source tree is not written; the first command of the run fills it) -- with
    ``PYTHONDONTWRITEBYTECODE=1``, as this machine's shells set it, every ltlshield module is
    compiled again by every command (~0.1-0.2 s). ``compiled=False``: that setting."""
    import bench_coldstart

    return bench_coldstart.command_env(PYCACHE, compiled)


PYCACHE = tempfile.mkdtemp(prefix="ltlshield-pycache-")


def synth(
    counts: str, spec: str, out: str, horizon: str = "10", compiled: bool = True
) -> dict[str, Any]:
    """Run the CLI once; wall time, peak memory, the shield's stats and the file sizes."""
    env = command_env(compiled)
    cmd = [sys.executable, "-X", "importtime", "-c", RUN, "synth", spec, "--mdp", counts]
    cmd += ["--max-risk", "0.1", "--horizon", horizon]
    t = time.perf_counter()
    res = subprocess.run(
        [*cmd, "-o", out, "-q"], check=True, capture_output=True, text=True, env=env, cwd=ROOT
    )
    wall = time.perf_counter() - t
    rss = int(res.stderr.split("maxrss_kb")[-1].split()[0]) * 1024
    t_json, t_file, t_inside, cpu = map(float, res.stderr.split("e2e_timers")[-1].split()[:4])
    with open(out, encoding="utf-8") as f:
        stats = json.load(f)["stats"]
    return {
        "wall": wall,
        "rss": rss,
        "stats": stats,
        "in_mb": os.path.getsize(counts) / 1e6,
        "out_mb": os.path.getsize(out) / 1e6,
        "json": t_json,
        "file": t_file,
        "startup": wall - t_inside,  # interpreter start (and the wrapper's own imports)
        "imports": import_seconds(res.stderr),
        "horizon": horizon,
        "cpu": cpu,  # user + system CPU seconds of the synth process (less inflated by load)
    }


# The writers side by side on one synthesized shield (same process): the document built as
# Python objects and serialized by orjson (the writer before December 2026), the bytes from
# the arrays by numpy cells (without ltlshield._jsonio) and by the compiled gather; then
# Shield.load with the compiled table scan, with orjson alone and with json alone; and
# load_counts of counts.json by the compiled scan, the numpy scan and orjson alone, and of
# the same counts as .npz. Each pair alternated, best of 2.
AB = """
import json, sys, time
from ltlshield.shield.runtime import Shield, _orjson_dumps
from ltlshield.shield.synthesis import synthesize
from ltlshield.jsonio import compiled, disabled
import ltlshield.mdp.counts_json as counts_json
from ltlshield.jsoncheck import gc_paused
from ltlshield.mdp.counts import load_counts
def timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c
def plain(fn):
    with disabled():
        return fn()
def best(ways, k=2):
    got = {}
    for _ in range(k):
        for name, fn in ways.items():
            t = timed(fn)[1:]
            got[name] = min(got.get(name, t), t)
    return got
built = compiled() is not None
sh = synthesize(sys.argv[1], sys.argv[2], mode="max-risk", delta=0.1)
new = sh.to_json_bytes()
assert plain(sh.to_json_bytes) == new
write = best({"compiled": sh.to_json_bytes, "numpy": lambda: plain(sh.to_json_bytes)})
old, w_old, c_old = timed(lambda: _orjson_dumps(sh.to_dict()).encode())  # (caches the dicts:
assert new == old  # to_json_bytes serializes them from here on)
with open(sys.argv[3], "wb") as f:
    f.write(new)
load = best({"compiled": lambda: Shield.load(sys.argv[3]),
             "orjson": lambda: plain(lambda: Shield.load(sys.argv[3]))})
def no_scan():
    counts_json.SCAN_MIN_BYTES = 1 << 62
    try:
        return load_counts(sys.argv[4])
    finally:
        counts_json.SCAN_MIN_BYTES = 1 << 20
read = best({"compiled": lambda: load_counts(sys.argv[4]),
             "numpy": lambda: plain(lambda: load_counts(sys.argv[4])), "orjson": no_scan})
npz = min(timed(lambda: load_counts(sys.argv[2]))[1:] for _ in range(2))
data = open(sys.argv[4], "rb").read()
with gc_paused():
    assert counts_json.scanned_counts(data) is not None  # the scan took the file
sys.modules["orjson"] = None
_, w_json, c_json = timed(lambda: plain(lambda: Shield.load(sys.argv[3])))
print(json.dumps({"built": built, "old": [w_old, c_old], "write": write, "load": load,
                  "json": [w_json, c_json], "read": read, "npz": npz}))
"""


def side_by_side(spec: str, counts: str, out: str, counts_json: str) -> None:
    env = command_env()
    res = subprocess.run(
        [sys.executable, "-c", AB, spec, counts, out, counts_json],
        check=True, capture_output=True, text=True, env=env, cwd=ROOT,
    )  # fmt: skip
    got = json.loads(res.stdout)
    if not got["built"]:
        print("  (ltlshield._jsonio is not built: its rows below are the Python paths again)")
    size = os.path.getsize(out) / 1e6
    (w_c, c_c), (w_n, c_n), (w_o, c_o) = got["write"]["compiled"], got["write"]["numpy"], got["old"]
    print(
        f"  same process, same shield ({size:.1f} MB; wall / CPU, best of 2): the bytes from the"
        f" arrays by the compiled gather {w_c:.2f} / {c_c:.2f} s = {size / w_c:.0f} MB/s wall,"
        f" {size / c_c:.0f} MB/s of CPU time; by numpy cells {w_n:.2f} / {c_n:.2f} s"
        f" ({c_n / c_c:.1f}x the compiled CPU time); the document as dicts + orjson"
        f" {w_o:.2f} / {c_o:.2f} s ({c_o / c_c:.1f}x; all three byte-identical)",
        flush=True,
    )
    (w_l, c_l), (w_f, c_f), (w_j, c_j) = got["load"]["compiled"], got["load"]["orjson"], got["json"]
    print(
        f"  Shield.load of it: table scanned (compiled) {w_l:.2f} / {c_l:.2f} s ="
        f" {size / w_l:.0f} MB/s wall; parsed by orjson {w_f:.2f} / {c_f:.2f} s"
        f" ({c_f / c_l:.1f}x the compiled CPU time); by json alone {w_j:.2f} / {c_j:.2f} s",
        flush=True,
    )
    mb = os.path.getsize(counts_json) / 1e6
    (w_r, c_r), (w_s, c_s) = got["read"]["compiled"], got["read"]["numpy"]
    (w_or, c_or), (w_npz, c_npz) = got["read"]["orjson"], got["npz"]
    verdict = "ok" if mb / w_r >= 250 else "MISSED"
    print(
        f"  load_counts of counts.json (read, validate; no estimate), best of 2: the table"
        f" scanned by the compiled pass {w_r:.2f} / {c_r:.2f} s = {mb / w_r:.0f} MB/s wall,"
        f" {mb / c_r:.0f} MB/s of CPU time (goal >= 250 in process, wall: {verdict}); by"
        f" numpy {w_s:.2f} / {c_s:.2f} s = {mb / w_s:.0f} MB/s wall ({c_s / c_r:.1f}x the"
        f" compiled CPU time); all of it by orjson {w_or:.2f} / {c_or:.2f} s = {mb / w_or:.0f}"
        f" MB/s wall; the same counts as .npz ({os.path.getsize(counts) / 1e6:.1f} MB)"
        f" {w_npz:.2f} / {c_npz:.2f} s",
        flush=True,
    )


# The floor of any command that reads counts.json and writes shield.json: in one fresh
# interpreter, numpy imported, the counts file's bytes read and as many bytes written the
# command's way (``atomic.write_bytes_atomic``: temp file, fsync, rename).
FLOOR = """
import os, sys, time
t0 = time.perf_counter()
import numpy
t1 = time.perf_counter()
with open(sys.argv[1], "rb") as f:
    data = f.read()
t2 = time.perf_counter()
from ltlshield.atomic import write_bytes_atomic
out = bytes(int(sys.argv[2]))
t3 = time.perf_counter()
write_bytes_atomic(sys.argv[3], [out[i : i + (1 << 20)] for i in range(0, len(out), 1 << 20)])
t4 = time.perf_counter()
print(t1 - t0, t2 - t1, t4 - t3, time.perf_counter() - t0 - (t3 - t2))
"""


def floor(counts: str, out_bytes: int, out: str, repeat: int = 3) -> dict[str, float]:
    """The floor's parts (best of ``repeat`` fresh interpreters each): ``python -c pass``
    (interpreter start), the numpy import, reading ``counts``, writing ``out_bytes`` bytes;
    ``whole``: the floor command's wall time."""
    env, best = command_env(), dict[str, float]()
    for _ in range(repeat):
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", "pass"], check=True, env=env, cwd=ROOT)
        got = {"start": time.perf_counter() - t}
        t = time.perf_counter()
        res = subprocess.run(
            [sys.executable, "-c", FLOOR, counts, str(out_bytes), out],
            check=True, capture_output=True, text=True, env=env, cwd=ROOT,
        )  # fmt: skip
        whole = time.perf_counter() - t
        numpy_s, read_s, write_s, inside = map(float, res.stdout.split())
        got.update(numpy=numpy_s, read=read_s, write=write_s, whole=whole - (inside - numpy_s
                   - read_s - write_s))  # fmt: skip
        best = {k: min(v, best.get(k, v)) for k, v in got.items()}
    return best


def report_floor(r: dict[str, Any], f: dict[str, float]) -> None:
    solve = r["stats"]["timings"]["solve"]
    print(
        f"  floor (fresh interpreters, best of 3): interpreter start {f['start']:.2f} s +"
        f" numpy import {f['numpy']:.2f} s + reading the {r['in_mb']:.1f} MB"
        f" {f['read']:.2f} s ({r['in_mb'] / f['read']:.0f} MB/s) + writing {r['out_mb']:.1f} MB"
        f" (fsync, rename) {f['write']:.2f} s ({r['out_mb'] / f['write']:.0f} MB/s) ="
        f" {f['whole']:.2f} s = {f['whole'] / solve:.1f}x the solve"
        f" ({'above' if f['whole'] > 2 * solve else 'within'} the goal's 2x before any"
        f" work); the command is {r['wall'] / f['whole']:.1f}x its floor"
        f" ({r['wall'] - f['whole']:+.2f} s above it)",
        flush=True,
    )


def load_time(shield: str, compiled: bool = True) -> tuple[float, int]:
    """``Shield.load`` in a fresh interpreter (``compiled=False``: LTLSHIELD_NO_KERNELS=1,
    the orjson path)."""
    env = command_env()
    if not compiled:
        env["LTLSHIELD_NO_KERNELS"] = "1"
    res = subprocess.run(
        [sys.executable, "-c", LOAD, shield],
        check=True, capture_output=True, text=True, env=env, cwd=ROOT,
    )  # fmt: skip
    t, n = res.stdout.split()
    return float(t), int(n)


def report(name: str, r: dict[str, Any]) -> None:
    st, tm = r["stats"], r["stats"]["timings"]
    solve, read = tm["solve"], tm["mdp"]
    stages = {
        "interpreter start": r["startup"],
        "imports": r["imports"],
        "spec": tm.get("spec", 0.0),
        "read+validate+estimate": read,
        "product": tm["product"],
        "solve": solve,
        "rule": tm["rule"],
        "table": tm["table"],
        # the pieces are made while the file is written (since December 2026): one stage
        "shield.json bytes + file write": r["json"] + r["file"],
    }
    # imports happen inside the stages too (lazily): the rest may be negative by that overlap
    rest = r["wall"] - sum(v for k, v in stages.items() if k != "imports") - r["imports"]
    print(
        f"{name} (H = {r['horizon']}): {r['in_mb']:.1f} MB in, {st['product_states']} product"
        f" states, {st['product_transitions']} transitions, shield.json {r['out_mb']:.1f} MB"
    )
    print(
        f"  whole command {r['wall']:.2f} s = {r['wall'] / solve:.1f}x its solve ({solve:.2f} s);"
        f" goal <= 2x: {'ok' if r['wall'] <= 2 * solve else 'MISSED'};"
        f" CPU time of the process {r['cpu']:.2f} s"
    )
    speed = r["in_mb"] / read
    goal = f"; goal >= 50: {'ok' if speed >= 50 else 'MISSED'}" if "json" in name else ""
    written = r["out_mb"] / (r["json"] + r["file"])
    print(
        f"  counts read at {speed:.0f} MB/s{goal}; shield.json written at {written:.0f} MB/s"
        f" (bytes + file write: {written / speed:.1f}x the read rate)"
    )
    print("  stages: " + ", ".join(f"{k} {v:.2f} s" for k, v in stages.items()))
    print(
        f"  other (CLI, stats, overlap of lazy imports) {rest:+.2f} s;"
        f" peak memory {r['rss'] / 1e6:.0f} MB"
        f" ({r['rss'] / st['product_transitions']:.0f} B per product transition)",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=float, default=1e5)
    parser.add_argument("--scale-cells", type=float, default=5e5)
    parser.add_argument("--no-scale", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        spec = os.path.join(tmp, "pit.ltl")
        Path(spec).write_text(SPEC, encoding="utf-8")
        out = os.path.join(tmp, "shield.json")
        js, npz = write_counts(int(args.cells), tmp)
        synth(npz, spec, out)  # a warm-up: fills the bytecode cache (see command_env)
        first = synth(js, spec, out)
        report("counts.json", first)
        report_floor(first, floor(js, os.path.getsize(out), os.path.join(tmp, "floor.json")))
        t_load, n = load_time(out)
        t_plain, _ = load_time(out, compiled=False)
        print(
            f"  Shield.load of that shield.json in a fresh interpreter: {t_load:.2f} s"
            f" ({first['out_mb'] / t_load:.0f} MB/s; without the compiled scan {t_plain:.2f} s)"
        )
        r = synth(js, spec, out, compiled=False)
        print(
            f"  the same command without a bytecode cache (PYTHONDONTWRITEBYTECODE=1): whole"
            f" {r['wall']:.2f} s, imports {r['imports']:.2f} s, CPU time {r['cpu']:.2f} s",
            flush=True,
        )
        report("counts.npz", synth(npz, spec, out))
        side_by_side(spec, npz, out, js)
        report("counts.npz", synth(npz, spec, out, horizon="inf"))
        report("counts.json", synth(js, spec, out, horizon="inf"))
        if not args.no_scale:
            _, npz_big = write_counts(int(args.scale_cells), tmp)
            os.remove(_)
            r = synth(npz_big, spec, out)
            report("scale (counts.npz)", r)
            t_load, n = load_time(out)
            t_plain, _ = load_time(out, compiled=False)
            print(f"  Shield.load of that shield.json ({r['out_mb']:.0f} MB, {n} product states):"
                  f" {t_load:.2f} s in a fresh interpreter ({r['out_mb'] / t_load:.0f} MB/s;"
                  f" without the compiled scan {t_plain:.2f} s)", flush=True)  # fmt: skip
    shutil.rmtree(PYCACHE, ignore_errors=True)
    print(
        "One run on a shared 2-core machine; every command in a fresh interpreter, bytecode"
        " cached (PYTHONPYCACHEPREFIX in a temp folder; see command_env)."
    )


if __name__ == "__main__":
    main()
