"""Loading ltlshield's optional C extensions (``_kernels``, ``_online``, ``_growth``,
``_jsonio``): each imported on first use, None when it is not built or turned off.

``pip install`` builds them when a C compiler is present (setup.py, ``optional=True``);
without one every caller keeps its pure-Python/numpy path. ``LTLSHIELD_NO_KERNELS=1`` in the
environment (read at a module's first load) keeps them all unloaded; each family's
``disabled()`` (solve/native.py, jsonio.py) turns its own off for a block, through
:func:`switched_off`. The kernel family's switch is :data:`KERNELS_OFF`, here so that a
module below solve/ that loads ``_growth`` itself (mdp/appended.py) obeys
``native.disabled()`` too. Standard library only: the runtime may use it.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType

__all__ = ["KERNELS_OFF", "load", "switched_off"]

# [True] within solve.native.disabled(): ``_kernels``, ``_online`` and ``_growth`` are off
KERNELS_OFF: list[bool] = [False]


def load(name: str) -> ModuleType | None:
    """The compiled module ``ltlshield.<name>``, or None when it is not built (no compiler at
    install time) or ``LTLSHIELD_NO_KERNELS`` is set. Callers cache the answer."""
    if os.environ.get("LTLSHIELD_NO_KERNELS", "") not in ("", "0"):
        return None
    try:
        return importlib.import_module(f"ltlshield.{name}")
    except ImportError:
        return None


@contextmanager
def switched_off(flag: list[bool]) -> Iterator[None]:
    """Within the block ``flag[0]`` is True (its family's compiled paths are off); the value
    it had is restored after, so blocks nest."""
    before = flag[0]
    flag[0] = True
    try:
        yield
    finally:
        flag[0] = before
