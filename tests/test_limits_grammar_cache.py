"""The grammar cache never runs a planted file (issue 12, class 7).

With the cache folder at mode 0777 and a planted pickle, ``ltlshield parse 'G a'`` ran the
planted code. Now the cache is JSON (no pickle at all) and is used only when the file and its
folder belong to the user and nobody else can write them; each case runs in a fresh process.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


class _Plant:
    """Unpickling this creates the file named in ``MARKER`` (what an attacker would do)."""

    def __reduce__(self) -> tuple[object, tuple[str, ...]]:
        return (os.system, (f"touch {os.environ['MARKER']}",))


def _parse(cache_home: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "XDG_CACHE_HOME": str(cache_home)}
    return subprocess.run(
        [sys.executable, "-m", "ltlshield.cli", "parse", "G a"],
        env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip


def _cache_files(cache_home: Path) -> list[Path]:
    return sorted((cache_home / "ltlshield").glob("ltl-*.json"))


def test_cache_is_json_and_private(tmp_path: Path) -> None:
    proc = _parse(tmp_path)
    assert proc.returncode == 0 and "safety" in proc.stdout
    (cache,) = _cache_files(tmp_path)
    assert (cache.stat().st_mode & 0o077) == 0 and (
        tmp_path / "ltlshield"
    ).stat().st_mode & 0o077 == 0
    head, _, body = cache.read_bytes().partition(b"\n")
    assert head == hashlib.sha256(body).hexdigest().encode() and body.startswith(b"{")
    assert _parse(tmp_path).returncode == 0  # loads it again


@pytest.mark.parametrize("folder_mode", [0o700, 0o777])
def test_planted_pickle_is_never_unpickled(tmp_path: Path, monkeypatch, folder_mode: int) -> None:
    marker = tmp_path / "pwned"
    monkeypatch.setenv("MARKER", str(marker))
    assert _parse(tmp_path).returncode == 0
    (cache,) = _cache_files(tmp_path)
    payload = pickle.dumps(_Plant())
    for body in (payload, b'{"d": []}'):  # a pickle, and JSON that is not a parser
        cache.write_bytes(hashlib.sha256(body).hexdigest().encode() + b"\n" + body)
        os.chmod(tmp_path / "ltlshield", folder_mode)
        proc = _parse(tmp_path)
        assert proc.returncode == 0 and "safety" in proc.stdout, proc.stderr
        assert not marker.exists()
    # the lark-style pickle cache planted under any old name is not even looked at
    for old in (tmp_path / "ltlshield").iterdir():
        if old.suffix == ".cache":
            raise AssertionError(old)


def test_cache_writable_by_others_is_ignored(tmp_path: Path) -> None:
    assert _parse(tmp_path).returncode == 0
    (cache,) = _cache_files(tmp_path)
    from ltlshield.logic import grammar_cache

    assert grammar_cache._read(str(cache)) is not None
    os.chmod(cache, 0o666)
    assert grammar_cache._read(str(cache)) is None
    os.chmod(cache, 0o600)
    cache.write_bytes(b"0" * 64 + b"\n" + cache.read_bytes().partition(b"\n")[2])
    assert grammar_cache._read(str(cache)) is None  # hash mismatch
    if os.getuid() == 0:  # a file owned by another user is ignored
        cache.write_bytes(b"")
        assert _parse(tmp_path).returncode == 0
        os.chown(cache, 12345, 12345)
        assert grammar_cache._read(str(cache)) is None
