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
    """An array grown at its end in place, and how many of its first items are in use."""

    __slots__ = ("array", "used")

    def __init__(self, array: np.ndarray, used: int) -> None:
        self.array, self.used = array, used


# id(view handed out) -> (weak reference to that view, its buffer)
_VIEWS: dict[int, tuple[weakref.ref[np.ndarray], _Buffer]] = {}


def appended(prefix: np.ndarray, tail: np.ndarray) -> np.ndarray:
    """``np.concatenate([prefix, tail])`` (``prefix``'s dtype), read-only. When ``prefix`` is
    a view this function handed out and still the whole used part of its buffer (the
    previous product's ``s_of``, ``next_q``, keys ...: their items never change), ``tail`` is
    written past it in place and a longer view of the same buffer returned: no copy of the
    prefix. Else (another array, a second update from the same prefix, a full buffer) a new
    buffer with room to double is made. Views are never written where they reach: a buffer
    is only written past its used part."""
    n, k = int(prefix.shape[0]), int(tail.shape[0])
    entry = _VIEWS.get(id(prefix))
    buf = None
    if entry is not None and entry[0]() is prefix and prefix.ndim == 1:
        buf = entry[1]
        if buf.used != n or buf.array.shape[0] < n + k:
            buf = None
    if buf is None:
        array = np.empty(max(2 * (n + k), 64), dtype=prefix.dtype)
        array[:n] = prefix
        buf = _Buffer(array, n)
    buf.array[n : n + k] = tail
    buf.used = n + k
    view = buf.array[: n + k]
    view.flags.writeable = False
    _VIEWS[id(view)] = (weakref.ref(view, partial(_forget_view, id(view))), buf)
    return view


def _forget_view(key: int, _: object) -> None:
    """The entry of a view handed out by ``appended``, dropped with the view."""
    _VIEWS.pop(key, None)
