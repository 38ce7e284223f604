"""User-facing errors: each carries a one-line message the CLI prints (exit status 2).

Library code raises these for bad input; the CLI catches ``UserError`` and prints
``str(err)`` without a traceback. Anything else escaping is a bug (exit status 1).

Every error about a bad argument value (a formula that does not parse, a malformed file, an
MDP that does not fit the spec, an unknown state at run time) is also a ``ValueError``, and
``ArgumentTypeError`` is also a ``TypeError``, so library users can catch them the Python way
without knowing ltlshield's classes:

>>> from ltlshield.errors import SpecSyntaxError
>>> issubclass(SpecSyntaxError, ValueError)
True
>>> try:
...     raise SpecSyntaxError("<formula>:1:3: expected a formula")
... except ValueError as err:
...     print(err)
<formula>:1:3: expected a formula
"""

from __future__ import annotations

__all__ = [
    "ArgumentError",
    "ArgumentTypeError",
    "FormatError",
    "ModelError",
    "NotSafetyError",
    "RuntimeShieldError",
    "SpecError",
    "SpecSyntaxError",
    "UserError",
]


def name_list(names: list[str] | tuple[str, ...], limit: int = 10) -> str:
    """Names for a one-line message: the first ``limit`` and how many more (10^5 unused
    propositions made a 789 KB warning line)."""
    shown = ", ".join(names[:limit])
    return shown if len(names) <= limit else f"{shown}, ... and {len(names) - limit} more"


class UserError(Exception):
    """Bad input or usage. ``str(err)`` is the complete one-line (or caret-annotated) message."""

    exit_code = 2


class ArgumentError(UserError, ValueError):
    """A library call got an argument with a bad value (a negative horizon, δ outside [0, 1])."""


class ArgumentTypeError(UserError, TypeError):
    """A library call got an argument of the wrong type (a list where a state name belongs)."""


class SpecSyntaxError(UserError, ValueError):
    """A formula or spec file does not parse; the message has file:line:col, a caret and what
    was expected."""


class SpecError(UserError, ValueError):
    """A spec that parses but is refused: undeclared names, macro cycles, bad bounds, ..."""


class NotSafetyError(UserError, ValueError):
    """The formula is outside the safety fragment, so no shield can enforce it."""


class FormatError(UserError, ValueError):
    """A JSON/HOA/NPZ/map file that is malformed; the message names the file and JSON path/line."""


class ModelError(UserError, ValueError):
    """An MDP/spec/shield combination that does not fit together (actions, labels, states)."""


class RuntimeShieldError(UserError, ValueError):
    """Runtime misuse of a shield: unknown state or action, step before reset."""
