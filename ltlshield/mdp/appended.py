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

Other writers may hand their buffers over (``locked_buffer``, ``unlock``): an absorbed skip
(shield/absorb.py) rewrites the arrays of the state it installed in place while its work is
held, so its buffers are known here but locked (not grown) until the held work is consumed;
then the next new-state re-synthesis appends to the absorbed state's CSR arrays instead of
copying them.
"""

from __future__ import annotations

import weakref
from functools import partial
from typing import Any

import numpy as np

from ltlshield.extensions import KERNELS_OFF, load

__all__ = ["appended", "buffer_with_room", "growable", "locked_buffer", "unlock", "used_part"]


class _Buffer:
    """How many first items of a buffer are in use, where its data starts, and whether its
    writer may still rewrite it in place (``locked``: not grown here until ``unlock``)."""

    __slots__ = ("locked", "start", "used")

    def __init__(self, start: int, used: int, locked: bool = False) -> None:
        self.start, self.used, self.locked = start, used, locked


_KERNEL: list[Any] = []  # [the compiled _growth module or None], loaded on first use;
# used only while extensions.KERNELS_OFF is False (not within solve.native.disabled())


def _start(array: np.ndarray) -> int:
    """Where ``array``'s first item lies (``__array_interface__["data"][0]``), by
    ``_growth.data_start`` when it is built: the interface dict costs 6-15 us a call in a
    training run's triggers, and every append, lock and unlock here reads one or two. Off
    (the interface dict) like every kernel: ``LTLSHIELD_NO_KERNELS=1`` or within
    ``solve.native.disabled()``."""
    if not _KERNEL:
        _KERNEL.append(load("_growth"))
    kernel = _KERNEL[0]
    if kernel is not None and not KERNELS_OFF[0]:
        try:
            return int(kernel.data_start(array))
        except (TypeError, ValueError, BufferError):
            pass
    return int(array.__array_interface__["data"][0])


# id(buffer) -> (weak reference to the buffer, its _Buffer): a view handed out (or any slice
# of one) has the buffer as its ``base``, so no record per view is needed
_BUFFERS: dict[int, tuple[weakref.ref[np.ndarray], _Buffer]] = {}


def _known(array: np.ndarray, used: int, locked: bool = False) -> _Buffer:
    """Record the new buffer ``array`` (``used`` items in use) in ``_BUFFERS``, forgotten
    when it dies: its _Buffer."""
    buf = _Buffer(_start(array), used, locked)
    _BUFFERS[id(array)] = (weakref.ref(array, partial(_forget_buffer, id(array))), buf)
    return buf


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
        not buf.locked
        and buf.used == prefix.shape[0]
        and base.shape[0] >= prefix.shape[0] + k
        and prefix.strides[0] == prefix.itemsize
        and _start(prefix) == buf.start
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
        buf = _known(array, n)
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
    _known(array, n)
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


def locked_buffer(capacity: int, dtype: np.dtype | type) -> np.ndarray:
    """A writable buffer of ``capacity`` items known here but locked: its writer fills and
    rewrites its first items in place and hands out views of them (the first ``k`` items:
    ``buffer[:k]``, nothing past them) until it will not write it again, and then calls
    ``unlock`` with the view in use; from then on ``appended`` grows that view in place."""
    array = np.empty(capacity, dtype=dtype)
    _known(array, 0, locked=True)
    return array


def unlock(view: np.ndarray) -> bool:
    """Hand the ``locked_buffer`` ``view`` lies in to ``appended``, with ``view`` (its first
    items, contiguous) its used part: the writer will not write it any more (``view`` is made
    read-only). False (nothing changed) when ``view`` is not such a view of a locked buffer."""
    base = view.base
    if base is None or view.ndim != 1 or view.strides[0] != view.itemsize:
        return False
    entry = _BUFFERS.get(id(base))
    if entry is None or entry[0]() is not base or not entry[1].locked:
        return False
    buf = entry[1]
    if _start(view) != buf.start or view.dtype != base.dtype:
        return False
    buf.used, buf.locked = int(view.shape[0]), False
    view.flags.writeable = False
    return True


def _forget_buffer(key: int, _: object) -> None:
    """The entry of a buffer ``appended`` made, dropped with the buffer (and its views)."""
    _BUFFERS.pop(key, None)
