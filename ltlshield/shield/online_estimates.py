"""The fused skip test's row estimates (``SkipEstimates``, a part of ``OnlineModel``): under
the mark with the compiled kernels, an ``online_arrays.Estimated`` -- ``estimate_pairs``'
arguments, run by the fused test's own kernel call (``_online.estimate_absorb``,
shield/skipfused.py), so a test that skips makes no ``NewRows`` -- else ``row_estimates``."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ltlshield.shield import online_arrays
from ltlshield.shield.online_arrays import Estimated, EstimateWork, Groups
from ltlshield.shield.skipbound import NewRows

__all__ = ["SkipEstimates"]


class SkipEstimates:
    """``skip_estimates`` over ``OnlineModel``'s kept arrays (declared here, set there)."""

    _estimating: bool
    _estimate_work: EstimateWork
    _obs: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    _obs_new: list[int] | None
    _obs_groups: tuple[list[int], int, Groups] | None

    if TYPE_CHECKING:

        def row_estimates(self, rows: Sequence[int] | np.ndarray) -> NewRows: ...
        def _under_mark(self, want: np.ndarray) -> bool: ...
        def _prior_coo(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
        def _estimates_taken(self, args: tuple[Any, ...], m: int, k: int) -> NewRows | None: ...

    def skip_estimates(self, rows: np.ndarray) -> NewRows | Estimated:
        """``row_estimates(rows)`` for the fused skip test: with the kernels under the mark
        an ``Estimated``, made by the test's own kernel call (or on its first ``made()``)."""
        want = np.asarray(rows, dtype=np.int64)
        kernel = online_arrays.online() if self._estimating else None
        if kernel is None or not self._under_mark(want):
            return self.row_estimates(want)
        return Estimated(kernel, self._estimate_inputs(want), self._estimates_taken)

    def _estimate_inputs(self, want: np.ndarray) -> tuple[Any, ...]:
        """``estimate_pairs``' arguments for ``want`` under the mark (``EstimateWork``)."""
        assert self._obs_new is not None and self._obs is not None
        work = self._estimate_work
        return work.inputs(self._obs_groups, self._obs_new, want, self._prior_coo(), self._obs)
