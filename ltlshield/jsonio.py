"""The optional compiled JSON byte kernels (``ltlshield._jsonio``, C) or None.

``ltlshield._jsonio`` (docstrings in ltlshield/_jsonio.c): ``table_end`` and ``scan_counts``
read counts.json's big table from the file's bytes (the accept-only contract of
``mdp/counts_scan.py``: anything not fully verified gives -1 and the general reader gives the
exact message; ``name_indices``); ``gather`` and ``support_json`` write shield.json's records
(shield/document.py); ``scan_shield_table`` and ``names_value_end`` read its table and check
its support for ``Shield.load`` (shield/table_scan.py, accept-only as well).
Standard library only, so the runtime (``Shield.load``) may use it. ``pip install`` builds
the extension when a C compiler is present (setup.py, optional); without it every caller
keeps its pure-Python path, with the same results. ``LTLSHIELD_NO_KERNELS=1`` in the
environment (read at the first call) or :func:`disabled` turns it off, for comparisons and
for tests of the other paths.
"""

from __future__ import annotations

from contextlib import AbstractContextManager
from types import ModuleType

from ltlshield.extensions import load, switched_off

__all__ = ["compiled", "disabled"]

_state: list[ModuleType | None] = []  # [] until the first call, then [module or None]
_off = [False]


def compiled() -> ModuleType | None:
    """``ltlshield._jsonio``, or None when it is not built or turned off."""
    if _off[0]:
        return None
    if not _state:
        _state.append(load("_jsonio"))
    return _state[0]


def disabled() -> AbstractContextManager[None]:
    """Within the block, ``compiled()`` returns None (the pure-Python paths run)."""
    return switched_off(_off)
