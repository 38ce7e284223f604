"""Installing an online shield's tables, and the ones a failed skip test finishes.

``OnlineRetabling`` (a base of ``OnlineShield``, shield/online.py) installs every new table
(``_set_table``: the value check's base re-read, the rows new to it cleared; ``_rebind``:
every cursor moved onto it). When the skip test finds decisions changing after its exact
check, the values that check computed are a re-synthesis's: ``OnlineSkipper`` absorbs them
as a skip's (shield/skipunbounded.py, ``check_rows(finish=True)``) and ``_retable`` installs
the table built from the absorbed state (``OnlineSkipper.retabled``: shield/absorb.py
``retable``, ``Synthesizer.retabled``) -- no ``counts()``, no estimate of the pending rows,
no warm solve. The table equals a full synthesis's from the current counts
(tests/test_skip_retable.py); the log entry is an incremental re-synthesis with
``retabled`` set.

The solver state's counts stay those of the last ``Synthesizer.run``: the rows a re-tabled
table absorbed are kept (``_retabled``) and handed to the next run with the pending ones
(``changed_rows``; settled, not estimated again, unless they changed since).
"""

from __future__ import annotations

import time
import weakref
from typing import TYPE_CHECKING

from ltlshield.shield import online_base
from ltlshield.shield.online_cursor import OnlineCursor, Resynthesis, _NotStarted
from ltlshield.shield.online_diff import table_changes
from ltlshield.shield.online_save import OnlineSaving
from ltlshield.shield.runtime import ShieldTable
from ltlshield.shield.skipunbounded import OnlineSkipper

if TYPE_CHECKING:
    import numpy as np

    from ltlshield.shield.synthesis import Synthesizer

__all__ = ["OnlineRetabling"]


class OnlineRetabling(OnlineSaving):
    """``_set_table``, ``_rebind`` and the re-tabled re-synthesis (module docstring)."""

    table: ShieldTable | None
    observations: int
    _synth: Synthesizer
    _skipper: OnlineSkipper
    _cursors: weakref.WeakSet[OnlineCursor]
    _unabsorbed: set[int]
    # rows absorbed by tables installed without a run (``_retable``; set by ``_set_table``):
    # new to the solver state's counts, handed to the next run with the pending ones
    _retabled: set[int]

    def _set_table(self, table: ShieldTable, rows: np.ndarray) -> None:
        """Install a new table; the value check counts samples of ``rows`` (sorted, distinct)
        from now on (``OnlineModel._rebase``)."""
        self.table = table
        self._dirty.clear()
        self._pending.clear()
        self._unabsorbed.clear()
        self._retabled = set()
        self._rebase(rows)
        self._new_states = False

    def _rebind(self, table: ShieldTable) -> None:
        """Every started cursor onto ``table`` (same (s, q), counters kept)."""
        for cur in list(self._cursors):
            if not isinstance(cur.shield, _NotStarted):
                cur.shield.rebind(table)

    @property
    def _finish(self) -> bool:
        """Whether a skip test that finds decisions changing may finish the re-synthesis
        (``_retable``): the solver state knows every MDP state the model does (else a
        re-synthesis's table would list the others too)."""
        state = self._synth.state
        product = None if state is None else state.product
        return product is not None and product.mdp.n_states == len(self._states)

    def _retable(
        self, where: tuple[int, str, str, int, str], start: float, fresh: set[int]
    ) -> bool:
        """Install the table of the skip test just absorbed although decisions change
        (``OnlineSkipper.retabled``; False: none, re-synthesize). The value check re-bases
        the rows a re-synthesis would have (``fresh`` and the pending ones); the solver
        state's counts stay the last ``run``'s, so the next ``run`` is handed these rows too
        (``_retabled``: ``changed_rows``, settled unless changed since)."""
        old = self.table
        assert old is not None
        got = self._skipper.retabled(self._synth)
        if got is None:
            return False
        new, rewritten = got
        rows = fresh | self._pending
        retabled = self._retabled  # (the state's counts: still the last run's)
        changed, decisions = table_changes(old, new, rewritten)
        self._set_table(new, online_base.sorted_rows(rows))
        retabled |= rows  # (in place: O(rows), not O(every row since the last run))
        self._retabled = retabled
        self._rebind(new)
        seconds = time.perf_counter() - start
        recomputed = int(new.stats["warm_start"]["recomputed_states"])
        entry = Resynthesis(*where, seconds, changed, self.observations, True, recomputed,
                            "incremental", decisions, retabled=True)  # fmt: skip
        self.log.append(entry)
        return True
