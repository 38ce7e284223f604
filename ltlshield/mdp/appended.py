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

__all__ = ["appended"]


class _Buffer:
    """How many first items of a buffer are in use, and where its data starts."""

    __slots__ = ("start", "used")

    def __init__(self, start: int, used: int) -> None:
        self.start, self.used = start, used


# id(buffer) -> (weak reference to the buffer, its _Buffer): a view handed out (or any slice
# of one) has the buffer as its ``base``, so no record per view is needed
_BUFFERS: dict[int, tuple[weakref.ref[np.ndarray], _Buffer]] = {}


def appended(prefix: np.ndarray, tail: np.ndarray) -> np.ndarray:
    """``np.concatenate([prefix, tail])`` (``prefix``'s dtype), read-only. When ``prefix`` is
    the whole used part of a buffer this function made (the view it handed out last: the
    previous product's ``s_of``, ``next_q``, keys ...: their items never change), ``tail`` is
    written past it in place and a longer view of the same buffer returned: no copy of the
    prefix. Else (another array, a second append from an older view, a full buffer) a new
    buffer with room to double is made. Views are never written where they reach: a buffer
    is only written past its used part."""
    n, k = int(prefix.shape[0]), int(tail.shape[0])
    base = prefix.base
    array = None
    if base is not None and prefix.ndim == 1:
        entry = _BUFFERS.get(id(base))
        if entry is not None and entry[0]() is base:
            buf = entry[1]
            if (
                buf.used == n
                and base.shape[0] >= n + k
                and prefix.strides[0] == prefix.itemsize
                and prefix.__array_interface__["data"][0] == buf.start
            ):
                array = base
    if array is None:
        array = np.empty(max(2 * (n + k), 64), dtype=prefix.dtype)
        array[:n] = prefix
        buf = _Buffer(array.__array_interface__["data"][0], n)
        _BUFFERS[id(array)] = (weakref.ref(array, partial(_forget_buffer, id(array))), buf)
    array[n : n + k] = tail
    buf.used = n + k
    view = array[: n + k]
    view.flags.writeable = False
    return view


def _forget_buffer(key: int, _: object) -> None:
    """The entry of a buffer ``appended`` made, dropped with the buffer (and its views)."""
    _BUFFERS.pop(key, None)
