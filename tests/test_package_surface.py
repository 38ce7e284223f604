"""The package's top level: every public name resolves lazily, ``dir()`` lists them (issue 10)."""

from __future__ import annotations

import importlib
import json
import subprocess
import sys

import ltlshield

HEAVY = ("lark", "dd", "scipy", "networkx", "gymnasium", "matplotlib", "click", "rich")


def test_every_public_name_resolves_to_its_module_object() -> None:
    for name in ltlshield.__all__:
        if name == "__version__":
            continue
        module = importlib.import_module(ltlshield._LAZY[name])
        assert getattr(ltlshield, name) is getattr(module, name), name


def test_dir_lists_the_public_names() -> None:
    listed = dir(ltlshield)
    for name in ("Counts", "MDP", "Spec", "Formula", "SafetyAutomaton", "load_spec",
                 "save_counts", "counts_from_transitions", "translate", "SpecError"):  # fmt: skip
        assert name in listed and name in ltlshield.__all__


def test_unknown_name_is_an_attribute_error() -> None:
    try:
        ltlshield.no_such_name  # noqa: B018
    except AttributeError as err:
        assert "no_such_name" in str(err)
    else:  # pragma: no cover
        raise AssertionError("expected AttributeError")


def test_import_and_dir_load_nothing_heavy() -> None:
    code = (
        "import sys, json, ltlshield\n"
        "names = dir(ltlshield)\n"
        "from ltlshield import Shield, UserError, SpecError\n"
        f"print(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert json.loads(out.stdout) == []
