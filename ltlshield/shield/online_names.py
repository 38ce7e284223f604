"""The names an online shield is given, checked (shield/online.py, shield/online_model.py):
its action names (``resolve_actions``) and the propositions ``labels(state)`` returns for a
state met online (``checked_label``); a clear UserError / ModelError otherwise."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ltlshield.errors import ModelError, UserError
from ltlshield.mdp.counts import Counts

__all__ = ["checked_label", "resolve_actions"]


def resolve_actions(
    prior: Any, actions: Sequence[str] | None, declared: tuple[str, ...]
) -> tuple[str, ...]:
    """The online shield's action names: a ``Counts`` prior's (``actions``, if given, must
    equal them), else ``actions`` or the spec's ``declared`` ones (distinct non-empty
    strings; a UserError / ModelError otherwise)."""
    if isinstance(actions, str):
        raise UserError(f"actions must be a list of action names, got {actions!r}")
    if isinstance(prior, Counts):
        if actions is not None and tuple(actions) != prior.actions:
            raise ModelError(
                f"actions {list(actions)} differ from the prior's {list(prior.actions)}"
            )
        return prior.actions
    names = tuple(actions) if actions is not None else declared
    if not names:
        raise UserError(
            "the online shield needs the action names: pass actions=[name of env action "
            "0, 1, ...] or declare them in the spec ('action left, right')"
        )
    bad = [a for a in names if not isinstance(a, str) or not a]
    if bad or len(set(names)) != len(names):
        raise UserError(f"actions must be distinct non-empty strings, got {list(names)}")
    return names


def checked_label(props: Any, name: str) -> frozenset[str]:
    """What ``labels(state)`` returned for the state named ``name`` as a label (None: no
    propositions); a string or a proposition that is not a non-empty string is a UserError."""
    if props is None:
        return frozenset()
    if isinstance(props, str):
        raise UserError(
            f"labels({name!r}) returned the string {props!r}; return a set of propositions "
            f"({{{props!r}}})"
        )
    out = frozenset(props)
    bad = [p for p in out if not isinstance(p, str) or not p]
    if bad:
        raise UserError(f"labels({name!r}): propositions must be non-empty strings, got {bad}")
    return out
