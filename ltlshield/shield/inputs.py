"""What synthesis takes, checked and put in shape: the spec, the model and the rule.

``load_spec_parts`` accepts a spec in any of its forms (automaton, Spec, Formula, spec text,
formula, file path) and gives the monitor with the declared propositions (``SpecParts``);
``load_mdp`` an MDP, Counts or counts/model file (estimated for robust rules); ``named_states``
applies the one naming rule (``str()`` of the states); ``check_fit`` refuses a spec and model
that do not fit (actions, propositions); ``make_rule`` builds the ``Rule`` from ``rule=`` or
the old keywords. Used by ``synthesize``/``Synthesizer`` (shield/synthesis.py), the online
shield and ``ltlshield export-prism``.

>>> make_rule(mode="max-risk", delta=0.1, horizon=5).describe()
'max-risk δ=0.1, horizon 5'
>>> parts = load_spec_parts("state hot\\naction go\\nsafety cool: G !hot")
>>> parts.state_props, parts.action_props, parts.automaton.n_states
(('hot',), ('go',), 1)
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from types import EllipsisType
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np

from ltlshield.automata.safety import SafetyAutomaton
from ltlshield.errors import ModelError, UserError, name_list
from ltlshield.logic.ast import Formula
from ltlshield.mdp.model import MDP
from ltlshield.shield.priorities import levels_doc, prioritized_monitor
from ltlshield.shield.rule import DEFAULT_HORIZON, Rule
from ltlshield.shield.runtime import state_name

if TYPE_CHECKING:
    from ltlshield.logic.spec import Spec
    from ltlshield.mdp.counts import Counts

__all__ = [
    "ModelLike",
    "PropositionWarning",
    "SpecLike",
    "SpecParts",
    "check_fit",
    "load_mdp",
    "load_spec_parts",
    "make_mode",
    "make_rule",
    "named_states",
]

SpecLike: TypeAlias = "Spec | Formula | SafetyAutomaton | str | os.PathLike[str]"
ModelLike: TypeAlias = "MDP | Counts | str | os.PathLike[str]"


class PropositionWarning(UserWarning):
    """A spec proposition that no MDP label (and no action) ever makes true."""


@dataclass(frozen=True)
class SpecParts:
    """What synthesis needs from a spec: the monitor, its text, the declared propositions."""

    automaton: SafetyAutomaton
    text: str
    state_props: tuple[str, ...]
    action_props: tuple[str, ...]
    # prioritized ``safety[N]`` lines (two or more levels): the tuple monitor (``automaton``
    # is its automaton) and shield.json's ``levels``; None / () for an ordinary spec
    monitor: Any = None
    levels: tuple[dict[str, Any], ...] = ()


def make_rule(
    rule: Rule | None = None,
    *,
    mode: str | None = None,
    horizon: int | EllipsisType | None = ...,
    delta: float | None = None,
    lam: float | None = None,
    confidence: float | None = None,
    support: Any = None,
) -> Rule:
    """The rule from ``rule=`` or the old keywords (``mode``, ``delta``, ``lam``); ``horizon``,
    ``confidence`` and ``support`` override the rule's own when given. ``support`` may be
    "observed", "unknown" or a function / mapping of possible successors (the rule records
    "possible"; ``mdp/confidence.py``).

    Raises
    ------
    UserError
        When ``rule`` and ``mode``/``delta``/``lam`` are both given, or a value is invalid.
    """
    if rule is not None:
        if not isinstance(rule, Rule):
            raise UserError(f"rule must be a Rule (e.g. Rule.max_risk(0.1)), got {rule!r}")
        if mode is not None or delta is not None or lam is not None:
            raise UserError("give either rule= or mode=/delta=/lam=, not both")
        changes: dict[str, Any] = {}
        if horizon is not ...:
            changes["horizon"] = horizon
        if confidence is not None:
            changes["confidence"] = confidence
        if support is not None:
            changes["support"] = _support_kind(support, confidence or rule.confidence)
        return rule.replace(**changes) if changes else rule
    h = DEFAULT_HORIZON if horizon is ... else horizon
    if h is not None and (isinstance(h, bool) or not isinstance(h, int | np.integer)):
        raise UserError(f"horizon must be a non-negative integer or None, got {h!r}")
    kind = None if support is None else _support_kind(support, confidence)
    return Rule.from_options(
        "almost-sure" if mode is None else mode,
        delta=delta,
        lam=lam,
        horizon=None if h is None else int(h),
        confidence=confidence,
    ).replace(support=kind)


def _support_kind(support: Any, confidence: float | None) -> str:
    from ltlshield.mdp.confidence import support_kind

    if confidence is None:
        raise UserError("support only applies to robust shields: give a confidence too")
    try:
        return support_kind(support)
    except (TypeError, ValueError) as err:
        raise UserError(str(err)) from None


def make_mode(
    mode: str = "almost-sure",
    *,
    horizon: int | None = DEFAULT_HORIZON,
    delta: float | None = None,
    lam: float | None = None,
    confidence: float | None = None,
    support: Any = None,
) -> Rule:
    """Validate the old mode keywords (UserError on conflicts or values out of range)."""
    return make_rule(
        mode=mode, horizon=horizon, delta=delta, lam=lam, confidence=confidence, support=support
    )


def load_spec_parts(spec: SpecLike | SpecParts) -> SpecParts:
    """Accept a SafetyAutomaton, a Spec, a Formula, spec text, a formula or a spec file path.

    A string is a spec file if such a file exists; spec text if it has several lines or starts
    with a declaration (``state``, ``action``, ``define``, ``safety``); otherwise one formula.
    """
    if isinstance(spec, SpecParts):
        return spec
    if isinstance(spec, SafetyAutomaton):
        return SpecParts(spec, spec.formula, (), ())
    if isinstance(spec, str | os.PathLike) and not (isinstance(spec, str) and _is_spec_text(spec)):
        data = _spec_file_bytes(os.fspath(spec))
        if data is not None:
            return _spec_file_parts(os.fspath(spec), data)
    from ltlshield.logic.printer import to_spot

    if isinstance(spec, str) and _is_spec_text(spec):
        from ltlshield.logic.parser import parse_spec

        spec = parse_spec(spec, source="<spec>")
    elif isinstance(spec, str | os.PathLike):
        from ltlshield.logic.parser import load_spec_or_formula

        spec = load_spec_or_formula(os.fspath(spec))
    if isinstance(spec, Formula):
        from ltlshield.automata.translate import translate

        return SpecParts(translate(spec), to_spot(spec), (), ())
    return _parts_of_spec(spec)


def _parts_of_spec(spec: Any) -> SpecParts:
    """The parts of a parsed spec (a ``Spec`` or an object with its fields)."""
    from ltlshield.automata.translate import translate
    from ltlshield.logic.printer import to_spot

    formula = getattr(spec, "formula", None)
    if not isinstance(formula, Formula):
        raise UserError(f"expected a spec, formula or automaton, got {type(spec).__name__}")
    state_props = tuple(getattr(spec, "state_props", ()))
    action_props = tuple(getattr(spec, "action_props", ()))
    monitor = prioritized_monitor(spec, to_spot(formula))
    if monitor is not None:  # safety[N] lines: the product needs every level's monitor
        docs = tuple(levels_doc(monitor, spec))
        return SpecParts(
            monitor.automaton, to_spot(formula), state_props, action_props, monitor, docs
        )
    return SpecParts(translate(spec), to_spot(formula), state_props, action_props)


def _spec_file_bytes(path: str) -> bytes | None:
    """The bytes of the spec file ``path`` names (as ``load_spec_or_formula`` tells a file
    from a formula), or None: not a file, or unreadable (the parser's path reports it)."""
    if "\n" in path or len(path) >= 4096 or not os.path.isfile(path):
        return None
    try:
        with open(path, "rb") as handle:
            return handle.read()
    except OSError:
        return None


def _spec_file_parts(path: str, data: bytes) -> SpecParts:
    """A spec file's parts from its bytes: from the user's spec cache when this very file was
    translated before (``automata/spec_cache``: no Lark, no dd), else parsed as
    ``load_spec`` does and cached (ordinary monitors only)."""
    from ltlshield.automata import spec_cache

    hit = spec_cache.lookup(data)
    if hit is not None:
        return SpecParts(*hit)
    from ltlshield.logic.parser import decode_spec_bytes, parse_spec

    p = Path(path)
    parts = _parts_of_spec(parse_spec(decode_spec_bytes(data, str(p)), source=str(p)))
    if parts.monitor is None:
        spec_cache.store(data, (parts.automaton, parts.text, parts.state_props, parts.action_props))
    return parts


_KEYWORDS = ("state", "action", "define", "safety")


def _is_spec_text(text: str) -> bool:
    """Spec text rather than a path or one formula: its first line (comments and blank lines
    skipped) starts with a declaration keyword followed by more text."""
    if "\n" not in text and len(text) < 4096 and os.path.isfile(text):
        return False
    for line in text.splitlines():
        words = line.split("#", 1)[0].split(None, 1)
        if words:
            rest = words[1] if len(words) == 2 else ""
            if words[0].startswith("safety["):  # a prioritized line: safety[N] name: ...
                return True
            return words[0] in _KEYWORDS and (rest[:1].isalnum() or rest[:1] in ('"', "_"))
    return False


def _is_model_path(path: str | os.PathLike[str]) -> bool:
    """A path that names a known model (``.prism``, ``.nm``, ``.drn``, ``.tra``, ...)."""
    from ltlshield.mdp.storm_models import MODEL_SUFFIXES

    return os.fspath(path).lower().endswith(MODEL_SUFFIXES)


def load_mdp(mdp: ModelLike, confidence: float | None, support: Any = None) -> MDP:
    """Accept an MDP, a Counts or a counts file path (estimated with ``confidence`` and
    ``support``; an MDP is taken as it is). A path ending in a known-model suffix (``.prism``,
    ``.nm``, ``.drn``, ``.tra``, ...) is read by ``mdp.storm_models.load_model`` (no
    constants: call ``load_model`` yourself for those)."""
    if isinstance(mdp, MDP):
        if confidence is not None and mdp.l1_radius is None:
            raise ModelError(
                "confidence needs counts (pass a Counts or a counts file), "
                "or an MDP estimated with confidence"
            )
        return mdp
    from ltlshield.mdp.counts import Counts, load_counts
    from ltlshield.mdp.estimate import estimate
    from ltlshield.solve import native

    if isinstance(mdp, str | os.PathLike):
        if _is_model_path(mdp):  # a known model (PRISM, DRN, .tra): read by stormpy
            from ltlshield.mdp.storm_models import load_model

            return load_mdp(load_model(mdp), confidence, support)
        mdp = load_counts(mdp)
    if not isinstance(mdp, Counts):
        raise UserError(f"expected an MDP, Counts or counts file, got {type(mdp).__name__}")
    kind = "observed" if support is None else support
    return estimate(mdp, confidence=confidence, support=kind, kernel=native.kernels())


def named_states(mdp: MDP) -> MDP:
    """The MDP with every state named by ``state_name`` (``str()`` of hashables: the one rule
    at build, save, load and run time; issue 9, defect 3)."""
    if set(map(type, mdp.states)) <= {str}:  # C-level scan (a warm re-synthesis pays it)
        return mdp
    names = tuple(state_name(s) for s in mdp.states)
    if len(set(names)) != len(names):
        seen: dict[str, object] = {}
        for raw, name in zip(mdp.states, names, strict=True):
            if name in seen:
                raise ModelError(
                    f"states {seen[name]!r} and {raw!r} have the same name {name!r} "
                    "(state names are str() of the states)"
                )
            seen[name] = raw
    return dataclasses.replace(mdp, states=names)


def _support_of_model(rule: Rule, mdp: MDP) -> Rule:
    """A robust MDP estimated with support="unknown" (it has the sink state) says so."""
    from ltlshield.mdp.confidence import UNSEEN

    if rule.confidence is not None and rule.support is None and UNSEEN in mdp.states:
        return rule.replace(support="unknown")
    return rule


def check_fit(parts: SpecParts, mdp: MDP, *, strict: bool = False, warn: bool = True) -> None:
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
            f"state proposition(s) {name_list(missing)} appear in no MDP label, "
            "so the shield treats them as always false"
        )
        if strict:
            raise ModelError(message)
        if warn:
            warnings.warn(message, PropositionWarning, stacklevel=3)
