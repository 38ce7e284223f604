"""shield.json written straight from the arrays (shield/document.py) is byte for byte what
orjson writes from the document as Python objects, for every shape of shield: several
automaton states, fallbacks, action propositions, prioritized levels (/2), no support. Every
test runs with the compiled record gather (ltlshield/_jsonio.c) and with the numpy writer
(the module-scoped ``writer`` fixture)."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from jsonio_cases import each_path
from test_shield_support import bomb_monitor, grid_monitor, random_mdp

from ltlshield.jsonio import compiled
from ltlshield.logic.parser import parse_spec
from ltlshield.shield.document import document_json
from ltlshield.shield.runtime import Shield, _orjson_dumps
from ltlshield.shield.synthesis import synthesize

pytest.importorskip("orjson")


@pytest.fixture(scope="module", autouse=True, params=["compiled", "numpy"])
def writer(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    """Which record writer document.py uses: ``_jsonio.gather`` or the numpy cells."""
    yield from each_path(request)


def _reference(sh: Shield, *, support: bool = True) -> bytes:
    """The old writer: the document as dicts, serialized by orjson."""
    text = _orjson_dumps(sh.table.to_dict(support=support))
    assert text is not None
    return text.encode("utf-8")


def _both(sh: Shield, *, support: bool = True) -> tuple[bytes, bytes]:
    """(new writer, old writer) on one shield; the new one first (``to_dict`` caches the
    document, and a table with a document serializes that)."""
    raw = sh.to_json_bytes(support=support)
    return raw, _reference(sh, support=support)


@pytest.mark.filterwarnings("ignore")
@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize(
    "rule",
    [
        {"mode": "almost-sure"},
        {"mode": "max-risk", "delta": 0.2, "horizon": 4},
        {"mode": "threshold", "lam": 0.8, "horizon": None},
    ],
)
def test_same_bytes_as_the_document_dicts(seed: int, rule: dict) -> None:
    rng = np.random.default_rng(seed)
    mdp = random_mdp(rng, n_states=int(rng.integers(3, 25)), max_succ=int(rng.integers(1, 5)))
    monitor = bomb_monitor() if seed % 2 else grid_monitor()
    sh = synthesize(monitor, mdp, **rule)
    assert sh.to_json() == sh.to_json_bytes().decode("utf-8")
    raw, ref = _both(sh, support=False)
    assert raw == ref
    sh = synthesize(monitor, mdp, **rule)
    raw, ref = _both(sh)
    assert raw == ref
    assert Shield.from_dict(json.loads(raw)).product_states() == sh.product_states()


def test_action_props_and_one_action(tmp_path) -> None:
    spec = tmp_path / "s.ltl"
    spec.write_text("state bomb\naction left\nsafety s: G !(bomb & left)\n")
    mdp = random_mdp(np.random.default_rng(3), actions=("left",))
    props = {"left": frozenset({"left", "moving"})}
    raw, ref = _both(synthesize(str(spec), mdp, mode="max-risk", delta=0.5, action_props=props))
    assert b'"action_props"' in raw and raw == ref


@pytest.mark.parametrize("slice_size", [1 << 16, 2])
def test_prioritized_levels_format_2(slice_size: int, monkeypatch) -> None:
    import ltlshield.shield.document as document

    monkeypatch.setattr(document, "NUMBERS_PER_SLICE", slice_size)
    text = (
        "state bomb\naction a, b, c\n"
        "safety[1] never: G !(bomb & X bomb & X X bomb)\nsafety[2] rare: G !(bomb & X bomb)\n"
    )
    mdp = random_mdp(np.random.default_rng(5), n_states=15)
    raw, ref = _both(synthesize(parse_spec(text), mdp, mode="max-risk", delta=0.3))
    assert b'"format":"ltlshield.shield/2"' in raw and b'"level_values"' in raw
    assert raw == ref
    raw, ref = _both(synthesize(parse_spec(text), mdp, mode="max-risk", delta=0.3), support=False)
    assert raw == ref


def test_saved_file_loads_to_the_same_shield(tmp_path) -> None:
    mdp = random_mdp(np.random.default_rng(7), n_states=30)
    sh = synthesize(grid_monitor(), mdp, mode="max-risk", delta=0.1)
    sh.save(tmp_path / "a.json")
    (tmp_path / "b.json").write_text(json.dumps(sh.to_dict(), ensure_ascii=False) + "\n")
    a, b = Shield.load(tmp_path / "a.json"), Shield.load(tmp_path / "b.json")
    assert a.to_dict() == b.to_dict()
    for s, q in a.product_states():
        assert a.allowed_in(s, q) == b.allowed_in(s, q)
        assert a.values_in(s, q) == b.values_in(s, q)


def test_non_finite_values_are_refused(tmp_path) -> None:  # type: ignore[no-untyped-def]
    mdp = random_mdp(np.random.default_rng(2), n_states=8)
    sh = synthesize(bomb_monitor(), mdp, mode="max-risk", delta=0.2)
    parts = sh.table._text_builder.args[0]  # type: ignore[union-attr]
    parts.table.values[0, 0] = math.nan
    with pytest.raises(ValueError, match="not JSON compliant"):
        document_json(parts, {})
    # save streams the pieces into a temp file: the error leaves no file, no temp file
    with pytest.raises(ValueError, match="not JSON compliant"):
        sh.table.save(tmp_path / "shield.json")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.filterwarnings("ignore")
def test_long_state_names_and_small_chunks_give_the_same_bytes(monkeypatch) -> None:
    """Names wider than NAME_CELL (all of them, or a few among short ones, or just at the
    edge) have their rest put back after the record's head; records assembled a few at a
    time (CHUNK_BYTES) give the same bytes as in one go."""
    import ltlshield.shield.document as document

    rng = np.random.default_rng(9)
    mdp = random_mdp(rng, n_states=14)
    long = {s: s + "-" + "x" * 80 + '\u00e9"' for s in mdp.states}
    renamed = dataclasses.replace(mdp, states=tuple(long[s] for s in mdp.states))
    edge = document.NAME_CELL - 2  # the JSON text adds two quotes
    mixed = tuple(
        s + "y" * (5000 if i == 3 else edge - len(s) + i % 3) if i % 4 == 3 else s
        for i, s in enumerate(mdp.states)
    )
    for model in (mdp, renamed, dataclasses.replace(mdp, states=mixed)):
        raw, ref = _both(synthesize(bomb_monitor(), model, mode="max-risk", delta=0.2))
        assert raw == ref
        monkeypatch.setattr(document, "CHUNK_BYTES", 100)
        monkeypatch.setattr(document, "NUMBERS_PER_SLICE", 3)
        raw, ref = _both(synthesize(bomb_monitor(), model, mode="max-risk", delta=0.2))
        assert raw == ref
        monkeypatch.setattr(document, "TAIL_SHARE", 1)  # every name beyond NAME_CELL: a tail
        raw, ref = _both(synthesize(bomb_monitor(), model, mode="max-risk", delta=0.2))
        assert raw == ref
        monkeypatch.undo()


@pytest.mark.parametrize(
    "names",
    [(), ("a",), ("0,0", "1,0"), ('x"y', "z"), ("é", "\\", "a,b", '","'), ("\u2028", "t\tb")],
)
def test_name_texts_are_orjsons_per_name(names: tuple[str, ...]) -> None:
    """One dump of all names cut at its separators, or one per name when any is escaped."""
    orjson = pytest.importorskip("orjson")
    from ltlshield.shield.document import _name_texts

    assert _name_texts(names, orjson.dumps) == [orjson.dumps(n) for n in names]


def test_gather_checks_every_index(writer: str) -> None:
    native = compiled()
    if writer == "numpy" or native is None:
        pytest.skip("the compiled gather")
    blob = b"abcdef"
    voc = (blob, np.array([0, 2, 5], np.int64), np.array([2, 5, 6], np.int64))
    codes = np.array([2, 0, 1], np.int64)
    assert native.gather((voc,), ((0, codes, 1, 0), (0, None, 0, 1)), 0, 3) == b"fcdeabcdecdecde"
    assert native.gather((voc,), ((0, codes, 1, 0),), 1, 1) == b""
    for columns, start, stop in [
        (((0, codes, 1, 1),), 0, 3),  # code 3
        (((0, codes, -1, 0),), 0, 3),  # code -2
        (((0, codes, 1 << 62, 1 << 62),), 0, 3),  # overflow
        (((1, codes, 1, 0),), 0, 3),  # no vocabulary 1
        (((0, codes, 1, 0),), 0, 4),  # past the codes
        (((0, codes, 1, 0),), 2, 1),
        (((0, codes, 1, 0),), -1, 1),
    ]:
        with pytest.raises(ValueError):
            native.gather((voc,), columns, start, stop)
    spans = [
        (np.array([4]), np.array([9])),
        (np.array([3]), np.array([2])),
        (np.array([-1]), np.array([1])),
    ]
    for begin, end in spans:
        with pytest.raises(ValueError):
            native.gather(((blob, begin, end),), ((0, None, 0, 0),), 0, 1)
    with pytest.raises(ValueError):
        native.gather(((blob, np.array([0, 1]), np.array([1])),), ((0, None, 0, 0),), 0, 1)
    with pytest.raises(TypeError):
        native.gather(((blob, np.array([0.0]), np.array([1])),), ((0, None, 0, 0),), 0, 1)
    with pytest.raises(TypeError):
        native.gather([voc], ((0, None, 0, 0),), 0, 1)
    with pytest.raises(TypeError):
        native.gather(((bytearray(blob), voc[1], voc[2]),), ((0, None, 0, 0),), 0, 1)


def test_support_json_checks_every_index(writer: str) -> None:
    native = compiled()
    if writer == "numpy" or native is None:
        pytest.skip("the compiled support writer")
    names = (b'"s""t"', np.array([0, 3]), np.array([3, 6]))
    acts = (b'"a""b"', np.array([0, 3]), np.array([3, 6]))
    row_ptr = np.array([0, 2, 2, 3, 3], np.int64)  # s: a -> [s, t]; t: a -> [t]
    succ = np.array([0, 1, 1], np.int32)
    states = np.array([0, 1], np.int64)
    got = native.support_json(row_ptr, succ, states, 2, names, acts, 0, 2)
    assert got == b'"s":{"a":["s","t"]},"t":{"a":["t"]}'
    assert native.support_json(row_ptr, succ, states, 2, names, acts, 1, 2) == b',"t":{"a":["t"]}'
    bad = [
        (row_ptr, succ, np.array([2, 0]), 2),  # no state 2
        (row_ptr, succ, np.array([-1, 0]), 2),
        (row_ptr, succ, states, 3),  # rows past row_ptr
        (np.array([0, 2, 1, 3, 3]), succ, states, 2),  # a row pointer going back
        (np.array([0, 2, 2, 9, 9]), succ, states, 2),  # past succ
        (row_ptr, np.array([0, 5, 1], np.int32), states, 2),  # no name 5
        (row_ptr, succ, states, 0),
    ]
    for ptr, sc, st, n_a in bad:
        with pytest.raises(ValueError):
            native.support_json(ptr, sc, st, n_a, names, acts, 0, 2)
    with pytest.raises(ValueError):
        native.support_json(row_ptr, succ, states, 2, names, acts, 0, 3)  # past states
    with pytest.raises(ValueError):
        native.support_json(
            row_ptr, succ, states, 2, (b"x", np.array([0]), np.array([9])), acts, 0, 2
        )
    with pytest.raises(TypeError):
        native.support_json(row_ptr.astype(float), succ, states, 2, names, acts, 0, 2)
