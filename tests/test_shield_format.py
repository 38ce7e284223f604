"""shield.json validation: corrupt or foreign files fail with the file and JSON path named."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
from test_shield_support import bomb_monitor, random_mdp

from ltlshield.cli import main
from ltlshield.errors import FormatError
from ltlshield.shield.runtime import Shield
from ltlshield.shield.synthesis import synthesize


@pytest.fixture(scope="module")
def good() -> dict:
    mdp = random_mdp(np.random.default_rng(11), n_states=8, actions=("a", "b"))
    return json.loads(synthesize(bomb_monitor(), mdp, mode="max-risk", delta=0.1).to_json())


def first_entry(doc: dict) -> dict:
    return doc["table"]["0"][doc["initial"]["state"]]


def load_text(tmp_path, text: str) -> Shield:
    path = tmp_path / "bad.json"
    path.write_text(text)
    return Shield.load(path)


def test_good_file_loads(good, tmp_path):
    assert load_text(tmp_path, json.dumps(good)).allowed()


def test_truncated_file(good, tmp_path):
    text = json.dumps(good)
    with pytest.raises(FormatError, match=r"bad\.json:1:\d+: not valid JSON"):
        load_text(tmp_path, text[: len(text) // 2])


def test_nan_and_infinity_are_refused(good, tmp_path):
    for const in ("NaN", "Infinity", "-Infinity"):
        doc = copy.deepcopy(good)
        first_entry(doc)["values"]["a"] = "@@"
        text = json.dumps(doc).replace('"@@"', const)
        with pytest.raises(FormatError, match=f"{const} is not a valid JSON number"):
            load_text(tmp_path, text)


def test_not_utf8_or_missing(tmp_path):
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(FormatError, match="not a UTF-8 text file"):
        Shield.load(tmp_path / "bin.json")
    with pytest.raises(FormatError, match="cannot read"):
        Shield.load(tmp_path / "missing.json")


def mutate(doc: dict, path: tuple, value: object) -> dict:
    doc = copy.deepcopy(doc)
    target = doc
    for key in path[:-1]:
        target = target[key]
    if value is KeyError:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return doc


CASES = [
    (("format",), "ltlshield.counts/1", r"\$\.format: expected 'ltlshield.shield/1'.*counts file"),
    (("format",), "something/9", r"\$\.format: expected"),
    (("actions",), "a b", r"\$\.actions: expected an array of strings, got a string"),
    (("actions",), ["a", "a"], r"\$\.actions\[1\]: duplicate name 'a'"),
    (("actions",), [], r"\$\.actions: expected at least one name"),
    (("states",), {"s0": 1}, r"\$\.states: expected an array"),
    (("labels",), [], r"\$\.labels: expected an object"),
    (("labels", "nowhere"), ["bomb"], r"\$\.labels\['nowhere'\]: unknown state"),
    (("mode", "kind"), "optimistic", r"\$\.mode\.kind: expected one of"),
    (("mode", "delta"), 1.5, r"\$\.mode\.delta: expected a number in \[0, 1\]"),
    (("mode", "delta"), None, r"\$\.mode\.delta: max-risk mode needs"),
    (("mode", "horizon"), -1, r"\$\.mode\.horizon: expected an integer >= 0"),
    (("automaton", "states"), "3", r"\$\.automaton\.states: expected an integer"),
    (("automaton", "edges"), [[0, "bomb &", 1]], r"\$\.automaton\.edges: bad guard"),
    (("automaton", "edges"), [[0, "bomb", 9]], r"\$\.automaton\.edges\[0\]\[2\]"),
    (("automaton", "edges"), [[0, "zap", 1]], r"\$\.automaton\.edges: bad guard"),
    (("initial", "state"), "nowhere", r"\$\.initial\.state: unknown state"),
    (("initial", "q"), True, r"\$\.initial\.q: expected an integer, got a boolean"),
    (("table", "0"), [], r"\$\.table\['0'\]: expected an object"),
    (("table", "x"), {}, r"\$\.table\['x'\]: expected an automaton state"),
    (("table", "7"), {}, r"\$\.table\['7'\]: expected an automaton state"),
    (("table", "0", "nowhere"), {"allowed": ["a"], "values": {"a": 1, "b": 1}},
     r"\$\.table\['0'\]\['nowhere'\]: unknown state"),
]  # fmt: skip


@pytest.mark.parametrize(("path", "value", "message"), CASES)
def test_bad_values_name_the_json_path(good, tmp_path, path, value, message):
    with pytest.raises(FormatError, match=message) as info:
        load_text(tmp_path, json.dumps(mutate(good, path, value)))
    assert str(info.value).startswith(str(tmp_path / "bad.json"))
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "key",
    ["format", "spec", "mode", "actions", "states", "labels", "automaton", "initial", "table"],
)
def test_missing_required_keys(good, key):
    with pytest.raises(FormatError, match=rf"\$: missing required key '{key}'"):
        Shield.from_dict(mutate(good, (key,), KeyError))


ENTRY_CASES = [
    ("allowed", KeyError, ": missing required key 'allowed'"),
    ("values", KeyError, ": missing required key 'values'"),
    ("allowed", [], r"\.allowed: expected a non-empty array"),
    ("allowed", "a", r"\.allowed: expected a non-empty array"),
    ("allowed", ["jump"], r"\.allowed\[0\]: unknown action 'jump'"),
    ("allowed", ["a", "a"], r"\.allowed: duplicate action"),
    ("values", {"a": 1.0, "b": 1.0, "jump": 1.0}, r"\.values: unknown action 'jump'"),
    ("values", {"a": 1.0}, r"\.values: missing the value of action 'b'"),
    ("values", {"a": "1", "b": 1.0}, r"\.values\.a: expected a probability"),
    ("values", {"a": True, "b": 1.0}, r"\.values\.a: expected a probability"),
    ("values", {"a": 1.5, "b": 1.0}, r"\.values\.a: expected a probability"),
    ("values", {"a": -0.5, "b": 1.0}, r"\.values\.a: expected a probability"),
    ("fallback", "yes", r"\.fallback: expected a boolean"),
    ("values", [1.0, 1.0], r"\.values: expected an object"),
]


@pytest.mark.parametrize(("key", "value", "message"), ENTRY_CASES)
def test_bad_table_entries(good, key, value, message):
    doc = copy.deepcopy(good)
    entry = first_entry(doc)
    if value is KeyError:
        del entry[key]
    else:
        entry[key] = value
    with pytest.raises(FormatError, match=r"\$\.table\['0'\]\['s0'\]" + message):
        Shield.from_dict(doc)


def test_unranked_allowed_list_is_refused(good):
    doc = copy.deepcopy(good)
    entry = first_entry(doc)
    entry["allowed"], entry["values"] = ["a", "b"], {"a": 0.5, "b": 0.9}
    with pytest.raises(FormatError, match="not ranked safest first"):
        Shield.from_dict(doc)


def test_support_is_checked_when_a_product_view_needs_it(good, tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(mutate(good, ("support",), {"s0": {"zap": ["s1"]}})))
    sh = Shield.load(path)  # the runtime never reads 'support': loading stays fast
    with pytest.raises(FormatError, match=r"\$\.support\['s0'\]\['zap'\]: unknown action"):
        sh.support  # noqa: B018
    assert main(["dot", str(path), "--product"]) == 2
    assert "unknown action 'zap'" in capsys.readouterr().err
    path.write_text(json.dumps(mutate(good, ("support", "s0", "a"), ["nowhere"])))
    with pytest.raises(FormatError, match=r"\$\.support\['s0'\]\['a'\]\[0\]: unknown state"):
        Shield.load(path).support  # noqa: B018


def test_missing_initial_entry_and_non_objects(good):
    doc = copy.deepcopy(good)
    del doc["table"]["0"][doc["initial"]["state"]]
    with pytest.raises(FormatError, match="no entry for the initial product state"):
        Shield.from_dict(doc)
    with pytest.raises(FormatError, match="expected a JSON object"):
        Shield.from_dict([1, 2])  # type: ignore[arg-type]


def test_cli_reports_a_corrupt_file_in_one_line(good, tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(mutate(good, ("table", "0", "s0", "allowed"), ["jump"])))
    for argv in (["show", str(path)], ["dot", str(path)]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err
        assert "unknown action 'jump'" in err and str(path) in err


def test_files_written_by_synthesis_match_the_json_schema(good):
    jsonschema = pytest.importorskip("jsonschema")
    from pathlib import Path

    schema_path = Path(__file__).resolve().parent.parent / "docs/schemas/shield.schema.json"
    schema = json.loads(schema_path.read_text())
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(good, schema)
    bad = mutate(good, ("table", "0", "s0", "values", "a"), 1.5)
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def test_fast_and_slow_validation_agree(good):
    from ltlshield.shield.fileformat import _check_entry, _Checker, _row_fast

    actions = tuple(good["actions"])
    c = _Checker("x")

    def fast_entries(entries):
        patterns = {}
        got = _row_fast(entries, actions, frozenset(actions), patterns)
        if got is None:
            return None
        names = list(patterns)
        pattern, vals, fallback = got
        return [
            (names[k], v, f)
            for k, v, f in zip(pattern.tolist(), vals.tolist(), fallback.tolist(), strict=True)
        ]

    for q_key, row in good["table"].items():
        fast = fast_entries(list(row.values()))
        assert fast is not None
        slow = [_check_entry(c, e, q_key, actions, frozenset(actions)) for e in row.values()]
        assert [(k, list(v), f) for k, v, f in fast] == [(k, list(v), f) for k, v, f in slow]
    # a tie broken by rounding noise (within 1e-12): both paths accept it, ranked as written
    entry = {"allowed": ["a", "b"], "values": {"a": 0.5, "b": 0.5 + 1e-13}}
    assert fast_entries([entry]) == [(("a", "b"), [0.5, 0.5 + 1e-13], False)]
    assert _check_entry(c, entry, "p", actions, frozenset(actions))[0] == ("a", "b")
    # a real increase is refused by the fast path; the slow one names it
    entry = {"allowed": ["a", "b"], "values": {"a": 0.5, "b": 0.6}}
    assert fast_entries([entry]) is None
    with pytest.raises(FormatError, match="not ranked safest first"):
        _check_entry(c, entry, "p", actions, frozenset(actions))


def test_lone_surrogate_and_huge_number_are_format_errors(good, tmp_path, capsys):
    """QA regressions: `ltlshield show` crashed (exit 1) printing a lone surrogate."""
    doc = copy.deepcopy(good)
    doc["spec"] = "@@"
    text = json.dumps(doc)
    p = tmp_path / "s.json"
    p.write_text(text.replace('"@@"', '"G !a\\udc00"'))
    with pytest.raises(FormatError, match=r"\$\.spec: invalid string: a lone UTF-16 surrogate"):
        Shield.load(p)
    assert main(["show", str(p)]) == 2 and "Traceback" not in capsys.readouterr().err
    p.write_text(
        text.replace('"@@"', '"G !a"').replace('"horizon": 10', '"horizon": ' + "9" * 5000)
    )
    with pytest.raises(FormatError, match="a number with more than 4300 digits"):
        Shield.load(p)
