"""counts.json / .npz: round trips, and one bad-input test per validation rule."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ltlshield.errors import FormatError, ModelError, UserError
from ltlshield.mdp.counts import (
    Counts,
    counts_from_dict,
    counts_from_transitions,
    counts_to_dict,
    load_counts,
    save_counts,
)

GOOD: dict[str, Any] = {
    "format": "ltlshield.counts/1",
    "actions": ["right", "down", "left", "up", "stay"],
    "states": ["0,0", "1,0", "0,1", "4,2"],
    "initial": "0,0",
    "labels": {"4,2": ["bomb"], "1,0": ["wall", "x"]},
    "counts": {"0,0": {"right": {"1,0": 9, "0,0": 1}, "down": {"0,1": 10}}},
    "prior": {"0,0": {"up": {"0,0": 1}}, "4,2": {"stay": {"4,2": 0.5}}},
}


def _same(a: Counts, b: Counts) -> None:
    assert a.states == b.states and a.actions == b.actions and a.initial == b.initial
    assert a.labels_dict() == b.labels_dict()
    for f in ("row", "succ", "count", "prior_row", "prior_succ", "prior_value"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))


def test_parse_good_counts() -> None:
    c = counts_from_dict(GOOD, "x.json")
    assert c.n_states == 4 and c.n_actions == 5 and c.initial == 0
    # row = s * n_actions + a, sorted by (row, succ)
    assert c.row.tolist() == [0, 0, 1]
    assert c.succ.tolist() == [0, 1, 2]
    assert c.count.tolist() == [1, 9, 10]
    assert c.prior_row.tolist() == [3, 3 * 5 + 4]
    assert c.prior_value.tolist() == [1.0, 0.5]
    assert c.label(3) == frozenset({"bomb"}) and c.label(0) == frozenset()


@pytest.mark.parametrize("suffix", [".json", ".npz"])
def test_round_trip(tmp_path: Path, suffix: str) -> None:
    c = counts_from_dict(GOOD)
    path = tmp_path / f"c{suffix}"
    save_counts(c, path)
    _same(load_counts(path), c)


def test_dict_round_trip_is_identity_on_content() -> None:
    c = counts_from_dict(GOOD)
    again = counts_from_dict(counts_to_dict(c))
    _same(again, c)
    assert counts_to_dict(again) == counts_to_dict(c)


def test_from_transitions_sums_repeats() -> None:
    c = counts_from_transitions(
        ["a", "b"], ["go"], "a", {"b": ["goal"]},
        [("a", "go", "b", 2), ("a", "go", "b", 3), ("b", "go", "b", 1)],
        prior=[("a", "go", "a", 0.25)],
    )  # fmt: skip
    assert c.count.tolist() == [5, 1] and c.prior_value.tolist() == [0.25]


def _mutate(path: list[Any], value: Any, delete: bool = False) -> dict[str, Any]:
    obj = copy.deepcopy(GOOD)
    node = obj
    for key in path[:-1]:
        node = node[key]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return obj


BAD = [
    # (mutation path, value, expected fragment of the message)
    (["format"], "ltlshield.counts/2", "$.format"),
    (
        ["counts", "0,0", "right", "1,0"],
        -1,
        '$.counts["0,0"].right["1,0"]: expected a non-negative',
    ),
    (["counts", "0,0", "right", "1,0"], 2.5, "fractional"),
    (["counts", "0,0", "right", "1,0"], 2**60, "at most 2^53-1"),
    (["counts", "0,0", "right", "1,0"], True, "expected a non-negative integer"),
    (["counts", "0,0", "right", "1,0"], "9", "expected a non-negative integer"),
    (["counts", "0,0", "jump"], {"1,0": 1}, '$.counts["0,0"].jump: unknown action'),
    (["counts", "9,9"], {"right": {"1,0": 1}}, '$.counts["9,9"]: unknown state'),
    (["counts", "0,0", "right", "7,7"], 1, "unknown successor state"),
    (["prior", "0,0", "up", "0,0"], -0.5, '$.prior["0,0"].up["0,0"]'),
    (["states"], ["0,0", "1,0", "0,0", "4,2"], "$.states[2]: duplicate name"),
    (["actions"], ["right", "right"], "$.actions[1]: duplicate name"),
    (["initial"], "5,5", "$.initial"),
    (["labels", "4,2"], "bomb", '$.labels["4,2"]: expected a list of proposition names'),
    (["labels", "4,2"], ["bomb", 3], '$.labels["4,2"][1]'),
    (["labels", "8,8"], ["bomb"], '$.labels["8,8"]: unknown state'),
    (["extra"], 1, "$.extra: unknown key"),
    (["states"], [], "$.states: expected a non-empty list"),
]


@pytest.mark.parametrize(("path", "value", "fragment"), BAD)
def test_bad_input_names_json_path(path: list[Any], value: Any, fragment: str) -> None:
    with pytest.raises(FormatError) as info:
        counts_from_dict(_mutate(path, value), "bad.json")
    msg = str(info.value)
    assert msg.startswith("bad.json: ") and fragment in msg and "\n" not in msg


def test_missing_initial() -> None:
    with pytest.raises(FormatError, match=r"missing key 'initial'"):
        counts_from_dict(_mutate(["initial"], None, delete=True))


def test_nan_and_duplicate_keys_in_text(tmp_path: Path) -> None:
    text = json.dumps(GOOD).replace('"1,0": 9', '"1,0": NaN')
    p = tmp_path / "nan.json"
    p.write_text(text)
    with pytest.raises(FormatError, match="NaN"):
        load_counts(p)
    p.write_text(json.dumps(GOOD).replace('"down": {"0,1": 10}', '"right": {"0,1": 10}'))
    with pytest.raises(FormatError, match="duplicate key 'right'"):
        load_counts(p)
    p.write_text("{")
    with pytest.raises(FormatError, match=r"nan\.json:1:2: invalid JSON"):
        load_counts(p)
    with pytest.raises(FormatError, match="no such file"):
        load_counts(tmp_path / "missing.json")


def test_bad_npz(tmp_path: Path) -> None:
    c = counts_from_dict(GOOD)
    p = tmp_path / "c.npz"
    save_counts(c, p)
    with np.load(p) as z:
        data = {k: z[k] for k in z.files}
    data["count"] = data["count"].copy()
    data["count"][1] = -3
    np.savez(p, **data)
    with pytest.raises(FormatError, match=r"\$\.count\[1\]"):
        load_counts(p)
    data["count"][1] = 3
    data["succ"] = data["succ"].copy()
    data["succ"][0] = 99
    np.savez(p, **data)
    with pytest.raises(FormatError, match=r"\$\.succ\[0\]"):
        load_counts(p)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(FormatError, match="npz"):
        load_counts(tmp_path / "junk.npz")


def test_from_transitions_errors() -> None:
    with pytest.raises(ModelError, match=r"counts\[0\]: unknown action 'fly'"):
        counts_from_transitions(["a"], ["go"], "a", {}, [("a", "fly", "a", 1)])
    with pytest.raises(ModelError, match="fractional"):
        counts_from_transitions(["a"], ["go"], "a", {}, [("a", "go", "a", 1.5)])  # type: ignore[list-item]
    with pytest.raises(ModelError, match="initial"):
        counts_from_transitions(["a"], ["go"], "b", {}, [])
    with pytest.raises(ModelError, match="duplicate"):
        counts_from_transitions(["a", "a"], ["go"], "a", {}, [])
    assert issubclass(ModelError, UserError)


def test_large_counts_are_arrays() -> None:
    n = 2000
    c = counts_from_transitions(
        [str(i) for i in range(n)], ["go"], "0", {},
        [(str(i), "go", str((i + 1) % n), i + 1) for i in range(n)],
    )  # fmt: skip
    assert c.count.dtype == np.int64 and c.row.dtype == np.int64 and c.succ.dtype == np.int32
    assert int(c.count.sum()) == n * (n + 1) // 2


def test_json_schema_agrees_on_shape() -> None:
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads(
        (Path(__file__).parent.parent / "docs" / "schemas" / "counts.schema.json").read_text()
    )
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    assert validator.is_valid(GOOD)
    assert validator.is_valid(counts_to_dict(counts_from_dict(GOOD)))
    for path, value, _ in BAD:
        checked = ("counts", "prior", "labels", "format", "extra")
        if path[0] in checked and path != [
            "labels",
            "8,8",
        ]:
            if path[:1] == ["counts"] and path[-1] in ("jump", "9,9", "7,7"):
                continue  # unknown names: a cross-reference only the loader checks
            assert not validator.is_valid(_mutate(path, value)), path


# ---------------------------------------------------------------- hostile files (QA regressions)


def test_deeply_nested_json_is_a_format_error_not_a_recursion_error(tmp_path: Path) -> None:
    p = tmp_path / "deep.json"
    for text in ("[" * 100_000 + "]" * 100_000, "[" * 100_000, '{"meta": ' + "[" * 10**5):
        p.write_text(text)
        with pytest.raises(FormatError, match=r"deep\.json: invalid JSON: nested too deeply"):
            load_counts(p)


def test_file_encoding_problems_have_a_position(tmp_path: Path) -> None:
    p = tmp_path / "latin1.json"
    p.write_bytes(json.dumps(GOOD).replace('"0,1"', '"0,\u00e91"').encode("latin-1"))
    with pytest.raises(FormatError, match=r"latin1\.json:1:\d+: not UTF-8 text \(byte 0xe9"):
        load_counts(p)
    p.write_bytes(b"\xef\xbb\xbf" + json.dumps(GOOD).encode())  # a BOM is ignored (RFC 8259)
    assert load_counts(p).states == tuple(GOOD["states"])
    with pytest.raises(FormatError, match="is a directory"):
        load_counts(tmp_path)


def test_lone_surrogates_and_huge_numbers_are_refused_in_words(tmp_path: Path) -> None:
    p = tmp_path / "c.json"
    p.write_text(json.dumps(GOOD).replace('"0,1"', '"0,1\\ud800"'))
    with pytest.raises(FormatError, match=r"\$\.states\[2\]: invalid string: a lone UTF-16"):
        load_counts(p)
    p.write_text(json.dumps(GOOD).replace('"0,1": 10', '"0,1": ' + "9" * 5000))
    with pytest.raises(FormatError, match="a number with more than 4300 digits"):
        load_counts(p)
    pair = json.dumps(GOOD).replace('"0,1"', '"0,1\\ud83d\\ude00"')  # a valid pair is text
    p.write_text(pair)
    assert "0,1\U0001f600" in load_counts(p).states


def test_npz_that_is_not_a_zip_is_named_plainly(tmp_path: Path) -> None:
    """QA regressions: a .npy renamed .npz was an internal error; junk was called 'pickled'."""
    np.save(tmp_path / "arr.npy", np.arange(3))
    (tmp_path / "arr.npy").rename(tmp_path / "arr.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    for name in ("arr.npz", "junk.npz"):
        with pytest.raises(FormatError, match=r"not a \.npz archive \(a zip file of numpy arrays"):
            load_counts(tmp_path / name)
