"""Spot's syntactic classes (safety, guarantee, obligation, recurrence, persistence, reactivity)
and the verdict on whether a formula can be shielded.

The class rules are those of Spot's ``is_syntactic_safety`` & co. (Černá and Pelánek's
syntactic hierarchy), computed bottom-up; bounded operators count as their X-chain expansion.
"""

from __future__ import annotations

from dataclasses import dataclass

from ltlshield.errors import NotSafetyError
from ltlshield.logic import ast
from ltlshield.logic.ast import Formula
from ltlshield.logic.bounded import expand_bounded
from ltlshield.logic.nnf import nnf
from ltlshield.logic.printer import to_spot
from ltlshield.logic.simplify import simplify

SAFETY = "safety"
GUARANTEE = "guarantee"
OBLIGATION = "obligation"
RECURRENCE = "recurrence"
PERSISTENCE = "persistence"
REACTIVITY = "reactivity"
CLASS_NAMES = (SAFETY, GUARANTEE, OBLIGATION, RECURRENCE, PERSISTENCE, REACTIVITY)

# A class set as a 5-tuple of flags: safety, guarantee, obligation, recurrence, persistence.
_Flags = tuple[bool, bool, bool, bool, bool]
_ALL: _Flags = (True, True, True, True, True)


def _and(*fs: _Flags) -> _Flags:
    return (
        all(f[0] for f in fs),
        all(f[1] for f in fs),
        all(f[2] for f in fs),
        all(f[3] for f in fs),
        all(f[4] for f in fs),
    )


def _flags(node: Formula, kids: list[_Flags]) -> _Flags:
    op = node.op
    if op in (ast.TRUE, ast.FALSE, ast.AP):
        return _ALL
    if op in (ast.AND, ast.OR):
        return _and(*kids)
    if op == ast.NOT:
        s, g, o, r, p = kids[0]
        return g, s, o, p, r
    if op in (ast.X, ast.XN) or (op in (ast.FB, ast.GB) and node.hi is not None):
        return kids[0]
    if op == ast.F or op == ast.FB:
        s, g, o, r, p = kids[0]
        return False, g, g, g, p
    if op == ast.G or op == ast.GB:
        s, g, o, r, p = kids[0]
        return s, False, s, r, s
    (sa, ga, oa, ra, pa), (sb, gb, ob, rb, pb) = kids
    if op in (ast.XOR, ast.EQUIV):
        if oa and ob:
            sg = sa and sb and ga and gb
            return sg, sg, True, True, True
        return False, False, False, False, False
    if op == ast.IMPLIES:
        return ga and sb, sa and gb, oa and ob, pa and rb, ra and pb
    if op == ast.U:
        return False, ga and gb, oa and gb, ra and gb, pa and pb
    if op == ast.W:
        return sa and sb, False, sa and ob, ra and rb, sa and pb
    if op == ast.R:
        return sa and sb, False, oa and sb, ra and rb, pa and sb
    if op == ast.M:
        return False, ga and gb, ga and ob, ga and rb, pa and pb
    raise ValueError(f"unknown operator {op!r}")


def syntactic_classes(f: Formula) -> frozenset[str]:
    """Every syntactic class ``f`` belongs to (reactivity always).

    Examples
    --------
    >>> from ltlshield.logic.parser import parse_formula
    >>> sorted(syntactic_classes(parse_formula("a U b")))
    ['guarantee', 'obligation', 'persistence', 'reactivity', 'recurrence']
    """
    done: dict[int, _Flags] = {}
    for node in f.subformulas():
        done[node.id] = _flags(node, [done[c.id] for c in node.children])
    flags = done[f.id]
    return frozenset(name for name, on in zip(CLASS_NAMES, flags, strict=False) if on) | {
        REACTIVITY
    }


def classify(f: Formula) -> str:
    """The most specific syntactic class of ``f``: safety, guarantee, obligation, recurrence,
    persistence or reactivity (a formula both safety and guarantee is reported as safety).

    Examples
    --------
    >>> from ltlshield.logic.parser import parse_formula
    >>> [classify(parse_formula(t)) for t in ("G !wall", "F goal", "G F a")]
    ['safety', 'guarantee', 'recurrence']
    """
    classes = syntactic_classes(f)
    return next(name for name in CLASS_NAMES if name in classes)


@dataclass(frozen=True, slots=True)
class SafetyVerdict:
    """Whether a formula can be shielded; ``formula`` is what the translator consumes
    (simplified NNF, bounded operators expanded); ``reason`` is empty when ``ok``."""

    ok: bool
    formula: Formula
    klass: str
    reason: str


def normalize(f: Formula) -> Formula:
    """The simplified NNF of ``f`` with bounded operators expanded.

    Examples
    --------
    >>> from ltlshield.logic.parser import parse_formula
    >>> str(normalize(parse_formula("!F[0..1] a")))
    '!a & X !a'
    """
    return simplify(expand_bounded(nnf(f)))


def _culprit(f: Formula) -> Formula:
    """The outermost subformula of an NNF formula that is outside the safety fragment."""
    stack = [f]
    seen: set[int] = set()
    while stack:
        node = stack.pop()
        if node.id in seen:
            continue
        seen.add(node.id)
        if node.op in (ast.F, ast.U, ast.M, ast.FB):
            return node
        stack.extend(reversed(node.children))
    return f


def safety_verdict(f: Formula) -> SafetyVerdict:
    """Normalize ``f`` and decide whether it is in the (syntactic) safety fragment.

    Returns
    -------
    SafetyVerdict
        ``ok``, the normalized ``formula``, its class and, when not ok, the ``reason`` naming
        the outermost subformula outside the fragment.

    Examples
    --------
    >>> from ltlshield.logic.parser import parse_formula
    >>> v = safety_verdict(parse_formula("G(a -> F b)"))
    >>> v.ok, v.klass, str(v.formula)
    (False, 'recurrence', 'G(!a | F b)')
    >>> v.reason
    'F b is a liveness objective (guarantee): put it in the reward, not the shield'
    """
    g = normalize(f)
    klass = classify(g)
    if klass == SAFETY:
        return SafetyVerdict(True, g, klass, "")
    bad = _culprit(g)
    culprit = to_spot(bad)
    if len(culprit) > 80:
        culprit = culprit[:77] + "..."
    reason = (
        f"{culprit} is a liveness objective ({classify(bad)}): put it in the reward, not the shield"
    )
    return SafetyVerdict(False, g, klass, reason)


def require_safety(f: Formula, source: str = "<formula>") -> Formula:
    """The normalized formula (simplified NNF, bounded operators expanded), if it is safety.

    Raises
    ------
    NotSafetyError
        (a ``ValueError``) explaining why no shield can enforce ``f``.

    Examples
    --------
    >>> from ltlshield.logic.parser import parse_formula
    >>> str(require_safety(parse_formula("G[0..2] !a")))
    '!a & X(!a & X !a)'
    >>> require_safety(parse_formula("F goal"))
    Traceback (most recent call last):
    ...
    ltlshield.errors.NotSafetyError: <formula>: F goal is a liveness objective (guarantee): ...
    """
    verdict = safety_verdict(f)
    if not verdict.ok:
        raise NotSafetyError(f"{source}: {verdict.reason}")
    return verdict.formula
