"""Transition counts N(s, a -> s') and prior pseudo-counts: the raw data an MDP is estimated from.

Stored as COO arrays over state-action rows ``r = s * n_actions + a`` (sorted by row, then
successor, no duplicates), so models with 10^6 states fit in memory. ``counts.json`` (format
``ltlshield.counts/1``, DESIGN.md) and a compact ``.npz`` form are read and written here; the
JSON validation lives in ``mdp/counts_json.py``.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ltlshield.errors import FormatError, ModelError

FORMAT = "ltlshield.counts/1"
MAX_COUNT = 2**53 - 1  # counts above this cannot be represented exactly as float64


@dataclass(frozen=True, eq=False)
class Counts:
    """Observed transition counts plus optional pseudo-counts (both COO over state-action rows).

    ``count`` is int64 (observations), ``prior_value`` float64 (non-negative, possibly
    fractional pseudo-counts). Labels are ``label_sets[label_of[s]]`` as in ``MDP``.
    """

    states: tuple[str, ...]
    actions: tuple[str, ...]
    initial: int
    label_sets: tuple[frozenset[str], ...]
    label_of: np.ndarray  # int32[n_states]
    row: np.ndarray  # int64[k]: s * n_actions + a
    succ: np.ndarray  # int32[k]
    count: np.ndarray  # int64[k]
    prior_row: np.ndarray  # int64[m]
    prior_succ: np.ndarray  # int32[m]
    prior_value: np.ndarray  # float64[m]

    @property
    def n_states(self) -> int:
        return len(self.states)

    @property
    def n_actions(self) -> int:
        return len(self.actions)

    @property
    def has_prior(self) -> bool:
        return bool(self.prior_row.shape[0])

    def label(self, s: int) -> frozenset[str]:
        return self.label_sets[int(self.label_of[s])]

    def labels_dict(self) -> dict[str, list[str]]:
        """Non-empty labels by state name (the ``labels`` object of counts.json)."""
        return {
            name: sorted(self.label_sets[int(k)])
            for name, k in zip(self.states, self.label_of.tolist(), strict=True)
            if self.label_sets[int(k)]
        }

    def with_counts(self, row: np.ndarray, succ: np.ndarray, count: np.ndarray) -> Counts:
        """A copy with the observations replaced (canonicalized: sorted, duplicates summed)."""
        r, s_, c = canonical_coo(row, succ, count.astype(np.int64), self.n_states, np.int64)
        return Counts(
            self.states, self.actions, self.initial, self.label_sets, self.label_of,
            r, s_, c, self.prior_row, self.prior_succ, self.prior_value,
        )  # fmt: skip


def canonical_coo(
    row: np.ndarray, succ: np.ndarray, value: np.ndarray, n_states: int, dtype: type
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sort COO entries by (row, succ), sum duplicates, drop zeros (sorted input costs O(k))."""
    n = max(n_states, 1)
    key = np.asarray(row, dtype=np.int64) * n + np.asarray(succ, dtype=np.int64)
    val: np.ndarray = np.asarray(value, dtype=dtype)
    if key.size > 1 and not bool((key[1:] > key[:-1]).all()):
        order = np.argsort(key, kind="stable")
        key, val = key[order], val[order]
        starts = np.flatnonzero(np.concatenate(([True], key[1:] != key[:-1])))
        if starts.size != key.size:
            val = np.add.reduceat(val, starts)
            key = key[starts]
    keep = val != 0
    if not keep.all():
        key, val = key[keep], val[keep]
    return key // n, (key % n).astype(np.int32), val


def _labels_arrays(
    states: Sequence[str], labels: Mapping[str, Iterable[str]], source: str
) -> tuple[tuple[frozenset[str], ...], np.ndarray]:
    index = {n: i for i, n in enumerate(states)}
    sets: dict[frozenset[str], int] = {frozenset(): 0}
    label_of = np.zeros(len(states), dtype=np.int32)
    for name, props in labels.items():
        if name not in index:
            raise ModelError(f"{source}: labels: unknown state {name!r}")
        fs = frozenset(props)
        label_of[index[name]] = sets.setdefault(fs, len(sets))
    return tuple(sets), label_of


def _unique_names(names: Sequence[str], what: str, source: str) -> dict[str, int]:
    index: dict[str, int] = {}
    for i, n in enumerate(names):
        if n in index:
            raise ModelError(f"{source}: {what}[{i}]: duplicate name {n!r}")
        index[n] = i
    return index


def _check_names(
    s: str, a: str, s2: str, s_index: Mapping[str, int], a_index: Mapping[str, int], where: str
) -> None:
    for name, idx, kind in ((s, s_index, "state"), (a, a_index, "action"), (s2, s_index, "state")):
        if name not in idx:
            raise ModelError(f"{where}: unknown {kind} {name!r}")


def counts_from_transitions(
    states: Sequence[str],
    actions: Sequence[str],
    initial: str,
    labels: Mapping[str, Iterable[str]],
    counts: Iterable[tuple[str, str, str, int]],
    prior: Iterable[tuple[str, str, str, float]] | None = None,
    *,
    source: str = "counts",
) -> Counts:
    """Build ``Counts`` from name-based tuples ``(s, a, s', n)`` (repeated tuples are summed)."""
    s_index = _unique_names(states, "states", source)
    a_index = _unique_names(actions, "actions", source)
    if initial not in s_index:
        raise ModelError(f"{source}: initial: unknown state {initial!r}")
    n_a = len(actions)

    def coo(
        items: Iterable[tuple[str, str, str, float]], what: str, integral: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rows: list[int] = []
        succs: list[int] = []
        vals: list[float] = []
        for k, (s, a, s2, n) in enumerate(items):
            _check_names(s, a, s2, s_index, a_index, f"{source}: {what}[{k}]")
            problem = number_problem(n, integral)
            if problem:
                raise ModelError(f"{source}: {what}[{k}]: {problem}")
            rows.append(s_index[s] * n_a + a_index[a])
            succs.append(s_index[s2])
            vals.append(n)
        dtype = np.int64 if integral else np.float64
        return canonical_coo(
            np.array(rows, dtype=np.int64), np.array(succs, dtype=np.int64),
            np.array(vals, dtype=dtype), len(states), dtype,
        )  # fmt: skip

    r, sc, c = coo(counts, "counts", True)
    pr, ps, pv = coo(prior or (), "prior", False)
    label_sets, label_of = _labels_arrays(states, labels, source)
    return Counts(
        tuple(states), tuple(actions), s_index[initial], label_sets, label_of,
        r, sc, c, pr, ps, pv,
    )  # fmt: skip


def number_problem(value: object, integral: bool) -> str | None:
    """Why ``value`` is not a valid count (integral) or pseudo-count, or None if it is."""
    import math

    what = "a non-negative integer count" if integral else "a non-negative finite pseudo-count"
    if isinstance(value, bool) or not isinstance(value, int | float):
        return f"expected {what}, got {value!r}"
    if isinstance(value, float) and not math.isfinite(value):
        return f"expected {what}, got {value!r}"
    if value < 0:
        return f"expected {what}, got negative {value!r}"
    if integral and isinstance(value, float) and not value.is_integer():
        return f"expected {what}, got fractional {value!r}"
    if value > MAX_COUNT:
        return f"expected {what} at most 2^53-1, got {value!r}"
    return None


# ---------------------------------------------------------------------------------------------
# Files


def load_counts(path: str | os.PathLike[str]) -> Counts:
    """Read counts.json (``.json``) or the compact binary form (``.npz``), validating everything."""
    p = Path(path)
    if p.suffix.lower() == ".npz":
        from ltlshield.mdp.counts_npz import read_npz

        return read_npz(p)
    from ltlshield.mdp.counts_json import counts_from_dict, parse_json_text

    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise FormatError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise FormatError(f"{p}: cannot read: is a directory, not a counts file") from None
    except OSError as err:
        raise FormatError(f"{p}: cannot read: {err.strerror or err}") from None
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
    """Write counts as JSON or ``.npz`` (by extension), atomically."""
    from ltlshield.atomic import write_bytes_atomic, write_text_atomic

    p = Path(path)
    if p.suffix.lower() == ".npz":
        from ltlshield.mdp.counts_npz import npz_bytes

        write_bytes_atomic(p, npz_bytes(counts))
        return
    import json

    from ltlshield.mdp.counts_json import counts_to_dict

    write_text_atomic(p, json.dumps(counts_to_dict(counts), indent=1) + "\n")


def counts_from_dict(obj: Any, source: str = "counts.json") -> Counts:
    """Validate a parsed counts.json object (re-exported from ``counts_json``)."""
    from ltlshield.mdp.counts_json import counts_from_dict as impl

    return impl(obj, source)


def counts_to_dict(counts: Counts) -> dict[str, Any]:
    """The counts.json object (re-exported from ``counts_json``)."""
    from ltlshield.mdp.counts_json import counts_to_dict as impl

    return impl(counts)
