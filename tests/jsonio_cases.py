"""Helpers the compiled-byte-kernel tests share (ltlshield/_jsonio.c against the Python paths):
the fixture body that runs a module once per path, and random byte mutations of a file."""

from __future__ import annotations

import random
from collections.abc import Iterator

import pytest

from ltlshield.jsonio import compiled, disabled


def each_path(request: pytest.FixtureRequest) -> Iterator[str]:
    """A module fixture's body for ``params=["compiled", "numpy"]``: the Python path under
    ``disabled()``, the compiled one when the extension is built (else the test skips)."""
    if request.param == "numpy":
        with disabled():
            yield "numpy"
    elif compiled() is None:
        pytest.skip("ltlshield._jsonio is not built")
    else:
        yield "compiled"


def mutated(base: bytes, start: int, rng: random.Random, alphabet: bytes) -> bytes:
    """``base`` with one to three random edits at or after ``start``: a byte replaced or
    inserted from ``alphabet``, a byte deleted, or the rest cut off."""
    data = bytearray(base)
    for _ in range(rng.randint(1, 3)):
        at = rng.randrange(start, len(data))
        how = rng.randrange(4)
        if how == 0:
            data[at] = rng.choice(alphabet)
        elif how == 1:
            data.insert(at, rng.choice(alphabet))
        elif how == 2:
            del data[at]
        else:
            del data[at:]
            break
    return bytes(data)
