"""The optional compiled kernels (``ltlshield._kernels``, C) or None, for solvers' fast paths;
``growth()`` the same for the incremental re-synthesis' searches (``ltlshield._growth``).

``ltlshield._kernels`` (docstrings in ltlshield/_kernels.c): ``max_backup``, ``greedy``,
``copy_rows``, ``chain_sweeps``, ``chain_residual``, ``bfs_layers``, ``almost_sure``,
``backup_all`` -- the unbounded solver's passes over the product's CSR arrays
(docs/solver.md, "Compiled kernels (fifth session)"). ``greedy``, ``copy_rows`` and the chain
kernels also take a policy chain whose weights are one-byte codes into a 256-float palette
(``codes``: ``policy_chain.PolicyChain``; the same floats, a fifth of the bytes per sweep).
``product_rows`` is the whole breadth-first product construction of
``product.build_product`` in one call (numbered and laid out as the numpy frontiers do; it
writes into the caller's arrays and returns False, saying what it needs, when they are full,
so the caller grows them and resumes; docs/solver.md, "Whole unbounded synthesis, sixth
session"). ``normalize_rows`` (mdp/estimate.py's point estimate), ``ranked_keys``
(shield/table.py) and ``reach_rows`` (shield/reach.py) are one-pass versions of those
modules' numpy code, with the same results. ``band_solve``, ``cone_head``,
``policy_greedy``, ``policy_chain`` and ``cone_local`` are the incremental unbounded cone
solve's (solve/incremental.py: the policy's chain on its band, the plain runner's head
start, the policy runner's steps, the cone's local space; the same floats as its numpy
steps; docs/solver.md, "Unbounded skip glue, tenth session").

``pip install`` builds the extension when a C compiler is present (setup.py, optional like
MarkupSafe's speedups); without it every caller keeps its numpy path, so results never depend
on it beyond floating-point order of summation. ``LTLSHIELD_NO_KERNELS=1`` in the environment
(read once, at the first call) or :func:`disabled` turns the kernels off, for comparisons and
tests of the numpy paths.
"""

from __future__ import annotations

from contextlib import AbstractContextManager
from types import ModuleType

from ltlshield.extensions import KERNELS_OFF, load, switched_off

__all__ = ["disabled", "growth", "kernels", "online"]

_state: list[ModuleType | None] = []  # [] until the first call, then [module or None]
_online: list[ModuleType | None] = []  # the same for ltlshield._online
_growth_state: list[ModuleType | None] = []
_off = KERNELS_OFF  # shared with mdp/appended.py, which may not import solve.*


def growth() -> ModuleType | None:
    """The compiled kernels of the incremental re-synthesis (``ltlshield/_growth.c``: the
    product growth's breadth-first search and its old rows / successor checks, the CSR
    splices, the incremental estimate, the warm cone's forward closure and sweeps, the
    region update's worklist, the reachable set after removals: ``reach_after``), or None
    (not built, or turned off like :func:`kernels`)."""
    if not _growth_state:
        _growth_state.append(load("_growth"))
    return None if _off[0] else _growth_state[0]


def kernels() -> ModuleType | None:
    """The compiled kernel module, or None (not built, or turned off)."""
    if not _state:
        _state.append(load("_kernels"))
    return None if _off[0] else _state[0]


def online() -> ModuleType | None:
    """The online skip test's compiled kernels (``ltlshield._online``: ``backward_depth``,
    ``finite_q``, ``changed_rows``, ``rewrite_rows``, ``extend_reverse``, ``row_leaves``,
    ``row_estimates``, ``merge_coo``, ``same_decisions``, ``exact_check`` (the finite-horizon
    test after the changed rows), ``absorb_rows`` (absorb.apply_rows); docstrings in
    ltlshield/_online.c), or None (not built, or turned off by the same switches as
    :func:`kernels`)."""
    if not _online:
        _online.append(load("_online"))
    return None if _off[0] else _online[0]


def disabled() -> AbstractContextManager[None]:
    """Within the block :func:`kernels`, :func:`online` and :func:`growth` return None (the
    numpy paths run)."""
    return switched_off(_off)
