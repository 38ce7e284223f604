"""scipy's compiled CSR kernels (``scipy.sparse._sparsetools``) without importing scipy.sparse.

The product build (``csr_row_index``), the solver's sweeps (``csr_matvec``) and the reverse
graph (``csr_tocsc``) call three C++ kernels of one scipy extension module that needs nothing
but numpy's C API. ``import scipy.sparse`` runs far more than that: its package pulls in
``scipy._lib._array_api``, which imports ``numpy.testing``, ``numpy.f2py``, ``unittest``,
``importlib.metadata``, ``email`` and ``charset_normalizer`` -- 0.15-0.35 s of every large
``ltlshield synth`` (issue 14), against ~0.2 ms to load the extension module from its file.

So :func:`kernel` loads that file with ``importlib``'s extension loader, under its own name,
without running ``scipy/__init__.py`` or ``scipy/sparse/__init__.py``, and without entering
it in ``sys.modules`` (a later ``import scipy.sparse`` loads it the ordinary way; a
single-phase extension module is initialized once per process and both get its functions).
When scipy is already imported, or the file is not where scipy 1.x keeps it, or loading it
fails, the ordinary import is used; when scipy is missing, :func:`kernel` returns None and
callers keep their numpy paths. The kernels are private scipy API (present since scipy 0.14,
unchanged signatures); callers pass arrays of matching index dtypes, as scipy itself does.
"""

from __future__ import annotations

import importlib
import importlib.machinery
import importlib.util
import os
import sys
from types import ModuleType
from typing import Any

__all__ = ["kernel", "module"]

_NAME = "scipy.sparse._sparsetools"
_loaded: list[ModuleType | None] = []  # [] until the first call, then [module or None]


def _from_file() -> ModuleType | None:
    """The extension module loaded from scipy's folder (scipy not imported), or None."""
    spec = importlib.util.find_spec("scipy")  # a top-level name: finds, does not import
    if spec is None or not spec.submodule_search_locations:
        return None
    for root in spec.submodule_search_locations:
        for suffix in importlib.machinery.EXTENSION_SUFFIXES:
            path = os.path.join(root, "sparse", "_sparsetools" + suffix)
            if os.path.isfile(path):
                loader = importlib.machinery.ExtensionFileLoader(_NAME, path)
                found = importlib.util.spec_from_file_location(_NAME, path, loader=loader)
                if found is None:
                    return None
                mod = importlib.util.module_from_spec(found)
                loader.exec_module(mod)
                # the extension's initialization entered it in sys.modules, with no parent
                # package: take it out, so that a later ``import scipy.sparse`` loads it the
                # ordinary way (and sets its package's attribute)
                if sys.modules.get(_NAME) is mod:
                    del sys.modules[_NAME]
                return mod
    return None


def _load() -> ModuleType | None:
    if _NAME in sys.modules:
        return sys.modules[_NAME]
    if "scipy.sparse" not in sys.modules:
        try:
            mod = _from_file()
        except (ImportError, OSError):  # pragma: no cover - an unusual scipy build
            mod = None
        if mod is not None:
            return mod
    try:
        return importlib.import_module(_NAME)
    except ImportError:  # pragma: no cover - scipy missing or another layout
        return None


def module() -> ModuleType | None:
    """``scipy.sparse._sparsetools`` (loaded once per process), or None without scipy."""
    if not _loaded:
        _loaded.append(_load())
    return _loaded[0]


def kernel(name: str) -> Any:
    """The compiled function ``name`` of ``scipy.sparse._sparsetools`` (``csr_matvec``,
    ``csr_row_index``, ``csr_tocsc``, ...), or None when scipy or the function is missing."""
    mod = module()
    return None if mod is None else getattr(mod, name, None)
