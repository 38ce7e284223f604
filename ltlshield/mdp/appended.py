"""Arrays grown at their end in place: ``appended(prefix, tail)`` is ``np.concatenate([prefix,
tail])`` without a copy of ``prefix`` when ``prefix`` is the whole used part of a buffer this
module handed out.

An incremental re-synthesis appends to many arrays whose old items never change: the product's
``s_of``/``q_of``/``next_q`` and sorted keys (product_update.py), and, when a growth touched
no old row (an online shield's new layout: ~70 % of MiniGrid's new-state re-syntheses), the
MDP's and the product's row pointers, entries and known flags (mdp/splice.py). Copying them
whole each time wrote ~1 MB of fresh memory per re-synthesis at 7 400 product states. Views
handed out are read-only and never written where they reach: a buffer is only written past
its used part, and a second append from the same (older) prefix copies.
"""

from __future__ import annotations

import weakref
from functools import partial

import numpy as np

__all__ = ["appended", "buffer_with_room", "growable", "used_part"]


class _Buffer:
    """How many first items of a buffer are in use, and where its data starts."""

    __slots__ = ("start", "used")

    def __init__(self, start: int, used: int) -> None:
        self.start, self.used = start, used


# id(buffer) -> (weak reference to the buffer, its _Buffer): a view handed out (or any slice
# of one) has the buffer as its ``base``, so no record per view is needed
_BUFFERS: dict[int, tuple[weakref.ref[np.ndarray], _Buffer]] = {}


def _own_buffer(prefix: np.ndarray, k: int) -> tuple[np.ndarray, _Buffer] | None:
    """The buffer ``prefix`` is the whole used part of, if it has room for ``k`` more."""
    base = prefix.base
    if base is None or prefix.ndim != 1:
        return None
    entry = _BUFFERS.get(id(base))
    if entry is None or entry[0]() is not base:
        return None
    buf = entry[1]
    if (
        buf.used == prefix.shape[0]
        and base.shape[0] >= prefix.shape[0] + k
        and prefix.strides[0] == prefix.itemsize
        and prefix.__array_interface__["data"][0] == buf.start
    ):
        return base, buf
    return None


def growable(prefix: np.ndarray, k: int) -> bool:
    """Whether ``appended(prefix, tail)`` with ``k`` items writes in place (no copy of
    ``prefix``): callers that would otherwise build the result another way (a compiled
    splice into a buffer of the exact size) ask first, since a first append copies into a
    buffer twice as large."""
    return _own_buffer(prefix, k) is not None


def appended(prefix: np.ndarray, tail: np.ndarray) -> np.ndarray:
    """``np.concatenate([prefix, tail])`` (``prefix``'s dtype), read-only. When ``prefix`` is
    the whole used part of a buffer this function made (the view it handed out last: the
    previous product's ``s_of``, ``next_q``, keys ...: their items never change), ``tail`` is
    written past it in place and a longer view of the same buffer returned: no copy of the
    prefix. Else (another array, a second append from an older view, a full buffer) a new
    buffer with room to double is made. Views are never written where they reach: a buffer
    is only written past its used part."""
    n, k = int(prefix.shape[0]), int(tail.shape[0])
    own = _own_buffer(prefix, k)
    if own is None:
        array = np.empty(max(2 * (n + k), 64), dtype=prefix.dtype)
        array[:n] = prefix
        buf = _Buffer(array.__array_interface__["data"][0], n)
        _BUFFERS[id(array)] = (weakref.ref(array, partial(_forget_buffer, id(array))), buf)
    else:
        array, buf = own
    array[n : n + k] = tail
    buf.used = n + k
    view = array[: n + k]
    view.flags.writeable = False
    return view


ROOM = 8  # buffer_with_room leaves n // ROOM + 64 items past the n used ones


def buffer_with_room(n: int, dtype: np.dtype | type) -> np.ndarray:
    """A writable buffer of ``n`` items plus room past them, known to ``appended``: a writer
    fills ``buffer[:n]`` and hands out ``used_part(buffer, n)``, which later appends then grow
    in place (the compiled splice's results: mdp/splice.py). Only its used part is ever
    handed out."""
    array = np.empty(n + n // ROOM + 64, dtype=dtype)
    buf = _Buffer(array.__array_interface__["data"][0], n)
    _BUFFERS[id(array)] = (weakref.ref(array, partial(_forget_buffer, id(array))), buf)
    return array


def used_part(buffer: np.ndarray, n: int) -> np.ndarray:
    """The read-only view of the first ``n`` items of a ``buffer_with_room`` buffer, its
    used part from now on."""
    entry = _BUFFERS.get(id(buffer))
    if entry is None or entry[0]() is not buffer:
        raise ValueError("used_part: not a buffer made by buffer_with_room")
    entry[1].used = n
    view = buffer[:n]
    view.flags.writeable = False
    return view


def _forget_buffer(key: int, _: object) -> None:
    """The entry of a buffer ``appended`` made, dropped with the buffer (and its views)."""
    _BUFFERS.pop(key, None)
