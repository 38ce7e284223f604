"""The letters an automaton reads over an MDP, and δ for all of them at once.

DESIGN.md's convention: in MDP state s taking action a the automaton reads ``L(s) ∪ props(a)``,
where ``props(a)`` defaults to ``{a}`` (the action's name is a proposition). States with equal
labels read equal letters, so the letters are indexed by (label class, action): letter
``li * n_actions + a``. The product (synthesis) and the runtime (``Shield.load``) both build
their transition tables here, so they cannot disagree. Standard library and numpy only: the
deployed runtime imports this module.

>>> from ltlshield.automata.guards import parse_guard
>>> from ltlshield.automata.safety import Edge, SafetyAutomaton
>>> ap = ("bomb", "stay")
>>> aut = SafetyAutomaton(ap, 1, 0, (Edge(0, parse_guard("!(bomb & stay)", ap), 0),))
>>> letter_table(aut, (frozenset(), frozenset({"bomb"})), ("go", "stay"))
array([[ 0,  0,  0, -1]], dtype=int32)
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from ltlshield.automata.safety import SafetyAutomaton
from ltlshield.errors import ModelError

__all__ = ["action_letters", "letter_table", "letters"]


def action_letters(
    actions: Sequence[str], action_props: Mapping[str, Iterable[str]] | None = None
) -> dict[str, frozenset[str]]:
    """``props(a)`` for every action: ``{a}`` unless ``action_props`` says otherwise.

    Raises
    ------
    ModelError
        If ``action_props`` names an action that is not in ``actions``.

    >>> props = action_letters(("left", "right"), {"left": ["west", "move"]})
    >>> {a: sorted(p) for a, p in props.items()}
    {'left': ['move', 'west'], 'right': ['right']}
    """
    props = {a: frozenset((a,)) for a in actions}
    if action_props is not None:
        unknown = set(action_props) - set(actions)
        if unknown:
            raise ModelError(f"action_props: unknown actions {sorted(unknown)}")
        props.update({a: frozenset(v) for a, v in action_props.items()})
    return props


def letters(
    label_sets: Sequence[frozenset[str]],
    actions: Sequence[str],
    action_props: Mapping[str, Iterable[str]] | None = None,
) -> list[frozenset[str]]:
    """Every letter ``label ∪ props(a)``, label class major: index ``li * len(actions) + a``.

    >>> [sorted(x) for x in letters((frozenset(), frozenset({"bomb"})), ("go",))]
    [['go'], ['bomb', 'go']]
    """
    props = action_letters(actions, action_props)
    return [ls | props[a] for ls in label_sets for a in actions]


def letter_table(
    automaton: SafetyAutomaton,
    label_sets: Sequence[frozenset[str]],
    actions: Sequence[str],
    action_props: Mapping[str, Iterable[str]] | None = None,
) -> np.ndarray:
    """δ for every (q, label class, action): int32 ``(n_q, len(label_sets) * len(actions))``,
    ``SINK`` (-1) where the action violates the specification at once.

    Raises
    ------
    ModelError
        If ``action_props`` names an unknown action.
    """
    return automaton.transition_table(letters(label_sets, actions, action_props))
