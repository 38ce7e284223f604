"""The vectorized reader of counts.json's big table: the bytes of ``"counts": {...}`` read
with numpy, without a Python object per entry.

A counts.json of 10^5 cells is ~45 MB, nearly all of it the nested ``counts`` object
``{state: {action: {successor: n}}}``; parsing it into dicts (orjson) and flattening them
costs ~0.8 s, i.e. ~55 MB/s. Here the table's bytes are scanned with array passes instead
(~1.2-1.3x less CPU time; docs/shield.md, Performance): the quote positions delimit the
keys (the file may hold no backslash, so every quote opens or closes a string), the byte
after each key must be ``:``, the value is ``{`` (a nested object) or the digits of a count,
read eight at a time from unaligned 64-bit words; the ``}`` positions give each key's depth;
the keys are looked up in a hash table of the names (64-bit words of their UTF-8 bytes). The
rest of the file (format, names, labels, prior: the *skeleton*, the table replaced by
``{}``) is parsed by the caller. Phase one (``locate_table``) needs no names: it finds where
the table ends, so the caller can parse the skeleton; phase two (``read_table``) reads it.

Soundness (this path only accepts; it never explains): every byte it reads as structure is
checked at its place (the ``:`` after each key, the ``{`` or digits of the value, the ``,``
right after a count or after a key's last ``}``), every key must be a known name byte for
byte, and then the number of non-whitespace bytes of the table must equal what those account
for (keys with their quotes, ``:``, ``{``, ``}``, ``,`` and digits), so no other byte can be
anywhere. Duplicate keys are found from the indices. Anything else -- a backslash, a name
longer than ``MAX_NAME_BYTES``, a ``}`` inside a name, an empty object (or table), a count
with a sign, a fraction, an exponent, a leading zero or more than 15 digits, whitespace
before a ``:`` or a ``,``, two spaces after a ``:`` -- returns None, and the caller reads the
file the general way (same result, or the exact message).

When the optional extension ``ltlshield._jsonio`` is built, ``counts_json`` reads the table
with its compiled scan instead (the same contract in one pass over the bytes; names of any
length); this module is the path without it (``LTLSHIELD_NO_KERNELS=1``, no compiler).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ltlshield.mdp.counts_value import MAX_COUNT

__all__ = ["MAX_NAME_BYTES", "Table", "find_table", "locate_table", "read_table"]

MAX_NAME_BYTES = 64  # longer names: the general reader (words per key grow with the name)
BLOCK = 1 << 13  # keys read per step (temporaries of 64 KiB: no fresh pages per step)
SLICE_BYTES = 1 << 18  # bytes searched for quotes and braces per step (cache-sized)
WHITESPACE = b" \t\n\r"  # JSON's whitespace (RFC 8259); any other byte counts as a token

_U64 = np.uint64
_H = _U64(0x8080808080808080)
_L = _U64(0x7F7F7F7F7F7F7F7F)
_ZEROS = _U64(0x3030303030303030)
_ABOVE_NINE = _U64(0x4646464646464646)  # + x (x < 0x80) sets the high bit iff x >= 0x3A
_GOLDEN = _U64(0x9E3779B97F4A7C15)
_OPENING = re.compile(rb"[ \t\n\r]*:[ \t\n\r]*\{")
POS = np.int32  # offsets and per-key integers (files under 2 GiB): half the memory of int64


def find_table(data: bytes, key: bytes = b'"counts"') -> int | None:
    """Offset of the ``{`` opening the value of the first ``key`` of the file when ``:`` and
    ``{`` follow it; else None. (The caller proves it is the top-level key: no other ``key``
    outside the table, and the skeleton parses with ``{}`` under it.)"""
    at = data.find(key)
    m = None if at < 0 else _OPENING.match(data, at + len(key))
    return None if m is None else m.end() - 1


class _Names:
    """The states then the actions, as 64-bit words of their UTF-8 bytes (zero-padded), in
    one open-addressing hash table (linear probing; built and probed with whole-array
    rounds). An action's hash is salted, so a name that is both a state and an action has
    two entries and a key finds the one of its level."""

    def __init__(self, states: tuple[str, ...], actions: tuple[str, ...]) -> None:
        joined = "\0".join(states + actions).encode("utf-8")  # (no NUL: no backslash)
        raw = joined.split(b"\0")
        self.n_states = len(states)
        self.length = np.fromiter(map(len, raw), dtype=np.int64, count=len(raw))
        self.n_words = max(1, -(-int(self.length.max(initial=1)) // 8))
        cells = np.array(raw, dtype=f"S{8 * self.n_words}")  # NUL-padded
        self.words = cells.view("<u8").reshape(len(raw), self.n_words)
        if self.n_words == 1:
            self.words = self.words[:, 0]
        self.solid = self.length  # non-whitespace bytes per name
        if len(joined.translate(None, WHITESPACE)) != len(joined):
            self.solid = np.fromiter(
                (len(r.translate(None, WHITESPACE)) for r in raw), np.int64, count=len(raw)
            )
        is_action = np.arange(len(raw)) >= len(states)
        self.hash = _mix(self.words, is_action)
        self.bits = max(4, (4 * len(raw)).bit_length())
        self.mask = (1 << self.bits) - 1
        self.slot_hash = np.zeros(1 << self.bits, dtype=np.uint64)
        self.slot_name = np.full(1 << self.bits, -1, dtype=np.int64)
        slot = self._slot(self.hash)
        pending = np.arange(len(raw))
        while pending.size:
            s = slot[pending]
            free = self.slot_name[s] < 0
            taken, first = np.unique(s[free], return_index=True)
            placed = pending[free][first]
            self.slot_hash[taken] = self.hash[placed]
            self.slot_name[taken] = placed
            pending = pending[self.slot_name[s] != pending]
            slot[pending] = (slot[pending] + 1) & self.mask

    def _slot(self, h: np.ndarray) -> np.ndarray:
        return ((h * _GOLDEN) >> _U64(64 - self.bits)).astype(np.int64)

    def find(self, words: np.ndarray, is_action: np.ndarray) -> np.ndarray | None:
        """Each key's index among the states and actions together (actions after the
        states) -- the name whose words equal the key's, of the key's level (words [k] or
        [k, n_words]) -- or None if a key matches none.

        The key's words are taken with the key's own length, so a match means: the key is
        the name's bytes followed by NULs only. The caller counts the *names'* bytes: a key
        longer than its name leaves a byte of the table unexplained and is refused there."""
        h = _mix(words, is_action)
        slot = self._slot(h)
        out = self.slot_name[slot]
        miss = np.flatnonzero(self.slot_hash[slot] != h)
        while miss.size:  # probe on: the key's slot holds another name
            if bool((out[miss] < 0).any()):
                return None  # an empty slot before the key's: not a name
            slot[miss] = (slot[miss] + 1) & self.mask
            out[miss] = self.slot_name[slot[miss]]
            miss = miss[self.slot_hash[slot[miss]] != h[miss]]
        if bool((out < 0).any()):
            return None  # (a key whose hash is 0 met an empty slot)
        if words.ndim > 1 and not bool((self.words[out] == words).all()):
            return None  # (one-word names: the hash is the word itself, compared above)
        if bool((out[is_action] < self.n_states).any()) or len(out) - int(is_action.sum()) != int(
            (out < self.n_states).sum()
        ):
            return None  # (only by a collision of salted and unsalted hashes)
        return out


_SALT = _U64(0xA5A5A5A5A5A5A5A5)


def _mix(words: np.ndarray, is_action: np.ndarray) -> np.ndarray:
    """One 64-bit hash per name or key (words [k]: names of up to 8 bytes, the hash is the
    word itself; [k, n]: the next words mixed in); actions' hashes salted."""
    if words.ndim == 1:
        h = words.copy()
    else:
        h = words[:, 0].copy()
        for j in range(1, words.shape[1]):
            h *= _GOLDEN
            h ^= words[:, j]
    h[is_action] ^= _SALT
    return h


class _Text:
    """The file's bytes as a uint8 array and as unaligned little-endian 64-bit words (word p:
    bytes p..p+7), both reading as zeros past the end. Reads near the end (the last 80 bytes:
    only the last few keys) go to a small zero-padded copy of the end, not of the file."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.buf = np.frombuffer(data, dtype=np.uint8)
        self.words = np.ndarray((max(len(data) - 7, 0),), dtype="<u8", buffer=data, strides=(1,))
        self.edge = max(len(data) - 80, 0)  # reads from here on use the padded end
        end = data[self.edge :] + bytes(88)
        self.end_buf = np.frombuffer(end, dtype=np.uint8)
        self.end_words = np.ndarray((len(end) - 7,), dtype="<u8", buffer=end, strides=(1,))

    def byte(self, pos: np.ndarray) -> np.ndarray:
        if pos.size == 0 or int(pos.max()) < self.edge:
            return self.buf[pos]
        near = pos >= self.edge
        out = self.buf[np.where(near, 0, pos)]
        out[near] = self.end_buf[pos[near] - self.edge]
        return out

    def word(self, at: np.ndarray) -> np.ndarray:
        if at.size == 0 or int(at.max()) < self.edge:
            return self.words[at]
        near = at >= self.edge
        out = self.words[np.where(near, 0, at)]
        out[near] = self.end_words[at[near] - self.edge]
        return out


_KEEP = np.array([(1 << (8 * k)) - 1 for k in range(9)], dtype=np.uint64)  # low k bytes


def _key_words(text: _Text, start: np.ndarray, length: np.ndarray, n: int) -> np.ndarray:
    """The key bytes [start, start + length) as ``n`` zero-padded words per key ([k] for
    ``n == 1``, else [k, n])."""
    if n == 1:
        w = text.word(start)
        w &= _KEEP[np.minimum(length, 8)]
        return w
    out = np.empty((len(start), n), dtype=np.uint64)
    for j in range(n):
        rest = np.minimum(length, 8) if j == 0 else np.clip(length - 8 * j, 0, 8)
        out[:, j] = text.word(start + 8 * j) & _KEEP[rest]
    return out


def _digits(w: np.ndarray) -> np.ndarray:
    """How many of each word's bytes, from the first, are ASCII digits (0..8), in SWAR:
    the high bit of every non-digit byte, the lowest one isolated, the bytes below it
    counted by a multiplication."""
    other = w | _H
    other -= _ZEROS
    np.invert(other, out=other)  # high bit: byte & 0x7F < 0x30
    other |= w  # or the byte >= 0x80
    above = w & _L
    above += _ABOVE_NINE  # high bit: byte & 0x7F > 0x39
    other |= above
    other &= _H
    low = other & (~other + _U64(1))
    low -= _U64(1)  # all bits below the first non-digit byte (all ones if none)
    low &= _H
    low >>= _U64(7)
    low *= _U64(0x0101010101010101)
    low >>= _U64(56)
    return low.astype(np.int64)


def _counts_at(text: _Text, at: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The non-negative integers written at offsets ``at`` (digits, no sign, no leading zero,
    at most 15 digits) and their digit counts; None if one is not such a number."""
    w = text.word(at)
    digits = _digits(w)
    if not bool(digits.all()):
        return None
    value = _eight_digits(w, digits)
    long = np.flatnonzero(digits == 8)
    if long.size:  # 8 digits or more: the next word holds up to 7 more
        w2 = text.word(at[long] + 8)
        more = _digits(w2)
        if bool((more == 8).any()):
            return None  # 16 digits or more: the general reader decides
        tail = _eight_digits(w2, np.maximum(more, 1))
        value[long] = np.where(more > 0, value[long] * 10**more + tail, value[long])
        digits[long] += more
    leading_zero = ((w & _U64(0xFF)) == _U64(0x30)) & (digits > 1)
    if bool(leading_zero.any()) or bool((value > MAX_COUNT).any()):
        return None  # a leading zero (not JSON) or a count too large: the exact path explains
    return value, digits


def _eight_digits(w: np.ndarray, digits: np.ndarray) -> np.ndarray:
    """The value of the first ``digits`` (1..8) ASCII digits of each word (SWAR: the digits
    moved to the top bytes, then pairs, quads and octets combined by multiplications)."""
    x = w << ((_U64(8) - digits.astype(np.uint64)) * _U64(8))
    x &= _U64(0x0F0F0F0F0F0F0F0F)
    x *= _U64(2561)
    x >>= _U64(8)
    x &= _U64(0x00FF00FF00FF00FF)
    x *= _U64(6553601)
    x >>= _U64(16)
    x &= _U64(0x0000FFFF0000FFFF)
    x *= _U64(42949672960001)
    x >>= _U64(32)
    return x.astype(np.int64)


def _positions(
    buf: np.ndarray, start: int, stop: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Offsets in buf[start:stop] of the opening and the closing quote of every string and of
    every '}' (in cache-sized slices; ``POS`` integers), or None for an odd number of quotes."""
    opens, closes, braces = [], [], []
    step = SLICE_BYTES
    hit = np.empty(step, dtype=bool)
    odd = 0  # quotes so far, mod 2: 1 when a string is open at the slice's start
    for a in range(start, stop, step):
        part = buf[a : min(a + step, stop)]
        m = hit[: len(part)]
        np.equal(part, 34, out=m)
        q = np.flatnonzero(m).astype(POS)
        q += a
        opens.append(q[odd::2])
        closes.append(q[1 - odd :: 2])
        odd = (odd + len(q)) % 2
        np.equal(part, 125, out=m)
        b = np.flatnonzero(m).astype(POS)
        b += a
        braces.append(b)
    if odd:
        return None
    return np.concatenate(opens), np.concatenate(closes), np.concatenate(braces)


@dataclass(frozen=True, eq=False)
class Table:
    """Where the table's keys and values are (phase one: no names needed). ``end`` is the
    offset just past the table's ``}``; key i is the string (opens[i], closes[i]) at depth
    ``depth[i]`` (1 state, 2 action, 3 successor) with its value at ``value[i]``."""

    text: _Text
    start: int
    end: int
    opens: np.ndarray
    closes: np.ndarray
    depth: np.ndarray
    value: np.ndarray
    is_obj: np.ndarray
    after: np.ndarray  # per count: where its ',' must be (after the count or its last '}')


def locate_table(data: bytes, start: int) -> Table | None:
    """The layout of the table ``{state: {action: {successor: count}}}`` whose ``{`` is at
    ``start`` (``data`` holds no backslash), or None when its shape is not the one this path
    reads (see the module docstring)."""
    if len(data) - start < 16 or len(data) + 16 >= 2**31:
        return None  # (offsets are int32: a file of 2 GiB goes the general way)
    text = _Text(data)
    found = _positions(text.buf, start, len(data))
    if found is None or found[0].size == 0:
        return None
    opens, closes, braces = found
    # gap i: the bytes after string i (its ':' and value) up to the next string
    gap = np.searchsorted(opens, braces) - 1
    if gap.size == 0 or gap[0] < 0 or bool((braces < closes[np.maximum(gap, 0)]).any()):
        return None  # a '}' before the first key (an empty table) or inside a string
    value = closes + 2
    value += text.byte(value) == 32  # after ':' and at most one space
    is_obj = text.byte(value) == 123
    closing = np.bincount(gap, minlength=len(opens)).astype(POS)
    depth_after = is_obj.astype(POS)
    depth_after -= closing
    np.cumsum(depth_after, out=depth_after)
    depth_after += 1
    ends = np.flatnonzero(depth_after <= 0)
    if ends.size == 0:
        return None
    n = int(ends[0]) + 1  # the table's keys
    opens, closes, value, is_obj, closing = (a[:n] for a in (opens, closes, value, is_obj, closing))
    depth = np.empty(n, dtype=POS)
    depth[0] = 1
    depth[1:] = depth_after[: n - 1]
    del depth_after
    # the table's '}' is the (depth before the last key's closers)-th one in its gap
    end = int(braces[gap == n - 1][depth[-1] + int(is_obj[-1]) - 1]) + 1
    if not bool((text.byte(closes + 1) == 58).all()) or bool((is_obj != (depth < 3)).any()):
        return None
    if bool((is_obj & (closing > 0)).any()):
        return None  # an empty object: the general reader
    last_brace = np.full(n, -1, dtype=POS)
    inside = gap < n - 1
    last_brace[gap[inside]] = braces[inside]  # ascending: the last one of each gap wins
    numbers = ~is_obj
    after = last_brace[numbers]
    after[after >= 0] += 1  # after the count's last '}' (-1: right after the count)
    after[closing[numbers] == 0] = -1
    return Table(text, start, end, opens, closes, depth, value, is_obj, after)


def read_table(
    table: Table, states: tuple[str, ...], actions: tuple[str, ...]
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Phase two: the counts (row, successor, count, in file order) of a located table, or
    None when a key is not a name of its level, a value is not a count, a key is repeated,
    a ',' is missing or a byte of the table is none of the expected ones.

    Keys are read ``BLOCK`` at a time: the temporaries stay small (reused by the allocator,
    no fresh pages to fault in: a fresh page costs about as much as the work on it)."""
    text = table.text
    names = _Names(states, actions)
    if names.n_words * 8 > MAX_NAME_BYTES:
        return None
    n = len(table.opens)
    index = np.empty(n, dtype=POS)  # (names: fewer than 2^31, as the offsets)
    count = np.empty(len(table.after), dtype=np.int64)
    solid, commas, digits, done = 3 * n, 0, 0, 0  # the quotes and ':' of every key, ...
    for a in range(0, n, BLOCK):
        b = min(n, a + BLOCK)
        start = table.opens[a:b] + 1
        length = table.closes[a:b] - start
        if int(length.max()) > 8 * names.n_words:
            return None  # (a key beyond the words compared could end in unseen whitespace)
        is_action = table.depth[a:b] == 2
        found = names.find(_key_words(text, start, length, names.n_words), is_action)
        if found is None:
            return None
        solid += int(names.solid[found].sum())  # the names' bytes (see _Names.find)
        found[is_action] -= names.n_states
        index[a:b] = found
        numbers = np.flatnonzero(~table.is_obj[a:b])
        value = table.value[a:b][numbers]
        parsed = _counts_at(text, value)
        if parsed is None:
            return None
        got, n_digits = parsed
        after = table.after[done : done + len(numbers)]
        after = np.where(after < 0, value + n_digits, after)
        has_next = numbers < n - 1 - a
        if not bool((text.byte(after[has_next]) == 44).all()):
            return None
        count[done : done + len(numbers)] = got
        commas += int(has_next.sum())
        digits += int(n_digits.sum())
        done += len(numbers)
    n_obj = n - len(count)
    expected = solid + 2 * (n_obj + 1) + commas + digits
    nonblank = _solid_bytes(text.data, table.start, table.end)
    if nonblank != expected:
        return None  # some byte of the table is none of the above
    numbers = np.flatnonzero(~table.is_obj)
    return _coo(index, table.depth, numbers, count, len(actions), len(states))


def _solid_bytes(data: bytes, start: int, stop: int) -> int:
    """How many bytes of data[start:stop] are not JSON whitespace (by ``bytes.translate`` of
    cache-sized slices: no copy of the whole table)."""
    step = SLICE_BYTES * 4
    return sum(
        len(data[a : min(a + step, stop)].translate(None, WHITESPACE))
        for a in range(start, stop, step)
    )


def _coo(
    index: np.ndarray,
    depth: np.ndarray,
    numbers: np.ndarray,
    count: np.ndarray,
    n_actions: int,
    n_states: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(row, successor, count) of the counts from the keys' indices and depths; None on a
    duplicate key at any level."""
    is_state, is_action = depth == 1, depth == 2
    state = index[is_state]  # the state keys, in file order
    parent = np.cumsum(is_state, dtype=POS)  # each key's state key (its rank among them) + 1
    parent -= 1
    rows = state.astype(np.int64)[parent[is_action]]
    rows *= n_actions
    rows += index[is_action]
    owner = np.cumsum(is_action, dtype=POS)  # each key's action key + 1
    owner -= 1
    row = rows[owner[numbers]]
    succ = index[numbers]
    key = row * n_states
    key += succ
    if not (_distinct(state) and _distinct(rows) and _distinct(key)):
        return None  # a duplicate key: the exact path names it
    return row, succ, count


def _distinct(values: np.ndarray) -> bool:
    """No value twice (ascending values, as save_counts writes them, cost one pass)."""
    if values.size < 2 or bool((values[1:] > values[:-1]).all()):
        return True
    s = np.sort(values)
    return bool((s[1:] != s[:-1]).all())
