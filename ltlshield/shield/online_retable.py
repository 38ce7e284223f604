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
table absorbed are kept (``_retabled``, marks over the MDP rows: at 300 000 MiniGrid steps
they cover ~20 000 of ~23 000 rows between two runs, too many for set unions per trigger)
and handed to the next run with the pending ones (``_run_rows``: ``changed_rows``; settled,
not estimated again, unless they changed since).
"""

from __future__ import annotations

import time
import weakref
from typing import TYPE_CHECKING

import numpy as np

from ltlshield.shield import online_base
from ltlshield.shield.online_cursor import OnlineCursor, Resynthesis, _NotStarted
from ltlshield.shield.online_diff import table_changes
from ltlshield.shield.online_save import OnlineSaving
from ltlshield.shield.rowmarks import RowMarks
from ltlshield.shield.runtime import ShieldTable
from ltlshield.shield.skipfused import model_of
from ltlshield.shield.skipunbounded import OnlineSkipper

if TYPE_CHECKING:
    from ltlshield.shield.synthesis import Synthesizer

__all__ = ["CursorRefs", "OnlineRetabling"]


class CursorRefs:
    """An online shield's cursors, held weakly, each once, in the order added: the ones
    ``_rebind`` moves onto every new table. A list of references, since listing a
    ``weakref.WeakSet`` (its iterator and guard are Python code) costs ~25 µs per trigger
    in-run, cold, for one cursor."""

    __slots__ = ("_refs",)

    def __init__(self) -> None:
        self._refs: list[weakref.ref[OnlineCursor]] = []

    def add(self, cursor: OnlineCursor) -> None:
        if not any(cur is cursor for cur in self.live()):
            self._refs.append(weakref.ref(cursor))

    def live(self) -> list[OnlineCursor]:
        """The cursors still alive (the references to the others dropped)."""
        live = [cur for ref in self._refs if (cur := ref()) is not None]
        if len(live) < len(self._refs):
            self._refs = [weakref.ref(cur) for cur in live]
        return live


class OnlineRetabling(OnlineSaving):
    """``_set_table``, ``_rebind`` and the re-tabled re-synthesis (module docstring)."""

    table: ShieldTable | None
    observations: int
    _synth: Synthesizer
    _skipper: OnlineSkipper
    _cursors: CursorRefs
    _unabsorbed: np.ndarray  # (sorted, distinct int64; never written in place)
    # rows absorbed by tables installed without a run (``_retable``; cleared by
    # ``_set_table``), as marks over the MDP rows (rows past its end: not marked): new to
    # the solver state's counts, handed to the next run with the pending ones
    _retabled: np.ndarray
    _pending: RowMarks
    _states: list[str]
    _n_actions: int

    def _set_table(self, table: ShieldTable, rows: np.ndarray) -> None:
        """Install a new table; the value check counts samples of ``rows`` (sorted, distinct)
        from now on (``OnlineModel._rebase``)."""
        self.table = table
        self._dirty.clear()
        self._pending.clear()
        self._unabsorbed = online_base.NO_ROWS
        self._retabled = online_base.NO_MASK  # (_marked copies it to grow it)
        self._rebase(rows)
        self._new_states = False

    def _rebind(self, table: ShieldTable) -> None:
        """Every started cursor onto ``table`` (same (s, q), counters kept)."""
        for cur in self._cursors.live():
            if not isinstance(cur.shield, _NotStarted):
                cur.shield.rebind(table)

    @property
    def _finish(self) -> bool:
        """Whether a skip test that finds decisions changing may finish the re-synthesis
        (``_retable``): the solver state knows every MDP state the model does (else a
        re-synthesis's table would list the others too)."""
        state = self._synth.state
        product = None if state is None else model_of(state)  # (not built: skipfused.Pending)
        return product is not None and product.mdp.n_states == len(self._states)

    def _retable(
        self, where: tuple[int, str, str, int, str], start: float, fresh: np.ndarray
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
        self._pending.add(fresh)
        at = self._pending.take()  # (sorted, distinct; the marks cleared, as _set_table does)
        retabled = self._retabled  # (the state's counts: still the last run's)
        changed, decisions = table_changes(old, new, rewritten)
        self._set_table(new, at)
        self._retabled = _marked(retabled, at, len(self._states) * self._n_actions)
        self._rebind(new)
        seconds = time.perf_counter() - start
        recomputed = int(new.stats["warm_start"]["recomputed_states"])
        entry = Resynthesis(*where, seconds, changed, self.observations, True, recomputed,
                            "incremental", decisions, retabled=True)  # fmt: skip
        self.log.append(entry)
        return True

    def _run_rows(self, fresh: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A re-synthesis's ``changed_rows`` and ``settled_rows`` (sorted) and the rows its
        table re-bases: the ``fresh`` (sorted) and pending rows and the re-tabled ones, of
        which the pending and re-tabled rows not fresh and absorbed (``_unabsorbed``: not)
        are settled; the value check re-bases the fresh and pending rows (the re-tabled ones
        were re-based when their tables were installed)."""
        rows = self._pending.with_rows(fresh)
        unabsorbed = self._unabsorbed
        absorbed = self._pending.without(fresh, unabsorbed)
        if not self._retabled.any():
            return rows, absorbed, rows
        n_rows = len(self._states) * self._n_actions
        taken = np.flatnonzero(_marked(self._retabled.copy(), rows, n_rows))
        # settled: re-tabled or absorbed pending rows, not fresh, not unabsorbed
        marks = _marked(self._retabled.copy(), absorbed, n_rows)
        marks[fresh] = False
        marks[unabsorbed] = False
        return taken, np.flatnonzero(marks), rows


def _marked(marks: np.ndarray, rows: np.ndarray, n_rows: int) -> np.ndarray:
    """``marks`` (bool over rows; written in place when long enough) with ``rows`` (sorted,
    below ``n_rows``) marked, grown to ``n_rows`` when shorter."""
    if marks.shape[0] < n_rows:
        grown = np.zeros(n_rows, dtype=bool)
        grown[: marks.shape[0]] = marks
        marks = grown
    marks[rows] = True
    return marks
