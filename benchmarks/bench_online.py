"""Mean cost of a Grid-world training step with the online shield, re-syntheses included.

Runs Q-learning with ``OnlineShield`` (report Algorithm 1) on the Fig. 2 map and prints the
mean wall time per step (goal: < 50 µs), the number of re-syntheses and their total time,
next to the same run without a shield and with the offline shield for comparison, and the
online run once more without any warm start ("online-cold": every re-synthesis builds the
product and runs its H sweeps on the whole of it, as before issue 6's warm start; the warm
path reuses the previous product when the counts only moved probabilities and recomputes
only the H-cone of the changed rows). Unsafe states the skip test answers (shield/skipbound.py:
no decision can change, so no re-synthesis runs) are counted apart; ``--no-skip`` turns the
test off, so every unsafe state re-synthesizes as before it existed (the same log as older
trees, for before/after comparisons of the re-synthesis itself).

Then (issue 14, unless ``--skip-share``) the amortized re-synthesis cost as a share of the bare
environment's step, on the Fig. 2 grid world (``--seeds`` x ``--share-steps`` Q-learning steps,
102 product states) and on MiniGrid LavaCrossingS9N1 (``--minigrid-steps``, if minigrid is
installed: a new random layout per episode, states found online, ~7.4k product states after
30k steps): the bare ``env.step`` (random actions, no agent, no shield; sampled twice before
the variants and once after each, the shares divide by the five samples' median), the total
time of the re-syntheses and skip tests in the log per training step and as % of the bare step (goal
<= 5 %), by reason and kind, the share of re-syntheses that ran and changed a decision (goal
>= 50 %), and at every skip a full synthesis from the same counts checking that no decision
was lost (``--no-check`` leaves it out; its time is never in the log). Three runs each: the
skip test on (skips absorbed into the solver state, shield/absorb.py), on without absorbing
(the rows of a skip stay to be tested again), and off. Before them, untimed, a warm-up: each
of the three once for ``--warm-up`` steps (default 3 000; 0: none) in the same process, so
that the first triggers of a process (lazily imported modules compiled -- no bytecode cache
on this machine --, first calls: 7-13 ms for the first new-state trigger) fall in no timed
variant (they used to land in whichever ran first, the skip test on). ``--unbounded``: the same with
unbounded rules (the skip test of shield/skipunbounded.py: with absorption the incremental
unbounded solve, without it the fixed-point bound).

Then (``--big``, default sizes 10^4 and 10^5 cells) the warm start on larger generated models:
slippery grids (``mdp.generate.grid_mdp``) with the 3-state monitor of bench_solver.py,
max-risk, H = 5; each re-synthesis changes the probabilities of a few rows (as new counts
would) and is timed warm (``warm_start`` + ``changed_rows``) and from scratch, total and solve
stage, checking that both give the same values bit for bit.

    python benchmarks/bench_online.py [--steps 300000] [--seeds 3] [--big 1e4 1e5 | --big]
                                      [--no-skip] [--share-steps 30000] [--minigrid-steps 30000]
                                      [--skip-online] [--skip-share] [--no-check] [--unbounded]
                                      [--stages] [--margins]

``--margins``: in the MiniGrid run with the skip test on, at every finite-horizon test with
a row of cost c > 0 the least decision margin on its cone (the widest uniform interval
around Q that keeps every decision there, by skipbound's own comparison) against skipbound's
bound and a *drift budget* H · max d/2 over the changed rows (issue 14, sixth session: a
budget that would skip a test without reading the rows must stay below that margin; this
run's timings then include the probe, so quote them from a run without it).

``--stages``: in the MiniGrid runs with the skip test on and off (the absorbing ones), the
CPU time per call of the skip test's stages (row estimates, the product rows, the rows
applied, the exact check — ``_exact_compiled`` when compiled, ``_recomputed`` otherwise —,
the absorption, ``Skipper.check_rows`` as a whole) and of a re-synthesis's work around
``Synthesizer.run`` (``counts``, the settle of deferred skips, ``_set_table``), and inside the
"new state" re-syntheses alone (``new state: ...``) ``Synthesizer.run`` and its stages (the
incremental estimate, product update, graph analyses, warm solve, decision, table arrays,
document parts, runtime table, reachable set, stats) and the table diff and cursor rebind
after it, each function wrapped by a process-time counter for that run only.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import statistics
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

import ltlshield.shield.synthesis as synthesis
from ltlshield.envs.gridmap import load_map
from ltlshield.experiments.config import TrainConfig
from ltlshield.experiments.train import train
from ltlshield.logic.parser import load_spec_or_formula
from ltlshield.mdp.generate import grid_mdp
from ltlshield.mdp.model import MDP
from ltlshield.solve import safety_values
from ltlshield.solve.warm import warm_safety_values

ROOT = Path(__file__).resolve().parents[1]
GOAL_US = 50.0


def _no_finite_warm(*args: Any, **kwargs: Any) -> None:
    return None


def online_runs(gmap: Any, spec: Any, args: argparse.Namespace) -> None:
    from ltlshield.shield.online import OnlineShield

    defaults = OnlineShield.__init__.__kwdefaults__
    assert defaults is not None
    skip_default = defaults["skip_unchanged"]
    for kind in ("none", "offline", "online", "online-cold"):
        per_step: list[float] = []
        done: list[dict[str, Any]] = []  # log entries of re-syntheses that ran
        skipped: list[dict[str, Any]] = []  # unsafe states the skip test answered
        saved = synthesis._warm_finite, synthesis._same_graph_product
        if kind == "online-cold":
            synthesis._warm_finite = _no_finite_warm
            synthesis._same_graph_product = _no_finite_warm
        if args.no_skip:  # the training loop builds its OnlineShield with the defaults
            defaults["skip_unchanged"] = False
        try:
            for seed in range(args.seeds):
                shield = "online" if kind.startswith("online") else kind
                r = train(gmap, spec, TrainConfig(shield=shield, steps=args.steps, seed=seed))
                per_step.append(r.us_per_step)
                for e in r.resynthesis_log:
                    (skipped if e.get("kind") == "skipped" else done).append(e)
        finally:
            synthesis._warm_finite, synthesis._same_graph_product = saved
            defaults["skip_unchanged"] = skip_default
        line = f"{kind:11s} {statistics.fmean(per_step):6.1f} µs/step (runs: "
        line += ", ".join(f"{x:.1f}" for x in per_step) + ")"
        if kind.startswith("online"):
            print(line + "\n" + _resynthesis_line(done, skipped, args.steps * args.seeds))
            verdict = "meets" if statistics.fmean(per_step) < GOAL_US else "MISSES"
            print(f"            {verdict} the goal of {GOAL_US:.0f} µs per step")
        else:
            print(line)


def _resynthesis_line(done: list[dict[str, Any]], skipped: list[dict[str, Any]], steps: int) -> str:
    """Count, mean and median wall time of the re-syntheses that ran (and of the skipped)."""
    t = [e["seconds"] for e in done]
    n, total = len(t), sum(t)
    line = (
        f"            {n} re-syntheses in {total:.3f} s: {1e3 * total / max(n, 1):.2f} ms each "
        f"(median {1e3 * statistics.median(t) if t else 0:.2f}), "
        f"{1e6 * total / steps:.1f} µs/step of the mean; "
        f"{statistics.fmean(e['recomputed'] for e in done) if done else 0:.0f} states "
        "recomputed on average"
    )
    if skipped:
        ts = sum(e["seconds"] for e in skipped)
        line += f"; {len(skipped)} skipped by the skip test ({1e3 * ts / len(skipped):.2f} ms each)"
    return line


def allowed_sets(table: Any) -> dict[tuple[int, str], frozenset[str]]:
    """As shield/skipaudit.py (written out: the benchmark also runs on older trees)."""
    return {(q, s): e[1] for q, row in enumerate(table.entries) for s, e in row.items()}


IN_TRIGGER = [""]  # the reason of the timed trigger running (skip test, re-synthesis), not audits


def checked_shield(check: bool, absorb: bool = True, **kwargs: Any) -> Any:
    """An ``OnlineShield`` that keeps the process time of each log entry and (``check``)
    audits every skip as shield/skipaudit.py does (a full synthesis from the same counts,
    after the entry is timed, so its time is not counted). ``absorb=False``: skips are not
    absorbed into the solver state (shield/absorb.py; their rows stay to be tested again, as
    before absorption existed)."""
    from ltlshield.shield.online import OnlineShield

    class Timed(OnlineShield):
        lost = 0
        checked = 0
        retabled_lost = 0  # re-syntheses that only built the table (Resynthesis.retabled)
        retabled_checked = 0
        cpu: list[float]  # process time per log entry (the log has wall time)

        def _resynthesize(self, reason: str, s: str, q: int, action: str) -> bool:
            t = time.process_time()
            IN_TRIGGER[0] = reason  # (the stage counters count only what a trigger does)
            try:
                done = super()._resynthesize(reason, s, q, action)
            finally:
                IN_TRIGGER[0] = ""
            self.cpu.append(time.process_time() - t)
            if check:  # the audit, after the timing
                self._audit()
            return done

        def _audit(self) -> None:
            retabled = getattr(self.log[-1], "retabled", False)
            if self.log[-1].kind == "skipped" or retabled:
                from ltlshield.shield.synthesis import Synthesizer

                full = Synthesizer(self._parts, self._synth.rule, warn_unlabelled=False)
                full.initial_states = tuple(self._starts)
                fresh = full.run(self.counts(), warm=False)
                assert self.table is not None
                lost = allowed_sets(fresh) != allowed_sets(self.table)
                if retabled:  # a table built from a failed skip test's values: values too
                    from ltlshield.shield.skipaudit import same_values

                    self.retabled_lost += lost or not same_values(fresh, self.table)
                    self.retabled_checked += 1
                    return
                self.lost += lost
                self.checked += 1

    shield = Timed(**kwargs)
    shield.cpu = [0.0] * len(shield.log)
    if not absorb:
        from ltlshield.shield.skipunbounded import OnlineSkipper

        shield._skipper = OnlineSkipper(absorb=False)
    return shield


# (name, skip_unchanged, absorb) of the share section's runs
VARIANTS = (
    ("skip test on ", True, True),
    ("not absorbing", True, False),
    ("skip test off", False, True),
)


def bare_step_us(env: Any, steps: int, seed: int = 0) -> tuple[float, float]:
    """Mean µs of ``env.step`` with uniformly random actions, wall and CPU (process time),
    resets included (rare)."""
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).integers(int(env.action_space.n), size=steps).tolist()
    wall, cpu = time.perf_counter(), time.process_time()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return (1e6 * (time.perf_counter() - wall) / steps,
            1e6 * (time.process_time() - cpu) / steps)  # fmt: skip


class BareSteps:
    """The bare ``env.step`` sampled several times over a share run (twice before the variants,
    ``sample_twice``, and once after each one): the machine's speed moves within minutes (one
    20 000-step sample gave ~14 or ~30 µs on the eleventh session's machine), so the shares
    divide by the samples' median and the report states their spread."""

    def __init__(self, env: Any, steps: int) -> None:
        self.env, self.steps = env, steps
        self.samples: list[tuple[float, float]] = []  # (wall, CPU) µs per step

    def sample(self) -> None:
        self.samples.append(bare_step_us(self.env, self.steps))

    def sample_twice(self) -> None:
        """Two samples before the variants, so that with one after each of the three the
        count is odd (5) and the median is a measured sample, not the mean of two modes (the
        samples on this machine are bimodal: ~15-17 or ~27-29 µs per MiniGrid step)."""
        self.sample()
        self.sample()

    def median(self) -> tuple[float, float]:
        """(wall, CPU) µs per bare step: the median of each over the samples so far."""
        return (statistics.median(w for w, _ in self.samples),
                statistics.median(c for _, c in self.samples))  # fmt: skip

    def describe(self) -> str:
        wall, cpu = self.median()
        cpus = [c for _, c in self.samples]
        in_order = ", ".join(f"{c:.2f}" for c in cpus)
        return (
            f"bare env.step {wall:.2f} µs wall, {cpu:.2f} µs CPU: the median of "
            f"{len(self.samples)} samples of {self.steps:,} steps (two before the variants, "
            f"one after each variant; CPU {min(cpus):.2f}-{max(cpus):.2f}, in order: {in_order})"
        )


def share_report(name: str, bare: tuple[float, float], steps: int, shields: list[Any]) -> None:
    """Amortized re-synthesis cost (skip tests included) per training step, CPU time (the
    machine is shared: wall times carry other processes' load) and wall time (the log's)."""
    log = [e for sh in shields for e in sh.log]
    cpu_of = [c for sh in shields for c in sh.cpu]
    seconds, cpu = sum(e.seconds for e in log), sum(cpu_of)
    done = [e for e in log if e.kind != "skipped"]
    changed = sum(e.decisions > 0 for e in done)
    share = 100 * changed / len(done) if done else float("nan")
    lost, checked = sum(s.lost for s in shields), sum(s.checked for s in shields)
    r_lost = sum(getattr(s, "retabled_lost", 0) for s in shields)
    r_checked = sum(getattr(s, "retabled_checked", 0) for s in shields)
    states = max(int(sh.table.stats.get("product_states", 0)) for sh in shields)
    per_cpu, per_wall = 1e6 * cpu / steps, 1e6 * seconds / steps
    print(
        f"  {name}: {len(log)} unsafe states, {len(log) - len(done)} skipped ("
        f"{sum(getattr(e, 'absorbed', False) for e in log)} absorbed), {len(done)} "
        f"re-syntheses; CPU {cpu:.3f} s = {per_cpu:.2f} µs per training step = "
        f"{100 * per_cpu / bare[1]:.1f} % of the bare env step's CPU (wall: {seconds:.3f} s, "
        f"{100 * per_wall / bare[0]:.1f} %; goal <= 5 %); {changed} of {len(done)} "
        f"re-syntheses changed a decision ({share:.0f} %, goal >= 50 %); skips checked "
        f"against a full synthesis: {checked}, decisions lost: {lost}; tables built from "
        f"a failed skip test's values checked (allowed sets and values): {r_checked}, "
        f"differing: {r_lost}; product {states:,} states at the end"
    )
    kinds: dict[tuple[str, str], list[float]] = {}
    for e, c in zip(log, cpu_of, strict=True):
        kind = "retabled" if getattr(e, "retabled", False) else e.kind
        kinds.setdefault((e.reason, kind), []).append(c)
    for (reason, kind), t in sorted(kinds.items()):
        print(f"      {reason:9s} {kind:11s} {len(t):4d} x {1e3 * statistics.fmean(t):6.2f} ms "
              f"CPU (median {1e3 * statistics.median(t):.2f}), {sum(t):.3f} s")  # fmt: skip
    why: dict[str, int] = {}
    for e in done:
        if e.not_skipped:
            why[e.not_skipped] = why.get(e.not_skipped, 0) + 1
    if why:
        print("      not skipped: " + "; ".join(f"{n} x {w}" for w, n in sorted(why.items())))


def warm_up(run: Any, steps: int) -> None:
    """Each variant once for ``steps`` training steps, untimed and unaudited (``run(name,
    skip, absorb, steps)``: the share section's own run), before the timed ones: the
    process's first triggers (lazy imports compiled, first calls) then cost nothing in them."""
    if steps > 0:
        for name, skip, absorb in VARIANTS:
            run(name, skip, absorb, steps)


def share_gridworld(args: argparse.Namespace) -> None:
    from ltlshield.envs.abstraction import nominal_prior
    from ltlshield.envs.gridmap import cell_name
    from ltlshield.envs.gridworld import GridWorld

    gmap = load_map(args.map)
    spec = load_spec_or_formula(str(ROOT / "specs" / "gridworld.ltl"))
    bare = BareSteps(GridWorld(gmap), 50_000)
    free = [cell_name(c) for c in map(gmap.cell_of, range(gmap.n_cells)) if c not in gmap.walls]

    def run(name: str, skip: bool, absorb: bool, steps: int, check: bool = False) -> list[Any]:
        shields = []
        for seed in range(args.seeds):
            cfg = TrainConfig(shield="online", steps=steps, seed=seed)
            sh = checked_shield(
                check, absorb, spec=spec, prior=nominal_prior(gmap),
                prior_weight=cfg.prior_weight, initial_states=free,
                min_new_samples=cfg.min_new_samples, mode="max-risk", delta=cfg.delta,
                horizon=None if args.unbounded else cfg.horizon, skip_unchanged=skip,
            )  # fmt: skip
            train(gmap, spec, cfg, shield=sh)
            shields.append(sh)
        return shields

    warm_up(run, args.warm_up)
    bare.sample_twice()
    runs: list[tuple[str, list[Any]]] = []
    for name, skip, absorb in VARIANTS:
        runs.append((name, run(name, skip, absorb, args.share_steps, not args.no_check)))
        bare.sample()
    print(f"\nre-synthesis share, {args.map.name}: {args.seeds} seeds x {args.share_steps:,} "
          f"steps (Q-learning, max-risk, H = {'unbounded' if args.unbounded else 5}); "
          f"{bare.describe()}")  # fmt: skip
    for name, shields in runs:
        share_report(name, bare.median(), args.share_steps * args.seeds, shields)


# the skip test's stages timed by --stages: (module, owner attribute or "", function)
STAGES = (
    ("ltlshield.shield.online_model", "OnlineModel", "row_estimates"),
    ("ltlshield.shield.skipunbounded", "", "_changed_product_rows"),
    ("ltlshield.shield.skipunbounded", "", "apply_rows"),
    ("ltlshield.shield.skipunbounded", "", "incremental_fixed"),
    ("ltlshield.shield.skipunbounded", "", "absorb"),
    ("ltlshield.shield.skipunbounded", "", "absorb_deferred"),
    ("ltlshield.shield.skipbound", "", "_recomputed"),
    ("ltlshield.shield.skipbound", "", "_changed_product_rows"),
    ("ltlshield.shield.skipbound", "", "_exact_compiled"),
    ("ltlshield.shield.skipbound", "Skipper", "check_rows"),
    ("ltlshield.shield.absorb", "", "with_rows"),
    ("ltlshield.shield.absorb", "", "graph_step"),
    ("ltlshield.shield.absorb", "", "table_update"),
    ("ltlshield.shield.absorb", "", "reachable_update"),
    # and what a re-synthesis does around Synthesizer.run
    ("ltlshield.shield.online_model", "OnlineModel", "counts"),
    ("ltlshield.shield.skipunbounded", "OnlineSkipper", "settle"),
    ("ltlshield.shield.online", "OnlineShield", "_set_table"),
    # and a failed skip test's values absorbed, only the table built (OnlineShield._retable)
    ("ltlshield.shield.skipunbounded", "", "finishable"),
    ("ltlshield.shield.skipunbounded", "", "retable"),
    ("ltlshield.shield.synthesis", "Synthesizer", "retabled"),
    ("ltlshield.shield.online_retable", "", "table_changes"),
)

# the stages of a "new state" re-synthesis timed by --stages (inside those triggers only,
# reported as "new state: <name>"): Synthesizer.run and its stages, and what follows it
NEW_STATE_STAGES = (
    ("ltlshield.shield.synthesis", "Synthesizer", "run"),
    ("ltlshield.shield.resynth", "", "estimate_rows"),
    ("ltlshield.product_update", "", "update_product"),
    ("ltlshield.shield.synthesis", "", "graph_step"),
    ("ltlshield.shield.synthesis", "", "_warm_finite"),
    ("ltlshield.shield.synthesis", "", "incremental_decision"),
    ("ltlshield.shield.synthesis", "", "table_update"),
    ("ltlshield.shield.synthesis", "", "_assemble"),
    ("ltlshield.shield.synthesis", "ShieldTable", "__init__"),
    ("ltlshield.shield.synthesis", "", "reachable_update"),
    ("ltlshield.shield.synthesis", "", "_stats"),
    ("ltlshield.shield.online", "", "table_changes"),
    ("ltlshield.shield.runtime", "ShieldCursor", "rebind"),
)


@contextlib.contextmanager
def stage_timers(on: bool) -> Iterator[dict[str, list[float]]]:
    """Wrap the ``STAGES`` functions (``on``) by process-time counters; restored on exit."""
    import importlib

    times: dict[str, list[float]] = {}
    saved: list[tuple[Any, str, Any]] = []
    stages = [(*x, "") for x in STAGES] + [(*x, "new state") for x in NEW_STATE_STAGES]
    for mod_name, owner, name, only in stages if on else ():
        try:
            mod = importlib.import_module(mod_name)
        except ModuleNotFoundError:  # an older tree without that module
            continue
        target = getattr(mod, owner) if owner else mod
        fn = getattr(target, name, None)
        if fn is None:  # an older tree without that stage
            continue
        key = f"{only}: {owner + '.' if owner else ''}{name}" if only else name

        def timed(*a: Any, _fn: Any = fn, _key: str = key, _only: str = only, **k: Any) -> Any:
            t = time.process_time()
            try:
                return _fn(*a, **k)
            finally:
                # (not the audit's full synthesis and counts(); ``_only``: in those triggers)
                if IN_TRIGGER[0] and (not _only or IN_TRIGGER[0] == _only):
                    times.setdefault(_key, []).append(time.process_time() - t)

        saved.append((target, name, fn))
        setattr(target, name, timed)
    try:
        yield times
    finally:
        for target, name, fn in saved:
            setattr(target, name, fn)


def least_margin(product: Any, q: np.ndarray, cone: np.ndarray, rule: Any, region: Any) -> float:
    """The widest uniform interval around every Q of ``cone`` (rows of ``q``) that keeps its
    decisions (skipbound._same_decisions, bisected): the budget a drift bound must stay under."""
    from ltlshield.shield.skipbound import _same_decisions

    lo, hi = 0.0, 1.0
    if _same_decisions(product, q, q, np.full_like(q, lo), cone, rule, region):
        return 0.0
    for _ in range(40):
        mid = (lo + hi) / 2
        same = not _same_decisions(product, q, q, np.full_like(q, mid), cone, rule, region)
        lo, hi = (mid, hi) if same else (lo, mid)
    return lo


@contextlib.contextmanager
def margin_probe(on: bool) -> Iterator[list[tuple[float, float, float]]]:
    """(``--margins``) At every finite-horizon skip test with a row of cost c > 0, the least
    decision margin on the cone, skipbound's bound (max bQ) and a drift budget H · max d/2 over
    the changed rows (d: the L1 distance the test sees; any budget built from per-observation
    bounds is at least this)."""
    import ltlshield.shield.skipbound as sb

    found: list[tuple[float, float, float]] = []
    plain = sb.decisions_fixed

    def probed(product: Any, V: Any, Q: Any, region: Any, rule: Any, new: Any, reverse: Any,
               *a: Any, **k: Any) -> Any:  # fmt: skip
        out = plain(product, V, Q, region, rule, new, reverse, *a, **k)
        if not (IN_TRIGGER[0] and rule.horizon and not rule.robust and new.rows.size):
            return out
        rows = sb._changed_product_rows(product, V, new)
        if isinstance(rows, str) or not (rows.cost > 0).any():
            return out
        cone = sb._cone(product, rows, rule.horizon, reverse() if callable(reverse) else reverse)
        q = np.asarray(Q, dtype=np.float64).reshape(-1, product.n_actions)[cone]
        bound = float(sb._bound(product, rows, rule.horizon, cone).max(initial=0.0))
        budget = rule.horizon * float(rows.half_d.max(initial=0.0))
        found.append((least_margin(product, q, cone, rule, region), bound, budget))
        return out

    if on:
        sb.decisions_fixed = probed
    try:
        yield found
    finally:
        sb.decisions_fixed = plain


def margin_report(found: list[tuple[float, float, float]]) -> None:
    if not found:
        return
    margin, bound, budget = (sorted(x) for x in zip(*found, strict=True))
    decides = sum(b + 1e-13 < m for m, _, b in found)
    print(f"      drift budget (H · max d/2 of the changed rows) below the least decision "
          f"margin on the cone: {decides} of {len(found)} tests; medians: margin "
          f"{statistics.median(margin):.4f}, skipbound's bound {statistics.median(bound):.4f}, "
          f"budget {statistics.median(budget):.4f}")  # fmt: skip


def share_minigrid(args: argparse.Namespace) -> None:
    try:
        import minigrid  # noqa: F401
    except ImportError:
        print("\nMiniGrid: not installed (pip install 'ltlshield[minigrid]'), skipped")
        return
    from ltlshield.experiments.gym_setup import GymConfig, build_shield, make_env
    from ltlshield.experiments.gym_train import train_gym
    from ltlshield.shield.online import OnlineShield

    base = GymConfig(adapter="minigrid", map="LavaCrossingS9N1", shield="online",
                     steps=args.minigrid_steps, eval_episodes=0)  # fmt: skip
    _, env = make_env(base)
    bare = BareSteps(env, 20_000)

    def shield_fn(skip: bool, absorb: bool, made: list[Any], check: bool) -> Any:
        def fn(adapter: Any) -> Any:
            plain = build_shield(adapter, base)
            assert isinstance(plain, OnlineShield)
            sh = checked_shield(
                check, absorb, spec=plain._parts, prior=plain.prior,
                actions=plain.actions, labels=plain.labels, prior_weight=plain.prior_weight,
                min_new_samples=plain.min_new_samples, skip_unchanged=skip,
                rule=replace(plain.rule, horizon=None) if args.unbounded else plain.rule,
            )  # fmt: skip
            made.append(sh)
            return sh

        return fn

    def untimed(name: str, skip: bool, absorb: bool, steps: int) -> None:
        train_gym(replace(base, steps=steps), shield_fn=shield_fn(skip, absorb, [], False))

    warm_up(untimed, args.warm_up)
    bare.sample_twice()
    runs: list[tuple[str, list[Any], list[Any], dict[str, list[float]]]] = []
    for name, skip, absorb in VARIANTS:
        made: list[Any] = []
        fn = shield_fn(skip, absorb, made, not args.no_check)
        with (
            stage_timers(args.stages and absorb) as times,
            margin_probe(args.margins and skip and absorb) as margins,
        ):
            train_gym(base, shield_fn=fn)
        runs.append((name, made, margins, times))
        bare.sample()
    print(f"\nre-synthesis share, MiniGrid LavaCrossingS9N1 (10 % action noise): "
          f"{args.minigrid_steps:,} steps (Q-learning, max-risk δ = {base.delta}, "
          f"H = {'unbounded' if args.unbounded else base.horizon}); {bare.describe()}")  # fmt: skip
    for name, made, margins, times in runs:
        share_report(name, bare.median(), args.minigrid_steps, made)
        margin_report(margins)
        if times:
            print("      stages (CPU per call): " + "; ".join(
                f"{k} {len(t)} x {1e3 * statistics.fmean(t):.3f} ms" for k, t in times.items()
            ))  # fmt: skip


def perturb(mdp: MDP, rng: np.random.Generator, n_rows: int) -> tuple[MDP, np.ndarray]:
    """New probabilities (same successors) in ``n_rows`` random known rows."""
    known = np.flatnonzero(mdp.known)
    rows = np.sort(rng.choice(known, size=n_rows, replace=False))
    prob = mdp.prob.copy()
    for r in rows.tolist():
        lo, hi = int(mdp.row_ptr[r]), int(mdp.row_ptr[r + 1])
        w = rng.integers(1, 20, size=hi - lo).astype(np.float64)
        prob[lo:hi] = w / w.sum()
    return dataclasses.replace(mdp, prob=prob), rows


def big_models(sizes: list[float], rounds: int, n_changed: int) -> None:
    from bench_solver import monitor  # the 3-state monitor (same directory)

    aut = monitor()
    opts: dict[str, Any] = {"mode": "max-risk", "delta": 0.1, "horizon": 5}
    print(f"\ngenerated grids, max-risk H = 5, {n_changed} changed rows per re-synthesis, "
          f"{rounds} re-syntheses (ms: mean total / mean solve stage)")  # fmt: skip
    for size in sizes:
        side = max(2, round(math.sqrt(size)))
        mdp = grid_mdp(side, side, seed=1)
        rng = np.random.default_rng(0)
        prev = synthesis.synthesize(aut, mdp, **opts)
        warm_t, warm_s, cold_t, cold_s, recomputed = [], [], [], [], []
        warm_v, cold_v = [], []
        for _ in range(rounds):
            mdp, rows = perturb(mdp, rng, n_changed)
            t = time.perf_counter()
            warm = synthesis.synthesize(aut, mdp, warm_start=prev, changed_rows=rows, **opts)
            warm_t.append(time.perf_counter() - t)
            t = time.perf_counter()
            cold = synthesis.synthesize(aut, mdp, **opts)
            cold_t.append(time.perf_counter() - t)
            warm_s.append(warm.stats["timings"]["solve"])
            cold_s.append(cold.stats["timings"]["solve"])
            info = warm.stats["warm_start"]
            assert info["used"]
            recomputed.append(info["recomputed_states"])
            w, c = synthesis.solver_state(warm), synthesis.solver_state(cold)
            assert w is not None and c is not None and c.product is not None
            perm = c.product.index_of(w.s_of, w.q_of)
            assert np.array_equal(w.V.view(np.int64), c.V[perm].view(np.int64))
            assert np.array_equal(w.Q.view(np.int64), c.Q[perm].view(np.int64))
            # the value computation alone (same inputs as inside synthesize)
            p, region = c.product, c.almost_sure
            ps = synthesis.solver_state(prev)
            assert ps is not None and ps.product is not None
            t = time.perf_counter()
            warm_safety_values(
                p, 5, ps.product, ps.V, ps.Q, region=region,
                previous_region=ps.almost_sure, changed_rows=rows,
                previous_reverse=ps.reverse,
            )  # fmt: skip
            warm_v.append(time.perf_counter() - t)
            t = time.perf_counter()
            safety_values(p, 5, region=region)
            cold_v.append(time.perf_counter() - t)
            prev = warm
        n = prev.stats["product_states"]
        print(
            f"{side}x{side} grid, {n:,} product states: warm {1e3 * statistics.fmean(warm_t):.1f}"
            f" / {1e3 * statistics.fmean(warm_s):.1f} ms, from scratch "
            f"{1e3 * statistics.fmean(cold_t):.1f} / {1e3 * statistics.fmean(cold_s):.1f} ms; "
            f"{statistics.fmean(recomputed):.0f} states recomputed on average (values equal)\n"
            f"    values alone (V_5, Q_5): warm {1e3 * statistics.fmean(warm_v):.1f} ms, "
            f"from scratch {1e3 * statistics.fmean(cold_v):.1f} ms"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300_000)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--map", type=Path, default=ROOT / "specs" / "gridworld-fig2.map")
    ap.add_argument("--big", type=float, nargs="*", default=[1e4, 1e5],
                    help="generated model sizes (cells); none given: skip")  # fmt: skip
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--changed", type=int, default=3)
    ap.add_argument("--skip-online", action="store_true")
    ap.add_argument("--skip-share", action="store_true", help="leave out the share section")
    ap.add_argument("--share-steps", type=int, default=30_000)
    ap.add_argument("--minigrid-steps", type=int, default=30_000)
    ap.add_argument("--unbounded", action="store_true",
                    help="share section with unbounded rules (horizon None)")  # fmt: skip
    ap.add_argument("--warm-up", type=int, default=3_000,
                    help="share section: each variant's untimed steps first (0: none)")  # fmt: skip
    ap.add_argument("--no-check", action="store_true",
                    help="do not compare skips with a full synthesis (share section)")  # fmt: skip
    ap.add_argument(
        "--stages",
        action="store_true",
        help="MiniGrid, skip test on and off: CPU per call of the skip test's and the "
        "re-synthesis's stages",
    )
    ap.add_argument(
        "--margins",
        action="store_true",
        help="MiniGrid, skip test on: at every finite-horizon test the least decision margin on "
        "the cone against skipbound's bound and a drift budget (not timed: the probe's work is "
        "inside the triggers)",
    )
    ap.add_argument("--no-skip", action="store_true",
                    help="online runs without the skip test (skip_unchanged=False): every "
                         "unsafe state re-synthesizes, as before issue 14")  # fmt: skip
    args = ap.parse_args()
    if not args.skip_online:
        gmap = load_map(args.map)
        spec = load_spec_or_formula(str(ROOT / "specs" / "gridworld.ltl"))
        print(f"map {args.map.name}, {args.steps:,} training steps per run, {args.seeds} seeds")
        online_runs(gmap, spec, args)
    if not args.skip_share:
        share_gridworld(args)
        share_minigrid(args)
    if args.big:
        big_models(args.big, args.rounds, args.changed)


if __name__ == "__main__":
    main()
