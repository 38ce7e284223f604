"""The size limit of translation: a monitor past it is refused with a clear error.

Some safety formulas have inherently exponential monitors (``G(p -> X[n] q)`` must remember
which of the last n steps saw ``p``: 2^n states). Exploration stops at ``DEFAULT_MAX_STATES``
states rather than running until memory is gone; callers may raise the limit.
"""

from __future__ import annotations

from ltlshield.errors import SpecError

DEFAULT_MAX_STATES = 100_000


def too_many_states(limit: int) -> SpecError:
    """The error for a monitor that outgrows ``limit`` states during exploration."""
    return SpecError(
        f"the monitor of this formula has more than {limit} states (some formulas, such as "
        "G(p -> X[n] q), need 2^n); simplify the specification or raise --max-states"
    )
