"""Value iterations raced sweep for sweep: the first one to certify its bounds wins.

A warm start is plain Gauss-Seidel from the previous values; from any start it converges to
the unique fixpoint, but from wherever the guess lies: from *above* as slowly as the upper
bound of interval iteration. After a violation, states that left the almost-sure region W
keep their old value 1 in the guess; when they form a nearly closed set (an end component but
for an exit taken with probability ~1e-4 per step under the actions that stay inside), the
guess descends by about that much per sweep. On MiniGrid LavaCrossingS9N1 (docs/solver.md,
"A slow unbounded re-synthesis, eighth session") that took 4 * 10^5 sweeps where value
iteration from below certifies in ~400. Neither start is better on every model, so both run,
one sweep each in turn after the first runner (the warm guess) had a head start of ``HEAD``
sweeps alone: the cost is at most ``HEAD`` plus twice the faster one's sweeps. (In that
MiniGrid run the warm guess of the incremental cone solve won 95 % of the races, 90 % of them
within 19 sweeps; without the head start a third of all cone sweeps were the losers'.)

A *runner* is a generator: each ``next()`` makes one sweep (and, when its sweep was small
enough, one certificate) and yields None, or yields the certified result once it has one; it
returns (``StopIteration``) when it gives up.
"""

from __future__ import annotations

from collections.abc import Generator
from typing import TypeVar

T = TypeVar("T")

Runner = Generator[T | None, None, None]

HEAD = 32  # sweeps the first runner makes alone before the others join


def race(runners: list[Runner[T]], max_sweeps: int, head: int = HEAD) -> tuple[T | None, int]:
    """Step the first runner alone ``head`` times, then all of them in turn, until one
    yields a result (returned with the sweeps all of them made), every one gave up or
    ``max_sweeps`` sweeps were made (None). The losers are closed."""
    sweeps, live = 0, list(runners)
    try:
        while live and sweeps < max_sweeps:
            alone = sweeps < head and live[0] is runners[0]  # (the first one's head start)
            for r in live[:1] if alone else list(live):
                try:
                    out = next(r)
                except StopIteration:
                    live.remove(r)
                    continue
                sweeps += 1
                if out is not None:
                    return out, sweeps
                if sweeps >= max_sweeps:
                    break
        return None, sweeps
    finally:
        for r in live:
            r.close()
