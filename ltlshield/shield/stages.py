"""``_Stages``: the timings of synthesis stages, with an optional rich progress bar on stderr."""

from __future__ import annotations

import time
from typing import Any

__all__: list[str] = []


class _Stages:
    """Times each stage; with ``progress`` shows a rich progress bar on stderr."""

    def __init__(self, progress: bool, total: int) -> None:
        self.timings: dict[str, float] = {}
        self._bar: Any = None
        self._task: Any = None
        if progress:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self._bar = Progress(
                TextColumn("{task.description:<12}"),
                BarColumn(),
                TimeElapsedColumn(),
                console=Console(stderr=True),
                transient=True,
            )
            self._bar.start()
            self._task = self._bar.add_task("synthesis", total=total)

    def stage(self, name: str) -> _Stage:
        """A context timing the stage ``name`` (a plain object, not a generator: a
        re-synthesis of a few milliseconds enters five of them)."""
        return _Stage(self, name)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()


class _Stage:
    """The context of one stage of ``_Stages``: its wall time into ``timings[name]``."""

    __slots__ = ("_name", "_stages", "_start")

    def __init__(self, stages: _Stages, name: str) -> None:
        self._stages, self._name, self._start = stages, name, 0.0

    def __enter__(self) -> None:
        st = self._stages
        if st._bar is not None:
            st._bar.update(st._task, description=self._name)
        self._start = time.perf_counter()

    def __exit__(self, *exc: object) -> None:
        st = self._stages
        st.timings[self._name] = round(time.perf_counter() - self._start, 6)
        if st._bar is not None:
            st._bar.advance(st._task)
