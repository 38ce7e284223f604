"""Atomic file output: write to a temporary file in the target folder, then rename over it.

Readers never see a half-written file, and a failure leaves the old file (or none) in place.
The temporary file is removed on any exception, and on SIGTERM/SIGHUP during the write too
(their default action is turned into ``SystemExit`` for that moment only).
``check_outputs`` refuses, before any work, output names that cannot be written (empty, too
long, a folder, missing folder) and outputs that are one of the inputs (same file by inode),
so no command destroys what it reads.
``path_component`` checks a name from user data (a map's ``name:``) before it becomes part of
a path.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import signal
import threading
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path
from types import FrameType
from typing import Any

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
        name_errors = (errno.ENAMETOOLONG, errno.ELOOP)  # the name given, not the machine
        self.exit_code = 2 if isinstance(err, bad_path) or err.errno in name_errors else 1

    @classmethod
    def plain(cls, message: str) -> OutputError:
        """An output error with a ready message (always bad usage: exit status 2)."""
        out = cls.__new__(cls)
        UserError.__init__(out, message)
        out.exit_code = 2
        return out


def check_writable(path: str | os.PathLike[str]) -> None:
    """Refuse, before any work, an output path that cannot be written (see ``check_outputs``)."""
    target = Path(path)
    raw = os.fspath(path)
    if not raw:
        raise OutputError(raw, FileNotFoundError(2, "empty file name"))
    folder = target.parent if str(target.parent) else Path(".")
    name_max, path_max = _limits(folder)
    if len(os.fsencode(target.name)) > name_max:
        raise OutputError(
            target, FileNotFoundError(errno.ENAMETOOLONG, f"file name longer than {name_max} bytes")
        )
    if len(os.fsencode(raw)) >= path_max:
        raise OutputError(
            target, FileNotFoundError(errno.ENAMETOOLONG, f"path longer than {path_max} bytes")
        )
    try:
        is_dir, folder_ok = target.is_dir(), folder.is_dir()
    except OSError as err:  # e.g. a folder component longer than NAME_MAX
        raise OutputError(target, err) from None
    if is_dir:
        raise OutputError(target, IsADirectoryError(21, "is a directory"))
    if not folder_ok:
        raise OutputError(target, FileNotFoundError(2, f"no such folder {str(folder)!r}"))


def _limits(folder: Path) -> tuple[int, int]:
    """NAME_MAX and PATH_MAX of the file system holding ``folder`` (255 and 4096 by default)."""
    try:
        return os.pathconf(folder, "PC_NAME_MAX"), os.pathconf(folder, "PC_PATH_MAX")
    except (OSError, ValueError, AttributeError):
        return 255, 4096


def _same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def check_outputs(
    outputs: Mapping[str, str | os.PathLike[str] | None],
    inputs: Iterable[str | os.PathLike[str] | None] = (),
) -> None:
    """Refuse, before any work, outputs that cannot be written or would overwrite an input.

    ``outputs`` maps an option name (``"-o"``, ``"--dot"``) to its path (None: not given);
    ``inputs`` are the files the command reads. Two outputs naming the same file, or an output
    that is an input (same inode: also through links), are usage errors (exit 2).
    """
    given = [(opt, p) for opt, p in outputs.items() if p is not None]
    for opt, path in given:
        try:
            check_writable(path)
        except OutputError as err:
            raise OutputError.plain(f"{opt} {err}") from None
        for inp in inputs:
            if inp is not None and (_same_file(path, inp) or os.fspath(path) == os.fspath(inp)):
                raise OutputError.plain(
                    f"{opt} {os.fspath(path)}: is an input of this command; refusing to "
                    "overwrite it (write to another file)"
                )
    for i, (opt, path) in enumerate(given):
        for opt2, path2 in given[i + 1 :]:
            if os.path.abspath(path) == os.path.abspath(path2) or _same_file(path, path2):
                raise OutputError.plain(
                    f"{opt} and {opt2} must name different files (both are {os.fspath(path)})"
                )


_COMPONENT = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+-]{0,99}")


def path_component(name: str, what: str) -> str:
    """``name`` if it is safe as one file-name component, else a ``UserError`` naming ``what``.

    Safe: 1-100 characters of letters, digits, ``. _ + -``, not starting with a dot or dash
    (so never ``..``, a hidden file, an option, an absolute path or a subfolder).
    """
    if not _COMPONENT.fullmatch(name):
        raise UserError(
            f"{what}: {name!r} cannot be used in a file name (expected 1-100 letters, digits, "
            "'.', '_', '+' or '-', starting with a letter or digit)"
        )
    return name


def _raise_exit(signum: int, frame: FrameType | None) -> None:
    raise SystemExit(128 + signum)


@contextlib.contextmanager
def _exit_on_signals() -> Iterator[None]:
    """While a temp file exists, SIGTERM/SIGHUP exit through Python so ``except`` removes it.

    Installed only around the write (a computation stays killable at once, even inside C
    code), only in the main thread and only where the default action would kill the process
    (an application's own handlers are left alone).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old: dict[signal.Signals, Any] = {}
    for sig in (signal.SIGTERM, signal.SIGHUP):
        with contextlib.suppress(ValueError, OSError):
            if signal.getsignal(sig) is signal.SIG_DFL:
                old[sig] = signal.signal(sig, _raise_exit)
    try:
        yield
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes | Iterable[bytes]) -> None:
    """Write ``data`` (bytes, or consecutive pieces of it, possibly made as they are
    written) to ``path`` atomically; an ``OSError`` becomes a one-line ``OutputError``. If
    making a piece raises, the temp file is removed and the error goes on: nothing is
    written."""
    try:
        _write_bytes_atomic(path, data)
    except OSError as err:
        raise OutputError(path, err) from None


def _temp_prefix(name: str) -> str:
    """``.<name>.`` shortened so the temp name (prefix + 8 random + ``.tmp``) fits NAME_MAX 255."""
    room = 255 - len(".") - len(".") - 8 - len(".tmp")
    raw = os.fsencode(name)
    if len(raw) > room:  # surrogateescape: a cut multi-byte character round-trips as bytes
        name = os.fsdecode(raw[:room])
    return f".{name}."


def _write_bytes_atomic(path: str | os.PathLike[str], data: bytes | Iterable[bytes]) -> None:
    import tempfile  # here: commands import this module before their work (check_outputs)

    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    with _exit_on_signals():
        fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(target.name), suffix=".tmp", dir=folder)
        try:
            os.chmod(tmp, _default_mode())
            with os.fdopen(fd, "wb") as handle:
                if isinstance(data, bytes):
                    handle.write(data)
                else:
                    handle.writelines(data)
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp, target)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise


def write_text_atomic(path: str | os.PathLike[str], text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))
