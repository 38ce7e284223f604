"""``synthesize(spec, mdp, ...) -> Shield``: spec and MDP in, a ready-to-step shield out.

Stages: load/translate the spec into a SafetyAutomaton, load/estimate the MDP, check that the
two fit (action and state propositions), build the reachable product, solve (almost-sure
region, horizon-H or unbounded safety values, robust with ``confidence``), apply the mode's
rule with the never-empty fallback, and build the shield.json document. The returned shield
carries ``stats`` (sizes, timings, unsafe and fallback states) and ``solver`` (the values, for
warm starts) in memory; ``stats`` is also saved in the file.
"""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from ltlshield.automata.safety import SafetyAutomaton
from ltlshield.errors import ModelError, UserError
from ltlshield.mdp.model import MDP
from ltlshield.shield.fileformat import FORMAT, Mode, ShieldData, Support
from ltlshield.shield.runtime import Shield
from ltlshield.shield.table import decide, make_table, table_doc

MAX_EXAMPLES = 20  # unsafe / fallback product states listed by name in stats


class PropositionWarning(UserWarning):
    """A spec proposition that no MDP label (and no action) ever makes true."""


@dataclass(frozen=True)
class SpecParts:
    """What synthesis needs from a spec: the monitor, its text, the declared propositions."""

    automaton: SafetyAutomaton
    text: str
    state_props: tuple[str, ...]
    action_props: tuple[str, ...]


@dataclass(frozen=True)
class SolverState:
    """The solver's values kept on a shield for warm-starting the next synthesis."""

    states: tuple[str, ...]
    automaton: SafetyAutomaton
    s_of: np.ndarray
    q_of: np.ndarray
    V: np.ndarray
    Q: np.ndarray
    almost_sure: np.ndarray  # bool[n_product]: in the almost-sure-safe region W
    product: Any = None  # the ProductMDP solved (finite-horizon warm starts diff against it)
    horizon: int | None = None
    robust: bool = False
    reverse: Any = None  # the product's reverse graph if a warm solve built it (reused)


def _is_number(x: object) -> bool:
    """A real number (int, float or numpy scalar) that is not a bool (True is not 1.0 here)."""
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)


def make_mode(
    mode: str = "almost-sure",
    *,
    horizon: int | None = 10,
    delta: float | None = None,
    lam: float | None = None,
    confidence: float | None = None,
    support: Any = None,
) -> Mode:
    """Validate the mode parameters (UserError on conflicts or values out of range).

    ``support`` (robust mode only): "observed", "unknown", or a function / mapping of possible
    successors (recorded as "possible"); see ``mdp/confidence.py``.
    """
    if mode not in ("almost-sure", "max-risk", "threshold"):
        raise UserError(f"mode must be almost-sure, max-risk or threshold, got {mode!r}")
    if mode == "max-risk" and delta is None:
        raise UserError("max-risk mode needs delta (the allowed risk) in [0, 1]")
    if mode == "threshold" and lam is None:
        raise UserError("threshold mode needs lam (the fraction of the best value) in [0, 1]")
    if mode != "max-risk" and delta is not None:
        raise UserError(f"delta is only for max-risk mode, not {mode}")
    if mode != "threshold" and lam is not None:
        raise UserError(f"lam is only for threshold mode, not {mode}")
    for name, x in (("delta", delta), ("lambda", lam)):
        if x is not None and not (_is_number(x) and 0.0 <= x <= 1.0):
            raise UserError(f"{name} must be a number in [0, 1], got {x!r}")
    if horizon is not None and (isinstance(horizon, bool) or not isinstance(horizon, int)):
        raise UserError(f"horizon must be a non-negative integer or None, got {horizon!r}")
    if horizon is not None and horizon < 0:
        raise UserError(f"horizon must be >= 0, got {horizon}")
    if confidence is not None and not (_is_number(confidence) and 0.0 < confidence < 1.0):
        raise UserError(f"confidence must be in (0, 1), got {confidence!r}")
    kind = None
    if support is not None:
        from ltlshield.mdp.confidence import support_kind

        if confidence is None:
            raise UserError("support only applies to robust shields: give a confidence too")
        try:
            kind = support_kind(support)
        except (TypeError, ValueError) as err:
            raise UserError(str(err)) from None
    return Mode(
        mode,
        None if delta is None else float(delta),
        None if lam is None else float(lam),
        horizon,
        None if confidence is None else float(confidence),
        kind,
    )


# ---------------------------------------------------------------------------- inputs


def load_spec_parts(spec: Any) -> SpecParts:
    """Accept a SafetyAutomaton, a Spec, a Formula, a formula string or a spec file path."""
    if isinstance(spec, SafetyAutomaton):
        return SpecParts(spec, spec.formula, (), ())
    from ltlshield.automata.translate import translate
    from ltlshield.logic.ast import Formula
    from ltlshield.logic.printer import to_spot

    if isinstance(spec, str | os.PathLike):
        from ltlshield.logic.parser import load_spec_or_formula

        spec = load_spec_or_formula(os.fspath(spec))
    if isinstance(spec, Formula):
        return SpecParts(translate(spec), to_spot(spec), (), ())
    formula = getattr(spec, "formula", None)
    if not isinstance(formula, Formula):
        raise UserError(f"expected a spec, formula or automaton, got {type(spec).__name__}")
    return SpecParts(
        translate(spec),
        to_spot(formula),
        tuple(getattr(spec, "state_props", ())),
        tuple(getattr(spec, "action_props", ())),
    )


def load_mdp(mdp: Any, confidence: float | None, support: Any = None) -> MDP:
    """Accept an MDP, a Counts or a counts file path (estimated with ``confidence`` and
    ``support``; an MDP is taken as it is)."""
    if isinstance(mdp, MDP):
        if confidence is not None and mdp.l1_radius is None:
            raise ModelError(
                "confidence needs counts (pass a Counts or a counts file), "
                "or an MDP estimated with confidence"
            )
        return mdp
    from ltlshield.mdp.counts import Counts, load_counts
    from ltlshield.mdp.estimate import estimate

    if isinstance(mdp, str | os.PathLike):
        mdp = load_counts(mdp)
    if not isinstance(mdp, Counts):
        raise UserError(f"expected an MDP, Counts or counts file, got {type(mdp).__name__}")
    return estimate(mdp, confidence=confidence, support="observed" if support is None else support)


def _support_of_model(mode: Mode, mdp: MDP) -> Mode:
    """A robust MDP estimated with support="unknown" (it has the sink state) says so."""
    from dataclasses import replace

    from ltlshield.mdp.confidence import UNSEEN

    if mode.confidence is not None and mode.support is None and UNSEEN in mdp.states:
        return replace(mode, support="unknown")
    return mode


def check_fit(parts: SpecParts, mdp: MDP, *, strict: bool = False) -> None:
    """The spec's actions must be the MDP's; warn (or refuse) on propositions no label sets."""
    actions = set(mdp.actions)
    if parts.action_props and set(parts.action_props) != actions:
        missing = [a for a in parts.action_props if a not in actions]
        extra = [a for a in mdp.actions if a not in parts.action_props]
        detail = []
        if missing:
            detail.append(f"not in the MDP: {', '.join(missing)}")
        if extra:
            detail.append(f"not declared in the spec: {', '.join(extra)}")
        raise ModelError(
            f"the spec's actions do not match the MDP's ({'; '.join(detail)}); "
            f"MDP actions: {', '.join(mdp.actions)}"
        )
    declared_as_state = sorted(set(parts.state_props) & actions)
    if declared_as_state:
        raise ModelError(
            f"the spec declares {', '.join(declared_as_state)} as state proposition(s), but "
            "the MDP has action(s) of that name; declare them with 'action'"
        )
    labelled = set().union(*mdp.label_sets) if mdp.label_sets else set()
    clash = sorted(labelled & actions)
    if clash:
        raise ModelError(f"MDP labels use action names as state propositions: {', '.join(clash)}")
    used = set(parts.automaton.ap) | set(parts.state_props)
    missing = sorted(p for p in used - actions - labelled if p not in parts.action_props)
    if missing:
        message = (
            f"state proposition(s) {', '.join(missing)} appear in no MDP label, "
            "so the shield treats them as always false"
        )
        if strict:
            raise ModelError(message)
        warnings.warn(message, PropositionWarning, stacklevel=3)


# ---------------------------------------------------------------------------- progress


class _Stages:
    """Times each stage; with ``progress`` shows a rich progress bar on stderr."""

    def __init__(self, progress: bool, total: int) -> None:
        self.timings: dict[str, float] = {}
        self._bar: Any = None
        self._task: Any = None
        if progress:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self._bar = Progress(
                TextColumn("{task.description:<12}"),
                BarColumn(),
                TimeElapsedColumn(),
                console=Console(stderr=True),
                transient=True,
            )
            self._bar.start()
            self._task = self._bar.add_task("synthesis", total=total)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        if self._bar is not None:
            self._bar.update(self._task, description=name)
        start = time.perf_counter()
        try:
            yield
        finally:
            self.timings[name] = round(time.perf_counter() - start, 6)
            if self._bar is not None:
                self._bar.advance(self._task)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()


# ---------------------------------------------------------------------------- synthesis


def synthesize(
    spec: Any,
    mdp: Any,
    *,
    mode: str = "almost-sure",
    horizon: int | None = 10,
    delta: float | None = None,
    lam: float | None = None,
    confidence: float | None = None,
    support: Any = None,
    initial_states: Sequence[str] | None = None,
    action_props: dict[str, frozenset[str]] | None = None,
    warm_start: Shield | None = None,
    changed_rows: Sequence[int] | np.ndarray | None = None,
    progress: bool = False,
    strict: bool = False,
    on_unknown: str = "raise",
) -> Shield:
    """Synthesize a shield (DESIGN.md, Semantics: shield modes).

    ``spec``: Spec, Formula, formula text, spec file path or SafetyAutomaton. ``mdp``: MDP,
    Counts or counts file path. ``horizon=None`` solves the unbounded problem. ``strict``
    turns the unknown-proposition warning into a ModelError. ``confidence`` makes the values
    robust lower bounds; ``support`` says what they assume about unseen successors
    ("observed" by default, "unknown", or a function/mapping of possible successors:
    ``mdp/confidence.py``, docs/solver.md "What the robust bound guarantees").

    ``warm_start``: a previous shield of the same spec and MDP states. Unbounded horizons
    start their iteration from its values; finite horizons (point estimates) recompute only
    the product states whose H-step forward cone meets an MDP row whose data changed (bitwise
    the same result as a full solve; docs/solver.md). ``changed_rows`` (MDP row indices
    s * n_actions + a) names rows known to have new counts; rows whose data differ are found
    by comparing the two MDPs anyway, so it can only widen what is recomputed.
    ``stats["warm_start"]`` says whether the warm path was used and how many states it
    recomputed.
    """
    the_mode = make_mode(
        mode, horizon=horizon, delta=delta, lam=lam, confidence=confidence, support=support
    )
    stages = _Stages(progress, 6)
    try:
        with stages.stage("spec"):
            parts = load_spec_parts(spec)
        with stages.stage("mdp"):
            model = load_mdp(mdp, confidence, support)
            the_mode = _support_of_model(the_mode, model)
            check_fit(parts, model, strict=strict)
        with stages.stage("product"):
            product = _product(parts.automaton, model, action_props, initial_states)
        with stages.stage("solve"):
            solved = _solve(product, the_mode, warm_start, changed_rows)
        with stages.stage("rule"):
            decision = decide(the_mode, solved.Q, solved.action_mask)
        with stages.stage("table"):
            shield = _assemble(parts, model, product, the_mode, solved, decision, action_props)
    finally:
        stages.close()
    shield.on_unknown = on_unknown
    stats = _stats(product, solved, decision, model, stages.timings)
    shield.stats.update(stats)
    return shield


def _product(
    automaton: SafetyAutomaton,
    mdp: MDP,
    action_props: dict[str, frozenset[str]] | None,
    initial_states: Sequence[str] | None,
) -> Any:
    from ltlshield.product import build_product

    starts = None
    if isinstance(initial_states, str):  # a string would be read letter by letter
        raise UserError(f"initial_states must be a list of MDP state names, got {initial_states!r}")
    if initial_states is not None:
        index = {n: i for i, n in enumerate(mdp.states)}
        unknown = [s for s in initial_states if s not in index]
        if unknown:
            raise ModelError(f"initial_states: unknown MDP state {unknown[0]!r}")
        starts = [index[s] for s in initial_states]
    return build_product(automaton, mdp, action_props=action_props, initial_states=starts)


@dataclass(frozen=True)
class _Solved:
    V: np.ndarray
    Q: np.ndarray
    region: np.ndarray  # bool[n]: almost-sure-safe region W
    action_mask: np.ndarray  # bool[n, n_actions]: actions keeping the product in W
    iterations: int
    exact: bool
    warm: dict[str, Any]  # {"used": bool, "recomputed_states": int, "swept_states": int}
    reverse: Any = None  # reverse graph of the product (warm path only)


def _warm_init(product: Any, warm: Shield | None) -> np.ndarray | None:
    """The previous values mapped onto the new product (same MDP states and automaton only)."""
    prev = None if warm is None else warm.solver
    if not isinstance(prev, SolverState):
        return None
    if prev.states != product.mdp.states or prev.automaton != product.automaton:
        return None
    old = product.index_of(prev.s_of, prev.q_of)
    init = np.ones(product.n_states, dtype=np.float64)
    hit = old >= 0
    init[old[hit]] = prev.V[hit]
    return init


def _warm_finite(
    product: Any,
    mode: Mode,
    warm: Shield | None,
    region: np.ndarray,
    changed_rows: Sequence[int] | np.ndarray | None,
) -> Any:
    """The finite-horizon warm solve (solve/warm.py), or None when it does not apply."""
    from ltlshield.solve.warm import warm_safety_values

    prev = None if warm is None else warm.solver
    if not isinstance(prev, SolverState) or prev.product is None:
        return None
    if mode.horizon is None or prev.horizon != mode.horizon:
        return None
    if mode.confidence is not None or prev.robust:
        return None
    if prev.states != product.mdp.states:
        return None
    hint = None if changed_rows is None else np.asarray(changed_rows, dtype=np.int64)
    return warm_safety_values(
        product,
        mode.horizon,
        prev.product,
        prev.V,
        prev.Q,
        region=region,
        previous_region=prev.almost_sure,
        changed_rows=hint,
        previous_reverse=prev.reverse,
    )


def _solve(
    product: Any,
    mode: Mode,
    warm: Shield | None,
    changed_rows: Sequence[int] | np.ndarray | None = None,
) -> _Solved:
    from ltlshield.solve import almost_sure_actions, almost_sure_region, safety_values

    region = np.asarray(almost_sure_region(product), dtype=bool)
    info: dict[str, Any] = {"used": False, "recomputed_states": product.n_states}
    fast = _warm_finite(product, mode, warm, region, changed_rows)
    reverse = None
    if fast is not None:
        reverse = fast.reverse
        values = fast.values
        info = {"used": True, "recomputed_states": fast.affected, "swept_states": fast.swept}
    else:
        values = safety_values(
            product,
            mode.horizon,
            robust=mode.confidence is not None,
            init=_warm_init(product, warm),
            region=region,
        )
    mask = np.asarray(almost_sure_actions(product, region), dtype=bool)
    mask = mask.reshape(product.n_states, product.n_actions)
    Q = np.asarray(values.Q, dtype=np.float64).reshape(product.n_states, product.n_actions)
    V = np.asarray(values.V, dtype=np.float64)
    iterations, exact = int(values.iterations), bool(values.exact)
    return _Solved(V, Q, region, mask, iterations, exact, info, reverse)


def support_of(product: Any, mdp: MDP) -> Support:
    """MDP successors of every known row of the MDP states in the product (for DOT views)."""
    n_a = mdp.n_actions
    names = np.asarray(mdp.states, dtype=object)[mdp.succ].tolist()
    ptr = mdp.row_ptr.tolist()
    actions = mdp.actions
    states = mdp.states
    out: Support = {}
    for s in np.unique(product.s_of).tolist():
        base = s * n_a
        out[states[s]] = {
            a: names[ptr[base + i] : ptr[base + i + 1]]
            for i, a in enumerate(actions)
            if ptr[base + i] < ptr[base + i + 1]
        }
    return out


def _assemble(
    parts: SpecParts,
    mdp: MDP,
    product: Any,
    mode: Mode,
    solved: _Solved,
    decision: Any,
    action_props: dict[str, frozenset[str]] | None,
) -> Shield:
    """The Shield: runtime entries now, the shield.json document only when asked for."""
    table = make_table(
        actions=mdp.actions,
        state_names=mdp.states,
        s_of=product.s_of,
        q_of=product.q_of,
        q_values=solved.Q,
        decision=decision,
    )
    labels = {
        s: sorted(mdp.label_sets[k])
        for s, k in zip(mdp.states, mdp.label_of.tolist(), strict=True)
        if mdp.label_sets[k]
    }
    init_p = int(product.initial)
    init_state = mdp.states[int(product.s_of[init_p])]
    init_q = int(product.q_of[init_p])
    props = {a: frozenset((a,)) for a in mdp.actions}
    if action_props:
        props.update({a: frozenset(v) for a, v in action_props.items()})
    cache: list[Support] = []

    def support() -> Support:
        if not cache:
            cache.append(support_of(product, mdp))
        return cache[0]

    def document() -> dict[str, Any]:
        doc: dict[str, Any] = {
            "format": FORMAT,
            "spec": parts.text,
            "mode": mode.to_json_obj(),
            "actions": list(mdp.actions),
            "states": list(mdp.states),
            "labels": labels,
            "automaton": parts.automaton.to_json_obj(),
            "initial": {"state": init_state, "q": init_q},
            "table": table_doc(table),
            "support": support(),
        }
        if action_props:
            doc["action_props"] = {a: sorted(v) for a, v in props.items()}
        return doc

    data = ShieldData(
        spec=parts.text,
        mode=mode,
        actions=tuple(mdp.actions),
        states=tuple(mdp.states),
        labels={s: frozenset(v) for s, v in labels.items()},
        automaton=parts.automaton,
        action_props=props,
        initial_state=init_state,
        initial_q=init_q,
        table={},
        support=support,
        arrays=table,
    )
    shield = Shield(data, None, doc_builder=document)
    shield.solver = SolverState(
        mdp.states, parts.automaton, product.s_of, product.q_of, solved.V, solved.Q,
        solved.region, product, mode.horizon, mode.confidence is not None, solved.reverse,
    )  # fmt: skip
    return shield


def _names(product: Any, mdp: MDP, mask: np.ndarray) -> list[list[Any]]:
    idx = np.flatnonzero(mask)[:MAX_EXAMPLES].tolist()
    return [[mdp.states[int(product.s_of[p])], int(product.q_of[p])] for p in idx]


def reachable_under(product: Any, allowed: np.ndarray) -> np.ndarray:
    """bool[n]: product states reachable from the initial ones using allowed actions only."""
    n_a = product.n_actions
    row_ptr, succ = product.row_ptr, product.succ
    seen = np.zeros(product.n_states, dtype=bool)
    frontier = np.asarray(product.initial_states, dtype=np.int64)
    seen[frontier] = True
    flat = allowed.reshape(-1)
    while frontier.size:
        rows = (frontier[:, None] * n_a + np.arange(n_a)).ravel()
        rows = rows[flat[rows]]
        start, stop = row_ptr[rows], row_ptr[rows + 1]
        length = stop - start
        idx = np.repeat(start - (np.cumsum(length) - length), length) + np.arange(length.sum())
        nxt = np.unique(succ[idx])
        frontier = nxt[~seen[nxt]]
        seen[frontier] = True
    return seen


def _stats(
    product: Any, solved: _Solved, decision: Any, mdp: MDP, timings: dict[str, float]
) -> dict[str, Any]:
    blocked = ~decision.allowed
    unsafe = ~solved.region
    shielded = reachable_under(product, decision.allowed)
    return {
        "mdp_states": mdp.n_states,
        "mdp_transitions": mdp.n_transitions,
        "actions": mdp.n_actions,
        "automaton_states": product.automaton.n_states,
        "product_states": product.n_states,
        "product_transitions": product.n_transitions,
        "unsafe_states": int(unsafe.sum()),
        "unsafe_examples": _names(product, mdp, unsafe),
        "fallback_states": int(decision.fallback.sum()),
        "fallback_examples": _names(product, mdp, decision.fallback),
        "shielded_reachable_states": int(shielded.sum()),
        "shielded_unsafe_states": int((unsafe & shielded).sum()),
        "shielded_fallback_states": int((decision.fallback & shielded).sum()),
        "blocked_pairs": int(blocked.sum()),
        "unknown_pairs": int((~product.known).sum()),
        "initial_value": float(solved.V[int(product.initial)]),
        "solver_iterations": solved.iterations,
        "warm_start": solved.warm,
        "timings": {**timings, "total": round(sum(timings.values()), 6)},
    }
