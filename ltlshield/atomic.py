"""Atomic file output: write to a temporary file in the target folder, then rename over it.

Readers never see a half-written file, and a failure leaves the old file (or none) in place.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from ltlshield.errors import UserError


def _default_mode() -> int:
    """The permission bits a plain ``open(path, "w")`` would give (0o666 minus the umask)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


class OutputError(UserError):
    """An output file cannot be written: one line naming it. A bad path (missing folder, a
    directory, no permission) is bad usage (exit status 2); any other failure, such as a full
    disk, is a runtime failure (exit status 1)."""

    def __init__(self, path: str | os.PathLike[str], err: OSError) -> None:
        super().__init__(f"{os.fspath(path)}: cannot write: {err.strerror or err}")
        bad_path = (FileNotFoundError, NotADirectoryError, IsADirectoryError, PermissionError)
        self.exit_code = 2 if isinstance(err, bad_path) else 1


def check_writable(path: str | os.PathLike[str]) -> None:
    """Refuse, before any work, an output path whose folder is missing or that is a folder."""
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise OutputError(target, IsADirectoryError(21, "is a directory"))
    if not folder.is_dir():
        raise OutputError(target, FileNotFoundError(2, f"no such folder {str(folder)!r}"))


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically; an ``OSError`` becomes a one-line ``OutputError``."""
    try:
        _write_bytes_atomic(path, data)
    except OSError as err:
        raise OutputError(path, err) from None


def _write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> None:
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    try:
        os.chmod(tmp, _default_mode())
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))
