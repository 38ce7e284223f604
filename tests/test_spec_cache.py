"""The spec cache (``automata/spec_cache``) gives what a translation gives, or nothing.

A spec file translated once is read back from the user cache by a later command: the parts
must equal a fresh parse and translation's, a fresh ``synth`` must then import neither Lark
nor dd and write the same shield.json, and anything odd about the cache (a planted or
tampered file, a stale stamp, a prioritized spec, a spec that fails) must leave the parser
in charge, with its own messages.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ltlshield.automata import spec_cache
from ltlshield.errors import SpecError
from ltlshield.logic.parser import load_spec
from ltlshield.shield.inputs import SpecParts, _parts_of_spec, load_spec_parts

ROOT = Path(__file__).resolve().parent.parent
SPECS = [p.read_text(encoding="utf-8") for p in sorted((ROOT / "specs").glob("*.ltl"))] + [
    "state bomb, wall\naction stay\ndefine b3 = bomb & X bomb & X X bomb\n"
    "safety walls: G !wall\nsafety bombs: G !b3 & G(bomb -> !stay)\n",
    'state "x y", q\nsafety s: G(q -> X X !"x y") & G[1..3] !q\n',  # quoted, bounded
    "state hole, ice\nsafety[1] holes: G !hole\nsafety[2] ice: G !(ice & X ice & X X ice)\n",
]


@pytest.fixture
def cache_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    home = tmp_path / "cache"
    monkeypatch.setenv("XDG_CACHE_HOME", str(home))
    return home


def _cache_files(home: Path) -> list[Path]:
    return sorted((home / "ltlshield").glob("spec-py*.json"))


def _fields(parts: SpecParts) -> tuple[object, ...]:
    """The parts but the prioritized monitor (arrays inside), of which only None is compared."""
    return (*(getattr(parts, k) for k in ("automaton", "text", "state_props", "action_props")),
            parts.monitor is None, parts.levels)  # fmt: skip


@pytest.mark.parametrize("text", SPECS)
def test_cached_parts_equal_a_fresh_translation(
    text: str, tmp_path: Path, cache_home: Path
) -> None:
    path = tmp_path / "spec.ltl"
    path.write_text(text, encoding="utf-8")
    fresh = _parts_of_spec(load_spec(path))
    first = load_spec_parts(str(path))  # translated, stored when ordinary
    assert _fields(first) == _fields(fresh)
    hit = spec_cache.lookup(path.read_bytes())
    if fresh.monitor is not None:  # prioritized lines are never cached
        assert hit is None
        return
    assert hit is not None and SpecParts(*hit) == fresh
    assert load_spec_parts(path) == fresh  # (a PathLike reads the same entry)
    assert hit[0].formula == fresh.automaton.formula and hit[0].names == fresh.automaton.names


def test_a_warm_synth_skips_lark_and_dd_and_writes_the_same_shield(
    tmp_path: Path, cache_home: Path
) -> None:
    spec, counts = ROOT / "specs" / "gridworld.ltl", ROOT / "specs" / "gridworld.counts.json"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "XDG_CACHE_HOME": str(cache_home)}
    code = (
        "import sys; from ltlshield.cli import main; rc = main(sys.argv[1:]);"
        "print(sorted({m.split('.')[0] for m in sys.modules} & {'lark', 'dd'})); sys.exit(rc)"
    )
    outs, loaded = [], []
    for k in range(2):  # cold (translates and stores), then warm (reads the entry)
        out = tmp_path / f"s{k}.json"
        proc = subprocess.run(
            [sys.executable, "-c", code, "synth", str(spec), "--mdp", str(counts), "-o",
             str(out), "-q"],
            env=env, capture_output=True, text=True, timeout=120, check=True,
        )  # fmt: skip
        loaded.append(proc.stdout.strip())
        outs.append(re.sub(rb'"timings":\{[^}]*\}', b"", out.read_bytes()))
    assert loaded == ["['dd', 'lark']", "[]"]
    assert outs[0] == outs[1]


def test_bad_or_foreign_cache_files_are_ignored(tmp_path: Path, cache_home: Path) -> None:
    path = tmp_path / "walls.ltl"
    path.write_text("state wall\nsafety walls: G !wall\n", encoding="utf-8")
    fresh = load_spec_parts(str(path))
    (cache,) = _cache_files(cache_home)
    body = cache.read_bytes().partition(b"\n")[2]
    assert spec_cache.lookup(path.read_bytes()) is not None
    os.chmod(cache, 0o666)  # writable by others
    assert spec_cache.lookup(path.read_bytes()) is None
    os.chmod(cache, 0o600)
    cache.write_bytes(b"0" * 64 + b"\n" + body)  # digest mismatch
    assert spec_cache.lookup(path.read_bytes()) is None
    entry = json.loads(body)  # a planted entry with the right digest but a bad guard
    entry["automaton"]["edges"][0][1] = "wall & ("
    planted = json.dumps(entry).encode()
    cache.write_bytes(spec_cache.sha256(planted).hexdigest().encode() + b"\n" + planted)
    assert spec_cache.lookup(path.read_bytes()) is None
    assert load_spec_parts(str(path)) == fresh  # translated again (and stored again)
    assert spec_cache.lookup(path.read_bytes()) is not None


def test_edits_stamps_and_failures_miss(
    tmp_path: Path, cache_home: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "s.ltl"
    path.write_text("state a\nsafety s: G !a\n", encoding="utf-8")
    load_spec_parts(str(path))
    assert spec_cache.lookup(path.read_bytes()) is not None
    assert spec_cache.lookup(path.read_bytes() + b"\n") is None  # other bytes
    monkeypatch.setattr(spec_cache, "stamp", lambda: b"another translator")
    assert spec_cache.lookup(path.read_bytes()) is None
    monkeypatch.undo()
    monkeypatch.setenv("XDG_CACHE_HOME", str(cache_home))
    path.write_text("state a\nsafety s: G !b\n", encoding="utf-8")  # an undeclared name
    for _ in range(2):  # the parser's message every time: failures are never stored
        with pytest.raises(SpecError, match="'b'"):
            load_spec_parts(str(path))
    assert len(_cache_files(cache_home)) == 1


def test_the_cache_keeps_its_newest_entries(
    tmp_path: Path, cache_home: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(spec_cache, "MAX_ENTRIES", 3)
    paths = []
    for k in range(5):
        paths.append(tmp_path / f"s{k}.ltl")
        paths[-1].write_text(f"state a{k}\nsafety s: G !a{k}\n", encoding="utf-8")
        load_spec_parts(str(paths[-1]))
        time.sleep(0.02)  # (file times tick coarsely: the oldest must be older)
    assert len(_cache_files(cache_home)) == 3
    kept = [spec_cache.lookup(p.read_bytes()) is not None for p in paths]
    assert kept == [False, False, True, True, True]
