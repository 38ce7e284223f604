"""Errors about arguments are also Python's ValueError/TypeError (issue 10)."""

from __future__ import annotations

import pytest

from ltlshield import errors
from ltlshield.errors import UserError


@pytest.mark.parametrize(
    "cls",
    [
        errors.ArgumentError,
        errors.SpecSyntaxError,
        errors.SpecError,
        errors.NotSafetyError,
        errors.FormatError,
        errors.ModelError,
        errors.RuntimeShieldError,
    ],
)
def test_argument_errors_are_value_errors(cls: type[UserError]) -> None:
    assert issubclass(cls, UserError)
    assert issubclass(cls, ValueError)
    assert cls("x").exit_code == 2


def test_argument_type_error_is_a_type_error() -> None:
    assert issubclass(errors.ArgumentTypeError, UserError)
    assert issubclass(errors.ArgumentTypeError, TypeError)


def test_library_calls_raise_catchable_value_errors(tmp_path) -> None:
    from ltlshield.automata.translate import translate
    from ltlshield.logic.parser import parse_formula
    from ltlshield.mdp.counts import load_counts

    with pytest.raises(ValueError, match="expected"):
        parse_formula("G (a &")
    with pytest.raises(ValueError, match="liveness"):
        translate(parse_formula("F a"))
    bad = tmp_path / "c.json"
    bad.write_text("{}")
    with pytest.raises(ValueError, match=r"\$"):
        load_counts(bad)
    npz = tmp_path / "c.npz"
    npz.write_bytes(b"not a zip")
    with pytest.raises(errors.FormatError, match=r"not a \.npz archive"):
        load_counts(npz)
