"""The continuous study as text: its section of docs/results.md, generated from the measured
numbers (so the claims cannot drift from them), and the marked-section splice that keeps
it when the rest of the page is regenerated."""

from __future__ import annotations

import math
import re
import statistics
from collections.abc import Sequence
from typing import Any

from ltlshield.experiments.report import markdown_table
from ltlshield.experiments.summary import ConfigSummary, summarize

LABELS = {
    "none": "learner alone",
    "offline": "offline shield (spec + nominal abstract model)",
    "online": "online shield, plain counts of abstract transitions",
    "pseudo": "online shield, kernel pseudo-counts",
}


def begin_marker(name: str) -> str:
    return f"<!-- section:{name} -->"


def end_marker(name: str) -> str:
    return f"<!-- /section:{name} -->"


def replace_section(text: str, name: str, body: str) -> str:
    """``text`` with the section ``name`` (between its markers) replaced by ``body``, or
    ``body`` appended in markers when the page has no such section yet.

    >>> page = replace_section("# Results\\n", "x", "## X\\none")
    >>> again = replace_section(page, "x", "## X\\ntwo")
    >>> again.count("two"), "one" in again, again.startswith("# Results")
    (1, False, True)
    """
    block = f"{begin_marker(name)}\n{body.rstrip()}\n{end_marker(name)}"
    pattern = re.compile(
        re.escape(begin_marker(name)) + r".*?" + re.escape(end_marker(name)), re.DOTALL
    )
    if pattern.search(text):
        return pattern.sub(lambda _: block, text, count=1)
    sep = "" if not text else ("\n" if text.endswith("\n") else "\n\n")
    return f"{text}{sep}\n{block}\n" if text else f"{block}\n"


def marked_sections(text: str) -> dict[str, str]:
    """Every marked section of a page, ``{name: body}`` (to carry over on regeneration)."""
    out = {}
    for m in re.finditer(
        r"<!-- section:([\w.-]+) -->\n(.*?)\n<!-- /section:\1 -->", text, re.DOTALL
    ):
        out[m.group(1)] = m.group(2)
    return out


def keep_sections(old: str, new: str) -> str:
    """``new`` with every marked section of ``old`` that ``new`` lacks appended."""
    for name, body in marked_sections(old).items():
        if begin_marker(name) not in new:
            new = replace_section(new, name, body)
    return new


def estimate_rows(
    results: Sequence[tuple[Any, dict[str, Any]]],
) -> list[tuple[str, str, float, float, float]]:
    """(configuration, bomb, mean learned P(stay | bomb, down), true failure, mean weight)."""
    acc: dict[tuple[str, str], list[tuple[float, float, float]]] = {}
    for r, est in results:
        for bomb, e in est["bombs"].items():
            acc.setdefault((r.shield, bomb), []).append((e["p_stay"], e["true_fail"], e["weight"]))
    return [
        (
            kind,
            bomb,
            statistics.fmean(v[0] for v in vals),
            vals[0][1],
            statistics.fmean(v[2] for v in vals),
        )
        for (kind, bomb), vals in acc.items()
    ]


def _mean_sd(values: Sequence[float]) -> str:
    vals = [v for v in values if not math.isnan(v)]
    if not vals:
        return "n/a"
    sd = statistics.stdev(vals) if len(vals) > 1 else 0.0
    return f"{statistics.fmean(vals):.3f} ± {sd:.3f}"


def _estimate_table(results: Sequence[tuple[Any, dict[str, Any]]], delta: float) -> str:
    acc: dict[tuple[str, str], list[dict[str, float]]] = {}
    for r, est in results:
        for bomb, e in est["bombs"].items():
            acc.setdefault((r.shield, bomb), []).append(e)
    lines = [
        "| configuration | bomb | failure p of its region | learned P(stay \\| bomb, down) | "
        f"weight behind it (prior + data) | shield's risk of stepping onto it (δ = {delta}) |",
        "|---|---|---|---|---|---|",
    ]
    for (kind, bomb), vals in acc.items():
        lines.append(
            f"| {kind} | {bomb} | {vals[0]['true_fail']:.1f} | "
            f"{_mean_sd([v['p_stay'] for v in vals])} | "
            f"{statistics.fmean(v['weight'] for v in vals):.0f} | "
            f"{_mean_sd([v.get('entry_risk', math.nan) for v in vals])} |"
        )
    return "\n".join(lines)


def same_data_rows(results: Sequence[tuple[Any, dict[str, Any]]]) -> list[list[str]]:
    """Plain counts vs kernel pseudo-counts on identical data: per bomb and checkpoint, the
    mean absolute error of P(stay | bomb, down) against the reference (all runs' plain counts
    at their end, pooled) and the mean (pseudo-)samples behind each estimate."""
    snaps = [est.get("same_data", []) for _, est in results]
    bombs = sorted({k.split(" ")[0] for ss in snaps for snap in ss for k in snap if k != "step"})
    rows = []
    for bomb in bombs:
        stay = total = 0.0
        for ss in snaps:
            if ss and ss[-1].get(f"{bomb} plain p_stay") is not None:
                n = ss[-1][f"{bomb} plain samples"]
                stay += ss[-1][f"{bomb} plain p_stay"] * n
                total += n
        if not total:
            continue
        ref = stay / total
        for k in range(max(len(ss) for ss in snaps)):
            cells = [f"{bomb}", f"{ref:.3f}"]
            step = None
            for name in ("plain", "kernel"):
                errs, ns = [], []
                for ss in snaps:
                    if k < len(ss):
                        step = ss[k]["step"]
                        p = ss[k].get(f"{bomb} {name} p_stay")
                        ns.append(ss[k].get(f"{bomb} {name} samples", 0.0))
                        if p is not None:
                            errs.append(abs(p - ref))
                err = f"{statistics.fmean(errs):.3f}" if errs else "n/a"
                cells.append(f"{err} ({statistics.fmean(ns):.0f})")
            rows.append([cells[0], f"{step:,}", cells[1], *cells[2:]])
    return rows


def _same_data_table(results: Sequence[tuple[Any, dict[str, Any]]]) -> str:
    lines = [
        "| bomb | after step | reference P(stay \\| bomb, down) | plain counts: mean error "
        "(samples) | kernel pseudo-counts: mean error (pseudo-samples) |",
        "|---|---|---|---|---|",
    ]
    lines += ["| " + " | ".join(r) + " |" for r in same_data_rows(results)]
    return "\n".join(lines)


def _share(s: ConfigSummary) -> str:
    x = s.purple_share_pooled
    return "n/a" if math.isnan(x) else f"{100 * x:.0f} %"


def _findings(by: dict[str, ConfigSummary]) -> list[str]:
    out = []
    none = by.get("none")
    for kind in ("offline", "online", "pseudo"):
        s = by.get(kind)
        if none is None or s is None:
            continue
        v0, v1 = none.violations.mean, s.violations.mean
        ratio = (
            f"{v0 / v1:.1f}x fewer" if v1 > 0 and v0 > v1 else ("none" if v1 == 0 else "not fewer")
        )
        out.append(
            f"- {LABELS[kind]}: {v1:.1f} violations per run against {v0:.1f} for the "
            f"learner alone ({ratio}); blue→green trips via purple: {_share(s)} "
            f"(learner alone: {_share(none)})."
        )
    on, ps = by.get("online"), by.get("pseudo")
    if on is not None and ps is not None:
        better = ps.violations.mean < on.violations.mean
        out.append(
            f"- Pseudo-counts vs plain counts on the same seeds: {ps.violations.mean:.1f} "
            f"vs {on.violations.mean:.1f} violations, {ps.resyntheses.mean:.1f} vs "
            f"{on.resyntheses.mean:.1f} re-syntheses; the kernel "
            + ("helped here." if better else "did not help here.")
        )
    return out


def continuous_section(
    results: Sequence[tuple[Any, dict[str, Any]]],
    cfg: Any,
    *,
    map_path: str,
    spec_path: str,
    command: str,
    seconds: float,
    jobs: int,
    seeds: int,
    images: dict[str, str],
) -> str:
    """The markdown section of one continuous comparison (one agent, one map)."""
    summaries = summarize([r for r, _ in results])
    by = {s.shield: s for s in summaries}
    agent = (
        "tabular Q-learning on (abstract cell, next goal)"
        if cfg.agent == "q"
        else ("MaskablePPO on the raw observation (masks from the shield)")
    )
    lines = [
        f"## Continuous Grid-world, {'Q-learning' if cfg.agent == 'q' else 'PPO'} "
        "(report §3.3, docs/continuous.md)",
        "",
        f"Generated by `{command}` ({len(results)} runs, {seeds} seeds per configuration, "
        f"{cfg.steps:,} steps per run, wall time {seconds:.0f} s with {jobs} worker "
        "process(es) on a shared 2-core machine, `nice`d). Runs are short because CPU was "
        "scarce; counts are reproducible (seeded), timings are not.",
        "",
        f"- Map `{map_path}`, spec `{spec_path}`; point agent, moves of length "
        f"{cfg.step_length} with Gaussian noise σ = {cfg.noise}, failure regions as in the "
        f"tabular map; abstract cells: {cfg.cells_per_unit} per map cell and axis, labels "
        f"by `{cfg.label_rule}`.",
        f"- Shields: max-risk δ = {cfg.delta}, horizon {cfg.horizon}; online ones start from "
        f"the nominal abstract model with prior weight {cfg.prior_weight}; *pseudo*: kernel "
        f"pseudo-counts, neighbour weight {cfg.kernel_decay} (radius {cfg.kernel_radius}). "
        "No oracle: the abstract MDP has no exact probabilities.",
        f"- Agent: {agent}; episodes of at most {cfg.max_episode_steps} steps; a violation "
        "(three consecutive steps in a bomb cell) ends the episode.",
        "",
        markdown_table(summaries),
        "",
        "Learned failure probability at the bombs (the row that makes a bomb dangerous: "
        "moving off it fails and the agent stays), mean ± std over seeds:",
        "",
        _estimate_table(results, cfg.delta),
        "",
        "Plain counts and kernel pseudo-counts fed the *same* transitions (every run, whatever "
        "its shield; error against the pooled plain estimate of all runs at their end, mean "
        "over runs; a run that has not yet moved off a bomb has no estimate):",
        "",
        _same_data_table(results),
        "",
        *_findings(by),
        "",
        f"![learning curves]({images['curves']})",
        f"![visits]({images['heatmaps']})",
    ]
    return "\n".join(lines)
