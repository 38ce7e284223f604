"""The size limit of translation: a monitor past it is refused with a clear error.

Some safety formulas have inherently exponential monitors (``G(p -> X[n] q)`` must remember
which of the last n steps saw ``p``: 2^n states). Exploration stops at ``DEFAULT_MAX_STATES``
states rather than running until memory is gone; callers may raise the limit.
"""

from __future__ import annotations

from ltlshield.errors import SpecError

DEFAULT_MAX_STATES = 100_000
# Propositions of one formula: one BDD level each (10^4 took 8 s and 0.5 GB; 10^5 crashed
# inside CUDD). Checked before the BDD manager is built.
MAX_PROPOSITIONS = 4096
# Memory of the BDD manager (CUDD's max_memory): an operation past it fails inside CUDD and
# the formula is refused, whatever its state count (a bad variable order can need 2^n nodes).
MAX_BDD_BYTES = 512 * 2**20
# An automaton read from a file (HOA, shield.json) has at most this many states; its declared
# size must also be backed by the states the file mentions (docs/limits.md).
MAX_AUTOMATON_STATES = 10_000_000


def too_many_propositions(n: int) -> SpecError:
    return SpecError(
        f"the formula uses {n} atomic propositions, more than the limit {MAX_PROPOSITIONS} "
        "(one BDD level each); see docs/limits.md"
    )


def bdd_out_of_memory() -> SpecError:
    return SpecError(
        f"the monitor's BDDs need more than {MAX_BDD_BYTES // 2**20} MiB (its states or guards "
        "are too complex); simplify the specification (see docs/limits.md)"
    )


def unbacked_states(declared: int, mentioned: int) -> str | None:
    """Why a file's declared state count is refused, or None when it is acceptable.

    ``mentioned`` bounds the states the file can refer to (edges, names, initial state): a
    declared state nothing mentions is dead and unreachable, and costs memory for nothing.
    """
    if declared > MAX_AUTOMATON_STATES:
        return f"{declared} states, more than the limit {MAX_AUTOMATON_STATES}"
    if declared > mentioned:
        return (
            f"declares {declared} states, but its edges and initial state can mention at most "
            f"{mentioned} (a state that nothing mentions is not allowed)"
        )
    return None


def too_many_states(limit: int) -> SpecError:
    """The error for a monitor that outgrows ``limit`` states during exploration."""
    return SpecError(
        f"the monitor of this formula has more than {limit} states (some formulas, such as "
        "G(p -> X[n] q), need 2^n); simplify the specification or raise --max-states"
    )
