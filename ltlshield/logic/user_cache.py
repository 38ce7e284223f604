"""The per-user cache folder and its digest-checked files (Lark's tables, translated specs).

A file is used only if it is a regular file owned by the current user, in a folder owned by
the user, neither writable by group or others, and its first line (the SHA-256 of the rest)
matches; anything else reads as missing. Writes are atomic (0600 temp file, then rename) and
their failures are ignored: a cache never makes a command fail. Standard library only, so
reading a cached entry imports neither Lark nor dd.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile

try:  # the built-in module: importing hashlib loads OpenSSL (~8 ms of a fresh command)
    from _sha256 import sha256
except ImportError:  # (another Python)
    from hashlib import sha256

MAX_BYTES = 16 * 2**20  # a larger file is not ours


def cache_folder() -> str | None:
    """The per-user cache folder, created 0700; None when it exists but is not safe."""
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    folder = os.path.join(base, "ltlshield")
    try:
        os.makedirs(folder, mode=0o700, exist_ok=True)
        st = os.stat(folder, follow_symlinks=False)
    except OSError:
        return None
    if not stat.S_ISDIR(st.st_mode) or not private(st):
        return None
    return folder


def private(st: os.stat_result) -> bool:
    """Owned by the current user and not writable by group or others."""
    return st.st_uid == os.getuid() and not st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)


def read_checked(path: str) -> bytes | None:
    """The body of a cache file whose first line is its SHA-256, or None (missing, not
    ours, writable by others, too large, digest mismatch)."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0))
    except OSError:
        return None
    with os.fdopen(fd, "rb") as handle:
        st = os.fstat(handle.fileno())
        if not stat.S_ISREG(st.st_mode) or not private(st) or st.st_size > MAX_BYTES:
            return None
        raw = handle.read()
    head, _, body = raw.partition(b"\n")
    if sha256(body).hexdigest().encode("ascii") != head:
        return None
    return body


def write_checked(path: str, body: bytes) -> None:
    """Store ``body`` under its SHA-256 line atomically; failures are ignored."""
    digest = sha256(body).hexdigest().encode("ascii")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".ltl-", suffix=".tmp", dir=os.path.dirname(path))
    except OSError:
        return
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(digest + b"\n" + body)
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
