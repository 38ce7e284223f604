"""Every file reader on random mutations of valid files (issue 12, "done when").

Each reader must either accept the mutated file or raise a ``UserError`` (the CLI's exit 2
with one line; a ``FormatError`` for files) — never another exception — within a bounded time
and without large memory growth. The default run is a few seconds; ``-m slow`` runs more.
"""

from __future__ import annotations

import io
import resource
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ltlshield.errors import UserError

ROOT = Path(__file__).resolve().parent.parent
SPECS = ROOT / "specs"

# One mutation: (kind, relative position, payload); applied in order.
_OPS = st.lists(
    st.tuples(
        st.sampled_from(["flip", "insert", "delete", "truncate", "duplicate", "digits"]),
        st.floats(0, 1, allow_nan=False),
        st.binary(min_size=1, max_size=8),
    ),
    min_size=1,
    max_size=4,
)


def mutate(data: bytes, ops: list[tuple[str, float, bytes]]) -> bytes:
    for kind, where, payload in ops:
        i = int(where * len(data))
        if kind == "flip" and data:
            i = min(i, len(data) - 1)
            data = data[:i] + bytes([data[i] ^ (payload[0] | 1)]) + data[i + 1 :]
        elif kind == "insert":
            data = data[:i] + payload + data[i:]
        elif kind == "delete":
            data = data[:i] + data[i + len(payload) :]
        elif kind == "truncate":
            data = data[:i]
        elif kind == "duplicate":
            data = data[:i] + data[i : i + 64 * len(payload)] * 2 + data[i + 64 * len(payload) :]
        elif kind == "digits":  # a number made huge: the classic declared-size attack
            data = data[:i] + b"9" * (len(payload) * 3) + data[i:]
    return data


def _shield_bytes() -> bytes:
    from ltlshield.shield.synthesis import synthesize

    return synthesize(SPECS / "gridworld.ltl", SPECS / "gridworld.counts.json").to_json().encode()


def _npz_bytes() -> bytes:
    from ltlshield.mdp.counts import load_counts
    from ltlshield.mdp.counts_npz import npz_bytes

    return npz_bytes(load_counts(SPECS / "gridworld.counts.json"))


_HOA = (
    'HOA: v1\nname: "G(a -> X !a)"\nStates: 2\nStart: 0\nAP: 2 "a" "b"\nacc-name: all\n'
    "Acceptance: 0 t\n--BODY--\nState: 0\n[!0] 0\n[0 & 1] 1\nState: 1\n[!0] 0\n"
    "State: 2\n0 1 0 1\n--END--\n"
).replace("States: 2", "States: 3")


def _read_counts(path: Path) -> object:
    from ltlshield.mdp.counts import load_counts

    return load_counts(path)


def _read_shield(path: Path) -> object:
    from ltlshield.shield.runtime import Shield

    return Shield.load(path)


def _read_map(path: Path) -> object:
    from ltlshield.envs.gridmap import load_map

    return load_map(path)


def _read_hoa(path: Path) -> object:
    from ltlshield.automata.hoa import read_hoa

    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError:
        return None  # the library reader takes text; decoding is the caller's
    return read_hoa(text, str(path))


def _read_spec(path: Path) -> object:
    from ltlshield.automata.translate import translate_spec
    from ltlshield.logic.parser import load_spec

    return translate_spec(load_spec(path), max_states=2000)


READERS: dict[str, tuple[str, Callable[[], bytes], Callable[[Path], object]]] = {
    "counts.json": (".json", lambda: (SPECS / "gridworld.counts.json").read_bytes(), _read_counts),
    "counts.npz": (".npz", _npz_bytes, _read_counts),
    "shield.json": (".json", _shield_bytes, _read_shield),
    "map": (".map", lambda: (SPECS / "gridworld-fig2.map").read_bytes(), _read_map),
    "hoa": (".hoa", lambda: _HOA.encode(), _read_hoa),
    "spec": (".ltl", lambda: (SPECS / "gridworld.ltl").read_bytes(), _read_spec),
}
_BASE: dict[str, bytes] = {}


def _check(kind: str, ops: list[tuple[str, float, bytes]], tmp: Path) -> None:
    suffix, make, read = READERS[kind]
    if kind not in _BASE:
        _BASE[kind] = make()
    path = tmp / f"f{suffix}"
    path.write_bytes(mutate(_BASE[kind], ops))
    start = time.perf_counter()
    try:
        read(path)
    except UserError as err:
        assert "\n" not in str(err).split("\n  ")[0] or kind == "spec", str(err)
    assert time.perf_counter() - start < 10.0, (kind, ops)


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


@pytest.mark.parametrize("kind", sorted(READERS))
def test_readers_survive_mutations(kind: str, tmp_path: Path) -> None:
    before = _rss_mb()

    @settings(
        max_examples=100, deadline=None, database=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    )  # fmt: skip
    @given(_OPS)
    def run(ops: list[tuple[str, float, bytes]]) -> None:
        _check(kind, ops, tmp_path)

    run()
    assert _rss_mb() - before < 500


@pytest.mark.slow
@pytest.mark.parametrize("kind", sorted(READERS))
def test_readers_survive_many_mutations(kind: str, tmp_path: Path) -> None:
    @settings(
        max_examples=600, deadline=None, database=None,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    )  # fmt: skip
    @given(_OPS)
    def run(ops: list[tuple[str, float, bytes]]) -> None:
        _check(kind, ops, tmp_path)

    run()


def test_mutate_is_deterministic() -> None:
    assert mutate(b"abc", [("truncate", 0.5, b"x")]) == b"a"
    assert mutate(b"abc", [("insert", 0.0, b"xy")]) == b"xyabc"
    assert io.BytesIO(mutate(b"", [("flip", 0.3, b"\x01")])).read() == b""


def test_corrupt_deflate_stream_is_a_format_error(tmp_path: Path) -> None:
    """Found by the fuzz test: a flipped byte in a member gave ``zlib.error`` (exit 1)."""
    from ltlshield.errors import FormatError

    path = tmp_path / "c.npz"
    path.write_bytes(mutate(_npz_bytes(), [("flip", 0.125, b"\x00")]))
    with pytest.raises(FormatError):
        _read_counts(path)


def test_member_marked_encrypted_is_a_format_error(tmp_path: Path) -> None:
    """Found by the fuzz test: a flipped byte that sets a member's "encrypted" flag gave
    zipfile's ``RuntimeError`` (password required) instead of a one-line error."""
    from ltlshield.errors import FormatError

    path = tmp_path / "c.npz"
    path.write_bytes(mutate(_npz_bytes(), [("flip", 0.8330946739530851, b"\x00")]))
    with pytest.raises(FormatError, match="is encrypted"):
        _read_counts(path)
