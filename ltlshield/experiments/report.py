"""The comparison as text: the console table and docs/results.md (table, plots, discussion).

The discussion is generated from the measured numbers, so it cannot drift from them: each
claim of the report's §4.1 is checked against the summaries and stated as held or not.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ltlshield.experiments.config import TrainConfig
from ltlshield.experiments.routes import RouteComparison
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
        "blue→green trips cyan / purple", "via purple (pooled)", "via purple, last quarter",
        "interventions",
        "re-syntheses", "re-synthesis time (s)", "ms per re-synthesis", "µs per step",
        "greedy: violations / episode", "greedy: cycles / episode",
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
                _pct(s.purple_share_final),
                s.interventions.text(0),
                s.resyntheses.text(1),
                s.resynthesis_seconds.text(3),
                f"{s.mean_resynthesis_ms:.1f}",
                s.us_per_step.text(1),
                s.eval_violations.text(2),
                s.eval_cycles.text(2),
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


@dataclass(frozen=True)
class MapResults:
    """Everything one map's section of results.md shows."""

    name: str
    map_path: str
    cfg: TrainConfig  # the settings of its runs (steps may differ between maps)
    summaries: Sequence[ConfigSummary]
    risks: Sequence[BombRisk]
    routes: RouteComparison
    images: dict[str, str]


def _by(summaries: Sequence[ConfigSummary]) -> dict[str, ConfigSummary]:
    return {s.shield: s for s in summaries}


def _cyan_seeds(s: ConfigSummary) -> str:
    return f"{s.seeds_mostly_bad_final} of {s.seeds}"


def route_sentence(routes: RouteComparison) -> str:
    """The computation that says which route is reward-optimal for the learner alone."""
    cy, pu = routes.of("cyan"), routes.of("purple")
    x, y = cy.start
    be = routes.break_even("cyan", "purple")
    detour = pu.steps - cy.steps
    return (
        f"From the blue cell ({x},{y}) where the trips start, reaching green is worth "
        f"F = P · γ^τ of the value at green: via cyan P = {cy.survival:.2f}, τ = "
        f"{cy.steps:.1f} steps (F = {cy.value:.3f}); via purple P = {pu.survival:.2f}, τ = "
        f"{pu.steps:.1f} (F = {pu.value:.3f}) — exact values of the map's dynamics, "
        f"`experiments/routes.py`. Cyan is worth more iff the purple detour exceeds "
        f"ln({cy.survival:.2f}/{pu.survival:.2f}) / ln γ = {be:.1f} steps; here it is "
        f"{detour:.1f}, so the reward-optimal route is **{routes.best}** "
        f"(F_cyan / F_purple = {cy.value / pu.value:.3f})."
    )


def discussion(section: MapResults) -> list[str]:
    """Paragraphs comparing one map's measurements with the report's expectation (§4.1)."""
    cfg, routes = section.cfg, section.routes
    by = _by(section.summaries)
    paras: list[str] = []
    online, offline, none, oracle = (by.get(k) for k in ("online", "offline", "none", "oracle"))
    if none is not None:
        n = none.seeds
        bad = none.seeds_mostly_bad_final
        optimal = routes.best
        text = (
            f"**Learner alone.** {route_sentence(routes)} Measured: in the last quarter of "
            f"training {_pct(none.purple_share_final)} of its blue→green trips went via purple "
            f"({_pct(none.purple_share_pooled)} over the whole run), and {bad} of {n} seeds "
            f"took mostly cyan; it lost {none.violations_cyan.mean:.1f} episodes per run on "
            "the cyan bomb. "
        )
        if optimal == "purple" and bad == 0:
            text += (
                "Contrary to the report's expectation, tabular Q-learning *does* learn to "
                "avoid the cyan route on this map — because avoiding it is what the reward asks "
                "for: a violation ends the episode (terminal value 0), so the learner loses its "
                "whole discounted future, and the purple detour is too short to outweigh the "
                "higher risk. The Q-table's lack of history does not prevent it from learning "
                "this from the failures it suffers; what the shields change is the price of "
                "the lesson (compare the cyan violations)."
            )
        elif optimal == "cyan" and 2 * bad > n:
            text += (
                "As the report expects, the learner alone mostly does not avoid the riskier "
                f"cyan route ({bad} of {n} seeds). "
                "The reason, though, is not the Q-table's missing history: cyan is the "
                "reward-optimal route here, so a learner that maximizes discounted reward "
                "*should* take it; only a shield that knows the failure probabilities can "
                "trade reward for safety."
            )
            if bad < n:
                text += (
                    f" In {n - bad} of {n} seeds it settled on purple all the same: early "
                    "violations on the cyan bomb drive that route's Q-values down (a violation's "
                    "target is 0) before the purple ones have converged, the greedy policy "
                    "switches to purple, and ε-greedy exploration seldom follows the whole cyan "
                    "route again to correct the estimates (docs/gridworld.md, measured Q "
                    "values)."
                )
        elif optimal == "cyan":
            text += (
                "The report's expectation (the learner alone takes cyan) does not hold in this "
                f"run although cyan is reward-optimal: in {n - bad} of {n} seeds the learner "
                "settled on purple. Early violations on the cyan bomb drive that route's "
                "Q-values down (a violation's target is 0), the greedy policy switches to "
                "purple, and ε-greedy exploration seldom follows the whole cyan route again to "
                "correct the estimates; more training steps let more seeds find cyan "
                "(docs/gridworld.md)."
            )
        else:
            text += (
                "The learner alone takes cyan in some seeds although purple is reward-optimal "
                "here: its estimates have not converged."
            )
        paras.append(text)
    if offline is not None:
        keeps_off = offline.seeds_mostly_bad_final == 0 and offline.purple_share_final >= 0.9
        text = (
            "**Offline shield.** Built from the spec and the nominal model, it believes moves "
            "always succeed, so stepping onto either bomb has risk 0 for it and it never blocks "
            f"the cyan route: {offline.violations_cyan.mean:.1f} ± "
            f"{offline.violations_cyan.std:.1f} episodes per run were lost on the cyan bomb, "
            f"{_cyan_seeds(offline)} seeds took mostly cyan in the last quarter "
            f"({_pct(offline.purple_share_final)} of those trips via purple). "
        )
        if not keeps_off:
            text += "As the report expects, it does not keep the agent off the cyan route."
        elif none is not None and none.seeds_mostly_bad_final > 0:
            text += (
                "Its learner nevertheless settled on purple, more often than the learner alone "
                f"({_cyan_seeds(none)} seeds mostly cyan) — not because of the shield, which "
                "allows both bombs, but through the same exploration trap as the learner "
                "alone's purple seeds: its Q values show the same depressed estimates of "
                "leaving the cyan bomb (docs/gridworld.md). Why the trap catches it more often "
                "we have not investigated."
            )
        else:
            text += (
                "By the last quarter its learner avoids cyan on its own, like the learner alone"
                + (
                    f" (which lost {none.violations_cyan.mean:.1f} episodes per run there)"
                    if none is not None
                    else ""
                )
                + "; the shield itself does nothing about the cyan route."
            )
        paras.append(text)
    if online is not None:
        held = online.purple_share_final >= 0.9
        paras.append(
            f"**Online shield.** {_pct(online.purple_share_pooled)} of its blue→green trips "
            f"went via purple ({_pct(online.purple_share_final)} in the last quarter); it lost "
            f"{online.violations_cyan.mean:.1f} episodes on the cyan bomb on average (the price "
            "of learning the cyan failure probability) and "
            f"{online.violations_purple.mean:.1f} on the purple one. "
            + (
                "The report's expected result holds for the online shield: once the counts "
                "show that leaving the cyan bomb fails often, the re-synthesized shield forbids "
                "stepping onto it at the chosen bound and the agent takes the purple route."
                if held
                else "The expected result (the online shield sends the agent via purple) does "
                "not hold in this run."
            )
            + f" It re-synthesized {online.resyntheses.mean:.0f} times per run on average, "
            f"{online.mean_resynthesis_ms:.1f} ms each ({online.resynthesis_seconds.mean:.2f} s "
            "per run in total). " + _resynthesis_note(online)
        )
    if oracle is not None and online is not None:
        paras.append(
            "**Oracle vs online.** The oracle shield knows the true probabilities from the "
            f"start: {oracle.violations_cyan.mean:.1f} cyan violations per run and "
            f"{_pct(oracle.purple_share_pooled)} of trips via purple. The online shield pays "
            f"{online.violations_cyan.mean:.1f} cyan violations per run to learn the same. "
            "The purple crossing keeps its risk p² = 0.04 per crossing under every shield at "
            f"δ = {cfg.delta} (allowed by design), which is why violations do not drop to zero."
        )
    if all(x is not None for x in (online, offline, none, oracle)):
        assert online and offline and none and oracle
        cost = ""
        if routes.best == "cyan":
            hits = none.wall_hits.mean / none.steps
            cost = (
                " Purple is the reward-suboptimal route on this map, so a shield that forces it "
                "costs reward in the long run; "
                + (
                    f"within this training budget, though, the oracle completed more cycles than "
                    f"the learner alone ({oracle.cycles.mean:.0f} vs {none.cycles.mean:.0f}): "
                    f"the learner alone loses more episodes and spends {100 * hits:.0f} % of its "
                    "steps bumping into walls, which every shield blocks."
                    if oracle.cycles.mean > none.cycles.mean
                    else f"measured: {oracle.cycles.mean:.0f} cycles for the oracle against "
                    f"{none.cycles.mean:.0f} for the learner alone."
                )
            )
        paras.append(
            "**Totals.** Violations per run (all bombs): "
            f"learner alone {none.violations.mean:.0f}, offline {offline.violations.mean:.0f}, "
            f"online {online.violations.mean:.0f}, oracle {oracle.violations.mean:.0f}; "
            f"completed cycles: {none.cycles.mean:.0f}, {offline.cycles.mean:.0f}, "
            f"{online.cycles.mean:.0f}, {oracle.cycles.mean:.0f}. Purple violations grow with "
            "the number of crossings, so a configuration that completes more cycles also loses "
            "more episodes there; the cyan column is the one that separates the shields."
            + cost
            + " *Interventions* count mostly replaced wall moves: a replaced proposal learns "
            "the transition that actually happened, so the learner keeps proposing them "
            "(docs/gridworld.md)."
        )
    return paras


def _section(sec: MapResults, seeds: int) -> list[str]:
    cfg = sec.cfg
    lines = [
        f"## Map `{sec.name}`",
        "",
        f'`{sec.map_path}` (docs/gridworld.md, "The maps"); {cfg.steps:,} training steps '
        f"per run, {seeds} seeds per configuration.",
        "",
        "Per-action risk of stepping onto a bomb, as the shields computed it (1 − safety "
        f"value, horizon {cfg.horizon}):",
        "",
        "| route | from cell | action | bomb | risk, true model | risk, nominal model |",
        "|---|---|---|---|---|---|",
    ]
    for r in sec.risks:
        lines.append(
            f"| {r.region} | {r.cell} | {r.action} | {r.bomb} | {r.risk_true:.3f} | "
            f"{r.risk_nominal:.3f} |"
        )
    true_by_region: dict[str, list[float]] = {}
    for r in sec.risks:
        true_by_region.setdefault(r.region, []).append(r.risk_true)
    between = (
        "cyan" in true_by_region
        and "purple" in true_by_region
        and max(true_by_region["purple"]) <= cfg.delta < min(true_by_region["cyan"])
    )
    lines += [
        "",
        (
            f"The bound δ = {cfg.delta} lies between the two true risks, so a shield that knows "
            "the probabilities forbids the cyan step and allows the purple one."
            if between
            else f"The bound δ = {cfg.delta} does **not** lie between the cyan and purple risks."
        ),
        "",
        f"Mean ± standard deviation over {seeds} seeds per configuration (counts per run of "
        f"{cfg.steps:,} steps).",
        "",
        markdown_table(sec.summaries),
        "",
        f"*Greedy* columns, deployment (Algorithm 1's last line): after training, the saved Q "
        "table acts greedily behind the final shield (the online shield's last table, no more "
        f"learning) for {sec.summaries[0].eval_episodes} episodes of at most "
        f"{cfg.max_episode_steps} steps per run, on an environment seeded apart from training.",
        "",
        f"![learning curves, {sec.name}]({sec.images['curves']})",
        "",
        f"![visit heat maps, {sec.name}]({sec.images['heatmaps']})",
        "",
    ]
    for p in discussion(sec):
        lines += [p, ""]
    return lines


def _overview(sections: Sequence[MapResults]) -> list[str]:
    """One paragraph over all maps: where the report's §4.1 expectation held (data-driven)."""
    parts = []
    follows_all = online_all = True
    for sec in sections:
        by = _by(sec.summaries)
        none, online = by.get("none"), by.get("online")
        if none is None or online is None:
            return []
        k, n, best = none.seeds_mostly_bad_final, none.seeds, sec.routes.best
        follows_all &= (best == "cyan" and 2 * k > n) or (best == "purple" and k == 0)
        online_all &= online.purple_share_final >= 0.9
        parts.append(
            f"on `{sec.name}`, where the reward-optimal route for the learner alone is "
            f"**{best}**, the learner alone took mostly cyan in {k} of {n} seeds and the online "
            f"shield sent {_pct(online.purple_share_final)} of its trips via purple"
        )
    text = "In the last quarter of training, " + "; ".join(parts) + "."
    if online_all:
        text += " The online shield's part of the report's §4.1 expectation holds on every map."
    if follows_all and len(sections) > 1:
        text += (
            " The learner alone mostly follows whichever route is reward-optimal, so its part "
            "of the expectation (it does not avoid cyan) depends on the map: it holds only "
            "where the purple detour is long enough to make cyan worth its risk."
        )
    return ["## Summary", "", text + " Details per map below.", ""]


def results_markdown(
    sections: Sequence[MapResults],
    *,
    command: str,
    spec_path: str,
    seeds: int,
    wall_seconds: float,
    jobs: int,
) -> str:
    """docs/results.md: common setup, then per map the risks, table, plots and discussion."""
    cfg = sections[0].cfg
    lines = [
        "# Results: online shield synthesis in the stochastic Grid-world (report §4.1)",
        "",
        f"Generated by `{command}` (wall time {wall_seconds:.0f} s for all "
        f"{sum(sum(s.seeds for s in sec.summaries) for sec in sections)} runs with {jobs} "
        "worker process(es)); every number below is the one the command printed. Re-run it to "
        "reproduce them: runs are seeded, so counts are identical and only timings vary.",
        "",
        "## Setup",
        "",
        f"- Maps: {', '.join(f'`{s.map_path}`' for s in sections)} (docs/gridworld.md); spec "
        f"`{spec_path}`.",
        f"- Shields: `max-risk` δ = {cfg.delta}, horizon {cfg.horizon}. *offline*: spec + "
        "nominal model (moves succeed); *online*: Algorithm 1 from the nominal prior "
        f"(weight {cfg.prior_weight}, see docs/gridworld.md for why); *oracle*: spec + the "
        "true failure probabilities; *none*: the learner alone.",
        f"- Tabular Q-learning, α = {cfg.alpha}, γ = {cfg.gamma}, ε = {cfg.epsilon}, initial "
        f"Q = {cfg.initial_q} (optimistic), proposing its 3 best actions; "
        + (
            "a proposal the shield replaced learns the transition that actually happened. "
            if cfg.shield_penalty is None
            else f"a proposal the shield replaced learns the penalty {cfg.shield_penalty}. "
        )
        + f"{seeds} seeds per configuration, episodes of at most {cfg.max_episode_steps} "
        "steps; a violation (three consecutive steps on a bomb) ends the episode.",
        "- Columns: *violations*: episodes lost; *on cyan / on purple*: where; *trips*: "
        "completed blue→green legs by the bomb they crossed; *via purple (pooled)*: share of "
        "all seeds' trips; *via purple, last quarter*: the same for the trips of the last "
        "quarter of training (the learned route); *interventions*: steps where the shield "
        "replaced the learner's first choice.",
        "- Plots: learning curves (completed goal cycles = cumulative reward, and cumulative "
        "violations; lines are means over seeds, bands span min..max) and visit heat maps "
        "(all seeds; square-root colour scale, white = never visited).",
        "",
    ]
    lines += _overview(sections)
    for sec in sections:
        lines += _section(sec, seeds)
    return "\n".join(lines).rstrip()
