"""The compact binary form of counts.json: a numpy ``.npz`` archive with the same content.

Names are stored as unicode arrays and labels as CSR over a proposition table, so no pickle
is ever needed (object arrays are refused). Members are read with ``zipfile`` and numpy's
``.npy`` header reader: every declared size is checked against the zip directory and the
``MAX_NPZ_BYTES`` limit before anything is decompressed. Validation is vectorized and
names the array (``$.count[17]``) of the first problem.
"""

from __future__ import annotations

import io
import zipfile
import zlib
from pathlib import Path

import numpy as np

from ltlshield.errors import FormatError
from ltlshield.mdp.counts_value import FORMAT, MAX_COUNT, Counts
from ltlshield.mdp.csr import canonical_coo

ARRAYS = (
    "format", "states", "actions", "initial", "label_props", "label_ptr", "label_idx",
    "label_of", "row", "succ", "count", "prior_row", "prior_succ", "prior_value",
)  # fmt: skip


def npz_bytes(counts: Counts) -> bytes:
    """Serialize ``counts`` to the bytes of a compressed ``.npz`` archive."""
    props = sorted(set().union(*counts.label_sets)) if counts.label_sets else []
    p_index = {p: i for i, p in enumerate(props)}
    ptr = [0]
    idx: list[int] = []
    for ls in counts.label_sets:
        idx.extend(sorted(p_index[p] for p in ls))
        ptr.append(len(idx))
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        format=np.array(FORMAT),
        states=np.array(counts.states, dtype=str),
        actions=np.array(counts.actions, dtype=str),
        initial=np.array(counts.initial, dtype=np.int64),
        label_props=np.array(props, dtype=str),
        label_ptr=np.array(ptr, dtype=np.int64),
        label_idx=np.array(idx, dtype=np.int32),
        label_of=counts.label_of.astype(np.int32),
        row=counts.row,
        succ=counts.succ,
        count=counts.count,
        prior_row=counts.prior_row,
        prior_succ=counts.prior_succ,
        prior_value=counts.prior_value,
    )
    return buf.getvalue()


def _first_bad(mask: np.ndarray) -> int:
    return int(np.flatnonzero(mask)[0])


# Limits (docs/limits.md): checked from the zip directory and the .npy headers, before any
# member is decompressed, so a zip bomb or a header declaring shape (10^11,) costs nothing.
MAX_NPZ_BYTES = 1 << 29  # 512 MiB: the arrays of a counts archive, uncompressed, in total
_DTYPE_KINDS = "biufU"  # booleans, integers, floats, unicode strings (never objects)


def _read_member(z: zipfile.ZipFile, info: zipfile.ZipInfo, src: str) -> np.ndarray:
    """One ``.npy`` member, its header checked against the member's size before reading."""
    key = info.filename[:-4]
    with z.open(info) as handle:
        try:
            version = np.lib.format.read_magic(handle)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(handle)
            else:
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(handle)
        except ValueError as err:
            raise FormatError(f"{src}: $.{key}: not a numpy array ({err})") from None
        if dtype.kind not in _DTYPE_KINDS or dtype.hasobject:
            raise FormatError(f"{src}: $.{key}: unsupported array type {dtype.str!r}")
        data_bytes = info.file_size - handle.tell()
        need = int(np.prod(shape, dtype=object)) * dtype.itemsize
        if need != data_bytes:
            raise FormatError(
                f"{src}: $.{key}: the header declares shape {shape} ({need} bytes), but the "
                f"member holds {data_bytes} bytes"
            )
        raw = handle.read(data_bytes)
    if dtype.itemsize == 0:  # e.g. an empty array of empty strings
        return np.zeros(shape, dtype=dtype)
    arr = np.frombuffer(raw, dtype=dtype)
    return arr.reshape(shape, order="F" if fortran else "C")


def _load_members(path: Path, src: str, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The arrays ``names`` of an .npz archive, with sizes checked from the zip directory
    first."""
    with zipfile.ZipFile(path) as z:
        infos = z.infolist()
        total = sum(info.file_size for info in infos)
        if total > MAX_NPZ_BYTES:
            raise FormatError(
                f"{src}: the archive expands to {total} bytes, more than the limit "
                f"{MAX_NPZ_BYTES} (counts files are bounded; see docs/limits.md)"
            )
        data: dict[str, np.ndarray] = {}
        for info in infos:
            if not info.filename.endswith(".npy") or info.is_dir():
                raise FormatError(f"{src}: member {info.filename!r} is not a numpy array (.npy)")
            if info.flag_bits & 0x1:  # (zipfile would raise RuntimeError: password required)
                raise FormatError(f"{src}: member {info.filename!r} is encrypted (not a .npz)")
            if info.filename[:-4] in names:
                data[info.filename[:-4]] = _read_member(z, info, src)
        return data


def read_arrays(path: Path, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The arrays ``names`` that the .npz archive at ``path`` holds (no pickle, sizes checked
    before reading), or a FormatError saying why the file is not a .npz; a missing name is
    the caller's to report."""
    src = str(path)
    try:
        with open(path, "rb") as handle:
            magic = handle.read(4)
        if magic != b"PK\x03\x04":  # np.load would try a .npy array or a pickle instead
            raise FormatError(f"{src}: not a .npz archive (a zip file of numpy arrays)")
        return _load_members(path, src, names)
    except FormatError:
        raise
    except FileNotFoundError:
        raise FormatError(f"{src}: no such file") from None
    except (
        OSError,
        ValueError,
        EOFError,
        zipfile.BadZipFile,
        NotImplementedError,
        zlib.error,
    ) as err:
        raise FormatError(f"{src}: not a readable .npz archive ({err})") from None


def read_npz(path: Path) -> Counts:
    """Load and validate a ``.npz`` counts archive."""
    src = str(path)
    data = read_arrays(path, ARRAYS)
    for k in ARRAYS:
        if k not in data:
            raise FormatError(f"{src}: $: missing array {k!r}")
    if data["format"].shape != () or str(data["format"]) != FORMAT:
        raise FormatError(f"{src}: $.format: expected {FORMAT!r}, got {data['format']!r:.60}")

    def names(key: str) -> tuple[str, ...]:
        arr = data[key]
        if arr.ndim != 1 or (arr.size and arr.dtype.kind != "U"):
            raise FormatError(f"{src}: $.{key}: expected a 1-d array of strings")
        out = tuple(arr.tolist())
        uniq, first = np.unique(arr, return_index=True)
        if uniq.size != arr.size:
            dup = np.setdiff1d(np.arange(arr.size), first)[0]
            raise FormatError(f"{src}: $.{key}[{dup}]: duplicate name {out[dup]!r}")
        if arr.size and (np.char.str_len(arr) == 0).any():
            raise FormatError(f"{src}: $.{key}: names must be non-empty")
        return out

    def ints(key: str, lo: int, hi: int) -> np.ndarray:
        arr = data[key]
        if arr.ndim != 1 or (arr.size and arr.dtype.kind not in "iu"):
            raise FormatError(f"{src}: $.{key}: expected a 1-d integer array")
        bad = (arr < lo) | (arr > hi)
        if bad.any():
            i = _first_bad(bad)
            raise FormatError(
                f"{src}: $.{key}[{i}]: expected a value in [{lo}, {hi}], got {arr[i]}"
            )
        return arr.astype(np.int64, copy=False)

    states = names("states")
    actions = names("actions")
    if not states or not actions:
        raise FormatError(f"{src}: $.states/$.actions: expected non-empty lists")
    n, n_a = len(states), len(actions)
    init = data["initial"]
    if init.shape != () or init.dtype.kind not in "iu" or not 0 <= int(init) < n:
        raise FormatError(f"{src}: $.initial: expected a state index in [0, {n - 1}]")
    props = names("label_props")
    ptr = ints("label_ptr", 0, len(data["label_idx"]))
    if ptr.size < 1 or ptr[0] != 0 or ptr[-1] != len(data["label_idx"]) or (np.diff(ptr) < 0).any():
        raise FormatError(f"{src}: $.label_ptr: expected a CSR pointer array over label_idx")
    idx = ints("label_idx", 0, len(props) - 1)
    label_sets = tuple(
        frozenset(props[i] for i in idx[ptr[k] : ptr[k + 1]].tolist()) for k in range(ptr.size - 1)
    )
    label_of = ints("label_of", 0, len(label_sets) - 1)
    if label_of.size != n:
        raise FormatError(f"{src}: $.label_of: expected {n} entries, got {label_of.size}")

    def table(prefix: str, integral: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        vkey = "count" if integral else "prior_value"
        row = ints(f"{prefix}row", 0, n * n_a - 1)
        succ = ints(f"{prefix}succ", 0, n - 1)
        val = data[vkey]
        if val.ndim != 1 or val.shape != row.shape or succ.shape != row.shape:
            raise FormatError(f"{src}: $.{vkey}: expected as many entries as $.{prefix}row")
        if integral and val.size and val.dtype.kind not in "iu":
            raise FormatError(f"{src}: $.{vkey}: expected an integer array")
        if not integral and val.size and val.dtype.kind not in "iuf":
            raise FormatError(f"{src}: $.{vkey}: expected a float array")
        if val.dtype.kind in "iu":  # integers are finite: no float copy to check them
            bad = (val < 0) | (val > MAX_COUNT)
        else:
            valf = val.astype(np.float64)
            bad = ~np.isfinite(valf) | (valf < 0) | (valf > MAX_COUNT)
        if bad.any():
            i = _first_bad(bad)
            what = "count" if integral else "finite pseudo-count"
            raise FormatError(
                f"{src}: $.{vkey}[{i}]: expected a non-negative {what} <= 2^53-1, got {val[i]}"
            )
        dtype = np.int64 if integral else np.float64
        return canonical_coo(row, succ, val.astype(dtype, copy=False), n, dtype)

    r, s_, c = table("", True)
    pr, ps, pv = table("prior_", False)
    return Counts(states, actions, int(init), label_sets, label_of.astype(np.int32),
                  r, s_, c, pr, ps, pv)  # fmt: skip
