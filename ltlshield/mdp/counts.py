"""Transition counts: the ``Counts`` value and its files, by extension.

``counts.json`` (format ``ltlshield.counts/1``, DESIGN.md; validated in ``counts_json`` with
JSON paths) and the compact ``.npz`` form (``counts_npz``) are read and written here. This
module is the public face of the counts: the value, the builders and the converters defined
in the modules below it are importable from here.

Examples
--------
>>> import tempfile, os
>>> c = counts_from_transitions(["s0", "s1"], ["go"], "s0", {}, [("s0", "go", "s1", 4)])
>>> with tempfile.TemporaryDirectory() as d:
...     save_counts(c, os.path.join(d, "c.json"))
...     back = load_counts(os.path.join(d, "c.json"))
>>> back.states, back.count.tolist()
(('s0', 's1'), [4])
"""

from __future__ import annotations

import json
import os
from pathlib import Path

from ltlshield.atomic import write_bytes_atomic, write_text_atomic
from ltlshield.errors import FormatError
from ltlshield.jsoncheck import gc_paused
from ltlshield.mdp.counts_json import counts_from_dict, counts_to_dict, fast_counts, parse_json_text
from ltlshield.mdp.counts_npz import npz_bytes, read_npz
from ltlshield.mdp.counts_value import (
    FORMAT,
    MAX_COUNT,
    Counts,
    counts_from_transitions,
    number_problem,
)
from ltlshield.mdp.csr import canonical_coo

__all__ = [
    "FORMAT",
    "MAX_COUNT",
    "Counts",
    "canonical_coo",
    "counts_from_dict",
    "counts_from_transitions",
    "counts_to_dict",
    "load_counts",
    "number_problem",
    "save_counts",
]


def load_counts(path: str | os.PathLike[str]) -> Counts:
    """Read counts.json (``.json``) or the compact binary form (``.npz``), validating everything.

    Raises
    ------
    FormatError
        (a ``ValueError``) naming the file and the JSON path (or array) of the first problem.

    Examples
    --------
    >>> import os, tempfile
    >>> c = counts_from_transitions(["s0", "s1"], ["go"], "s0", {}, [("s0", "go", "s1", 4)])
    >>> with tempfile.TemporaryDirectory() as d:
    ...     save_counts(c, os.path.join(d, "c.npz"))
    ...     load_counts(os.path.join(d, "c.npz")).count.tolist()
    [4]
    """
    p = Path(path)
    if p.suffix.lower() == ".npz":
        return read_npz(p)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise FormatError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise FormatError(f"{p}: cannot read: is a directory, not a counts file") from None
    except OSError as err:
        raise FormatError(f"{p}: cannot read: {err.strerror or err}") from None
    with gc_paused():  # millions of parsed objects, none in a cycle (jsoncheck.gc_paused)
        fast = fast_counts(data)  # valid files: vectorized; any problem: the exact path explains
        if fast is not None:
            return fast
        try:
            text = data.decode("utf-8-sig")  # a leading BOM is ignored, as RFC 8259 allows
        except UnicodeDecodeError as err:
            line = data.count(b"\n", 0, err.start) + 1
            col = err.start - (data.rfind(b"\n", 0, err.start) + 1) + 1
            raise FormatError(
                f"{p}:{line}:{col}: not UTF-8 text (byte 0x{data[err.start]:02x} at offset "
                f"{err.start}); save the counts file as UTF-8"
            ) from None
        return counts_from_dict(parse_json_text(text, str(p)), str(p))


def save_counts(counts: Counts, path: str | os.PathLike[str]) -> None:
    """Write counts as JSON or ``.npz`` (by extension), atomically (temp file and rename).

    Raises
    ------
    OutputError
        When the file cannot be written (one line naming it).

    Examples
    --------
    >>> import json, os, tempfile
    >>> c = counts_from_transitions(["s0"], ["go"], "s0", {}, [("s0", "go", "s0", 2)])
    >>> with tempfile.TemporaryDirectory() as d:
    ...     save_counts(c, os.path.join(d, "c.json"))
    ...     json.load(open(os.path.join(d, "c.json")))["counts"]
    {'s0': {'go': {'s0': 2}}}
    """
    p = Path(path)
    if p.suffix.lower() == ".npz":
        write_bytes_atomic(p, npz_bytes(counts))
        return
    write_text_atomic(p, json.dumps(counts_to_dict(counts), indent=1) + "\n")
