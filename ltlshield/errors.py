"""User-facing errors: each carries a one-line message the CLI prints (exit status 2).

Library code raises these for bad input; the CLI catches ``UserError`` and prints
``str(err)`` without a traceback. Anything else escaping is a bug (exit status 1).
"""

from __future__ import annotations


class UserError(Exception):
    """Bad input or usage. ``str(err)`` is the complete one-line (or caret-annotated) message."""

    exit_code = 2


class SpecSyntaxError(UserError):
    """A formula or spec file does not parse; the message has file:line:col, a caret and what
    was expected."""


class SpecError(UserError):
    """A spec that parses but is refused: undeclared names, macro cycles, bad bounds, ..."""


class NotSafetyError(UserError):
    """The formula is outside the safety fragment, so no shield can enforce it."""


class FormatError(UserError):
    """A JSON/HOA/NPZ/map file that is malformed; the message names the file and JSON path/line."""


class ModelError(UserError):
    """An MDP/spec/shield combination that does not fit together (actions, labels, states)."""


class RuntimeShieldError(UserError):
    """Runtime misuse of a shield: unknown state or action, step before reset."""
