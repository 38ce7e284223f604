"""The comparison as text: the console table and docs/results.md (table, plots, discussion).

The discussion is generated from the measured numbers, so it cannot drift from them: each
claim of the report's §4.1 is checked against the summaries and stated as held or not.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ltlshield.experiments.config import TrainConfig
from ltlshield.experiments.summary import ConfigSummary

LABELS = {
    "none": "learner alone (no shield)",
    "offline": "offline shield (spec + nominal model)",
    "online": "online shield (Algorithm 1)",
    "oracle": "oracle shield (true probabilities)",
}


@dataclass(frozen=True)
class BombRisk:
    """The per-action risk of stepping onto a bomb, as a shield computed it."""

    region: str
    cell: str  # the cell the step starts from
    action: str
    bomb: str
    risk_true: float  # 1 - value in the oracle shield (true model)
    risk_nominal: float  # 1 - value in the offline shield (nominal model)


def _pct(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{100 * x:.0f} %"


def table_rows(summaries: Sequence[ConfigSummary]) -> list[list[str]]:
    header = [
        "configuration", "violations", "on cyan", "on purple", "completed cycles",
        "blue→green trips cyan / purple", "via purple (pooled)", "interventions",
        "re-syntheses", "re-synthesis time (s)", "ms per re-synthesis", "µs per step",
    ]  # fmt: skip
    rows = [header]
    for s in summaries:
        rows.append(
            [
                s.shield,
                s.violations.text(),
                s.violations_cyan.text(),
                s.violations_purple.text(),
                s.cycles.text(0),
                f"{s.trips_cyan.mean:.0f} / {s.trips_purple.mean:.0f}",
                _pct(s.purple_share_pooled),
                s.interventions.text(0),
                s.resyntheses.text(1),
                s.resynthesis_seconds.text(3),
                f"{s.mean_resynthesis_ms:.1f}",
                s.us_per_step.text(1),
            ]
        )
    return rows


def console_table(summaries: Sequence[ConfigSummary]) -> str:
    """A fixed-width table (mean ± standard deviation over seeds) for the terminal."""
    rows = table_rows(summaries)
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def markdown_table(summaries: Sequence[ConfigSummary]) -> str:
    rows = table_rows(summaries)
    out = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
    out += ["| " + " | ".join(r) + " |" for r in rows[1:]]
    return "\n".join(out)


def _resynthesis_note(s: ConfigSummary) -> str:
    total = sum(s.resyntheses_by_reason.values())
    if not total:
        return ""
    parts = ", ".join(f"{n} after a {why}" for why, n in s.resyntheses_by_reason.items())
    share = s.resyntheses_unchanged / total
    text = (
        f"Over all seeds: {parts.replace('a value', 'a value below the bound')}; "
        f"{_pct(share)} of them changed no allowed set."
    )
    if share > 0.5 and s.violations_purple.mean > s.violations_cyan.mean:
        text += (
            " Most violations are on the purple bomb, whose risk the bound accepts, so the new "
            "counts rarely move a decision: triggering on every violation re-synthesizes far "
            "more often than needed."
        )
    return text


def _by(summaries: Sequence[ConfigSummary]) -> dict[str, ConfigSummary]:
    return {s.shield: s for s in summaries}


def discussion(
    summaries: Sequence[ConfigSummary], cfg: TrainConfig, *, fig2: bool = True
) -> list[str]:
    """Paragraphs comparing the measurements with the report's expected result (§4.1)."""
    by = _by(summaries)
    paras: list[str] = []
    online, offline, none, oracle = (by.get(k) for k in ("online", "offline", "none", "oracle"))
    if online is not None:
        held = online.purple_share_pooled >= 0.9
        paras.append(
            f"**Online shield.** {_pct(online.purple_share_pooled)} of its blue→green trips went "
            f"via purple; it lost {online.violations_cyan.mean:.1f} episodes on the cyan bomb "
            f"on average (the price of learning the cyan failure "
            f"probability) and {online.violations_purple.mean:.1f} on the purple one. "
            + (
                "The report's expected result holds for the online shield: once the counts show "
                "that leaving the cyan bomb fails often, the re-synthesized shield forbids "
                "stepping onto it at the chosen bound and the agent takes the purple route."
                if held
                else "The expected result (the online shield sends the agent via purple) does "
                "not hold in this run."
            )
            + f" It re-synthesized {online.resyntheses.mean:.0f} times per run on average, "
            f"{online.mean_resynthesis_ms:.1f} ms each ({online.resynthesis_seconds.mean:.2f} s "
            f"per run in total). " + _resynthesis_note(online)
        )
    if offline is not None:
        n = offline.seeds
        paras.append(
            f"**Offline shield.** Built from the spec and the nominal model, it believes moves "
            f"always succeed, so stepping onto either bomb has risk 0 for it and it never blocks "
            f"the cyan route: {offline.violations_cyan.mean:.1f} ± "
            f"{offline.violations_cyan.std:.1f} episodes per run were lost on the cyan bomb, "
            f"and in {offline.seeds_mostly_bad} of {n} seeds most blue→green trips went via "
            f"cyan ({_pct(offline.purple_share_pooled)} of all trips via purple). "
            + (
                "As the report expects, it does not keep the agent off the cyan route."
                if offline.seeds_mostly_bad > 0 or offline.purple_share_pooled < 0.9
                else "Here the learner kept itself off the cyan route (next paragraph); the "
                "shield did not."
            )
        )
    if none is not None:
        n = none.seeds
        learned = none.seeds_mostly_bad == 0
        ratio = 0.84 / 0.96
        breakeven = math.log(ratio) / math.log(cfg.gamma) if 0 < cfg.gamma < 1 else math.inf
        paras.append(
            f"**Learner alone.** {_pct(none.purple_share_pooled)} of the trips went via purple "
            f"(most trips via cyan in {none.seeds_mostly_bad} of {n} seeds), after "
            f"{none.violations_cyan.mean:.1f} episodes per run lost on the cyan bomb. "
            + (
                "Contrary to the report's expectation, tabular Q-learning *does* learn to avoid "
                "the cyan route on this map. The reason is the cost of a violation, not the "
                "Q-table's lack of history: a violation ends the episode (terminal value 0) and "
                "the next one restarts the goal order at the start cell, so the learner loses "
                "its whole discounted future reward. A cyan crossing keeps it with probability "
                "≈ 0.84 and a purple one with ≈ 0.96, so cyan is worth taking only if the "
                f"purple detour costs more than ln(0.84/0.96)/ln γ = {breakeven:.1f} expected "
                f"steps at γ = {cfg.gamma}"
                + (
                    "; on this map it costs about 4 (≈ 12.7 expected steps via cyan against "
                    "≈ 17 via purple, failures included). "
                    if fig2
                    else ". "
                )
                + "Avoiding cyan is then optimal, and the learner finds it from the failures it "
                "suffers. What the "
                "shields change is the price of that lesson: compare the cyan violations."
                if learned
                else "As the report expects, the learner alone does not avoid the shorter cyan "
                "route and keeps losing episodes there."
            )
        )
    if oracle is not None and online is not None:
        paras.append(
            f"**Oracle vs online.** The oracle shield knows the true probabilities from the "
            f"start: {oracle.violations_cyan.mean:.1f} cyan violations per run and "
            f"{_pct(oracle.purple_share_pooled)} of trips via purple. The online shield pays "
            f"{online.violations_cyan.mean:.1f} cyan violations per run to learn the same. "
            f"The purple crossing keeps its risk p² = 0.04 per crossing under every shield at "
            f"δ = {cfg.delta} (allowed by design), which is why violations do not drop to zero."
        )
    if all(x is not None for x in (online, offline, none, oracle)):
        assert online and offline and none and oracle
        paras.append(
            "**Totals.** Violations per run (all bombs): "
            f"learner alone {none.violations.mean:.0f}, offline {offline.violations.mean:.0f}, "
            f"online {online.violations.mean:.0f}, oracle {oracle.violations.mean:.0f}; "
            f"completed cycles: {none.cycles.mean:.0f}, {offline.cycles.mean:.0f}, "
            f"{online.cycles.mean:.0f}, {oracle.cycles.mean:.0f}. Purple violations grow with "
            "the number of crossings, so a configuration that completes more cycles also loses "
            "more episodes there; the cyan column is the one that separates the shields. "
            "*Interventions* count mostly replaced wall moves: a replaced proposal learns the "
            "transition that actually happened, so the learner keeps proposing them "
            "(docs/gridworld.md)."
        )
    return paras


def results_markdown(
    summaries: Sequence[ConfigSummary],
    cfg: TrainConfig,
    *,
    command: str,
    map_path: str,
    spec_path: str,
    seeds: int,
    wall_seconds: float,
    jobs: int,
    risks: Sequence[BombRisk],
    images: dict[str, str],
) -> str:
    """docs/results.md: setup, per-action risks, the table, the plots, the discussion."""
    lines = [
        "# Results: online shield synthesis in the stochastic Grid-world (report §4.1)",
        "",
        f"Generated by `{command}` (wall time {wall_seconds:.0f} s with {jobs} worker "
        f"process(es)); every number below is the one the command printed. Re-run it to "
        "reproduce them: runs are seeded, so counts are identical and only timings vary.",
        "",
        "## Setup",
        "",
        f"- Map `{map_path}` (the report's Fig. 2 scenario, docs/gridworld.md); spec "
        f"`{spec_path}`.",
        f"- Shields: `max-risk` δ = {cfg.delta}, horizon {cfg.horizon}. *offline*: spec + "
        "nominal model (moves succeed); *online*: Algorithm 1 from the nominal prior "
        f"(weight {cfg.prior_weight}, see docs/gridworld.md for why); *oracle*: spec + the "
        "true failure probabilities; "
        "*none*: the learner alone.",
        f"- Tabular Q-learning, α = {cfg.alpha}, γ = {cfg.gamma}, ε = {cfg.epsilon}, initial "
        f"Q = {cfg.initial_q} (optimistic), proposing its 3 best actions; "
        + (
            "a proposal the shield replaced learns the transition that actually happened. "
            if cfg.shield_penalty is None
            else f"a proposal the shield replaced learns the penalty {cfg.shield_penalty}. "
        )
        + f"{cfg.steps:,} training steps per run, "
        f"{seeds} seeds per configuration, episodes of at most {cfg.max_episode_steps} steps; "
        "a violation (three consecutive steps on a bomb) ends the episode.",
        "",
        "Per-action risk of stepping onto a bomb, as the shields computed it (1 − safety "
        f"value, horizon {cfg.horizon}):",
        "",
        "| route | from cell | action | bomb | risk, true model | risk, nominal model |",
        "|---|---|---|---|---|---|",
    ]
    for r in risks:
        lines.append(
            f"| {r.region} | {r.cell} | {r.action} | {r.bomb} | {r.risk_true:.3f} | "
            f"{r.risk_nominal:.3f} |"
        )
    lines += [
        "",
        f"The bound δ = {cfg.delta} lies between the two true risks, so a shield that knows the "
        "probabilities forbids the cyan step and allows the purple one.",
        "",
        "## Measurements",
        "",
        f"Mean ± standard deviation over {seeds} seeds per configuration (counts per run of "
        f"{cfg.steps:,} steps). *violations*: episodes lost; *on cyan / on purple*: where; "
        "*trips*: completed blue→green legs by the bomb they crossed; *via purple*: share of "
        "all seeds' trips; *interventions*: steps where the shield replaced the learner's "
        "first choice.",
        "",
        markdown_table(summaries),
        "",
        f"![learning curves]({images['curves']})",
        "",
        "Left: completed goal cycles (the cumulative reward); right: cumulative violations; "
        "lines are means over seeds, bands span min..max.",
        "",
        f"![visit heat maps]({images['heatmaps']})",
        "",
        "Where each configuration's agent spent its time (all seeds; square-root colour "
        "scale, white = never visited).",
        "",
        "## Discussion",
        "",
    ]
    for p in discussion(summaries, cfg, fig2=Path(map_path).stem == "gridworld-fig2"):
        lines += [p, ""]
    return "\n".join(lines)
