"""Grid-world map files: a small text format for walls, bombs, goals, start and failure regions.

A map is a character grid plus ``key: value`` lines (docs/gridworld.md). Parsing reports
``file:line:col: what was expected`` through ``FormatError``, so the CLI prints one line.
Sizes are bounded before anything per cell is built (``MAX_MAP_CELLS``, ``MAX_MAP_BYTES``,
docs/limits.md), and ``name:`` must be usable as a file name (commands put it in paths).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from ltlshield.errors import FormatError

Cell = tuple[int, int]  # (x, y): x the column, y the row, origin top-left

FREE, WALL, BOMB, START = ".", "#", "*", "S"
DEFAULT_GOALS: Mapping[str, str] = {"P": "pink", "B": "blue", "G": "green", "Y": "yellow"}
REPORT_ORDER = ("pink", "blue", "green", "yellow")  # the report's order (default)
ORIGINAL_ORDER = ("pink", "yellow", "green", "blue")  # the order of Alshiekh et al.'s code
NAMED_ORDERS: Mapping[str, tuple[str, ...]] = {"report": REPORT_ORDER, "original": ORIGINAL_ORDER}

# Limits (docs/limits.md): the abstraction and the learners are per-cell Python; a map of
# 10^5 cells exports in about 8 s (one run on a shared 2-core machine), 4*10^6 took minutes.
MAX_MAP_CELLS = 100_000
MAX_MAP_BYTES = 16 * 2**20  # a map file larger than this is refused before it is read


@dataclass(frozen=True)
class Region:
    """A named set of cells whose moves fail (the agent stays) with probability ``fail``."""

    letter: str
    name: str
    fail: float
    cells: frozenset[Cell]


@dataclass(frozen=True)
class GridMap:
    """An immutable parsed map; cells are (x, y), ``fail_of`` a cell's failure probability."""

    name: str
    width: int
    height: int
    walls: frozenset[Cell]
    bombs: frozenset[Cell]
    goals: tuple[tuple[str, frozenset[Cell]], ...]  # (colour, cells), in file order
    order: tuple[str, ...]  # goal visit order; reward when the last is reached
    start: Cell
    default_fail: float
    regions: tuple[Region, ...]
    source: str = "<map>"
    _fail: tuple[float, ...] = field(default=(), repr=False, compare=False)

    def __post_init__(self) -> None:
        fail = [self.default_fail] * (self.width * self.height)
        for region in self.regions:
            for x, y in region.cells:
                fail[y * self.width + x] = region.fail
        object.__setattr__(self, "_fail", tuple(fail))

    @property
    def n_cells(self) -> int:
        return self.width * self.height

    def index(self, cell: Cell) -> int:
        """Row-major index of a cell: ``y * width + x`` (the MDP state index of ``"x,y"``)."""
        return cell[1] * self.width + cell[0]

    def cell_of(self, index: int) -> Cell:
        return (index % self.width, index // self.width)

    def in_bounds(self, cell: Cell) -> bool:
        return 0 <= cell[0] < self.width and 0 <= cell[1] < self.height

    def fail_of(self, cell: Cell) -> float:
        return self._fail[self.index(cell)]

    def region_of(self, cell: Cell) -> str | None:
        for region in self.regions:
            if cell in region.cells:
                return region.name
        return None

    def goal_cells(self, colour: str) -> frozenset[Cell]:
        for name, cells in self.goals:
            if name == colour:
                return cells
        raise KeyError(colour)

    def goal_of(self, cell: Cell) -> str | None:
        for name, cells in self.goals:
            if cell in cells:
                return name
        return None


def cell_name(cell: Cell) -> str:
    """The MDP state name of a cell: ``"x,y"``."""
    return f"{cell[0]},{cell[1]}"


class _Reader:
    """Line-oriented parser state; errors carry ``file:line:col``."""

    def __init__(self, text: str, source: str) -> None:
        # ``//`` starts a comment (``#`` is a wall); columns stay those of the raw line
        self.lines = [line.split("//", 1)[0].rstrip() for line in text.splitlines()]
        self.source = source

    def error(self, line: int, col: int, message: str) -> FormatError:
        return FormatError(f"{self.source}:{line}:{col}: {message}")


def _parse_prob(r: _Reader, text: str, line: int, col: int) -> float:
    try:
        value = float(text)
    except ValueError:
        raise r.error(line, col, f"expected a probability in [0, 1), got {text!r}") from None
    if not (math.isfinite(value) and 0.0 <= value < 1.0):
        raise r.error(line, col, f"expected a probability in [0, 1), got {text!r}")
    return value


def _grid_rows(r: _Reader, start: int) -> tuple[list[tuple[int, list[tuple[int, str]]]], int]:
    """Rows of a grid section starting at line index ``start``: (line number, [(col, char)])."""
    rows: list[tuple[int, list[tuple[int, str]]]] = []
    i = start
    total = 0
    while i < len(r.lines):
        raw = r.lines[i]
        stripped = raw.strip()
        if not stripped or ":" in stripped:
            break
        n_cells = len(stripped) - sum(map(stripped.count, " \t\f\v"))
        total += n_cells
        if total > MAX_MAP_CELLS:  # checked before the cells are built
            raise r.error(i + 1, 1, f"the grid has more than {MAX_MAP_CELLS} cells (the limit)")
        cells = [(col + 1, ch) for col, ch in enumerate(raw) if not ch.isspace()]
        rows.append((i + 1, cells))
        i += 1
    return rows, i


@dataclass
class _Sections:
    """What the top-level lines of a map file declare (filled by ``_read_sections``)."""

    keys: dict[str, tuple[int, int, str]] = field(default_factory=dict)
    goal_letters: dict[str, str] = field(default_factory=lambda: dict(DEFAULT_GOALS))
    region_defs: dict[str, tuple[str, float, int]] = field(default_factory=dict)
    grid: list[tuple[int, list[tuple[int, str]]]] | None = None
    layer: list[tuple[int, list[tuple[int, str]]]] | None = None
    grid_line: int = 0
    layer_line: int = 0


@dataclass(frozen=True)
class _Cells:
    """The grid section read into cell sets."""

    width: int
    height: int
    walls: frozenset[Cell]
    bombs: frozenset[Cell]
    goal_cells: dict[str, set[Cell]]
    start: Cell


def parse_map(text: str, source: str = "<map>") -> GridMap:
    """Parse a map file's text; see docs/gridworld.md for the format.

    Raises
    ------
    FormatError
        (a ``ValueError``) with ``source:line:col`` and what was expected.

    Examples
    --------
    >>> gmap = parse_map("name: tiny\\ngrid:\\n  S . G\\n  # * .\\n")
    >>> gmap.width, gmap.height, gmap.start, sorted(gmap.walls), gmap.order
    (3, 2, (0, 0), [(0, 1)], ('green',))
    """
    r = _Reader(text, source)
    sec = _read_sections(r)
    cells = _read_grid(r, sec)
    regions = _read_regions(r, sec, cells)
    keys = sec.keys
    name = keys["name"][2] if "name" in keys else Path(source).stem
    if "name" in keys:
        _check_name(r, *keys["name"])
    default_fail = 0.0
    if "fail" in keys:
        lineno, col, value = keys["fail"]
        default_fail = _parse_prob(r, value, lineno, col)
    present = [c for c in dict.fromkeys(sec.goal_letters.values()) if c in cells.goal_cells]
    return GridMap(
        name=name,
        width=cells.width,
        height=cells.height,
        walls=cells.walls,
        bombs=cells.bombs,
        goals=tuple((colour, frozenset(cells.goal_cells[colour])) for colour in present),
        order=_goal_order(r, sec, cells, present),
        start=cells.start,
        default_fail=default_fail,
        regions=regions,
        source=source,
    )


def _read_sections(r: _Reader) -> _Sections:
    """The ``key: value`` lines and the ``grid:``/``regions:`` sections, in file order."""
    sec = _Sections()
    i = 0
    while i < len(r.lines):
        raw = r.lines[i]
        lineno = i + 1
        stripped = raw.strip()
        if not stripped:
            i += 1
            continue
        if ":" not in stripped:
            col = len(raw) - len(raw.lstrip()) + 1
            raise r.error(lineno, col, "expected 'key: value' or a 'grid:'/'regions:' section")
        key_text, _, value = raw.partition(":")
        key = key_text.strip()
        col_value = len(key_text) + 2 + (len(value) - len(value.lstrip()))
        value = value.strip()
        words = key.split()
        if key in ("grid", "regions"):
            i = _read_rows_section(r, sec, key, lineno, col_value, value)
            continue
        if len(words) == 2 and words[0] in ("goal", "region"):
            _read_letter_key(r, sec, words, lineno, key_text, col_value, value)
        else:
            _read_plain_key(r, sec, key, lineno, raw, col_value, value)
        i += 1
    if sec.grid is None:
        raise r.error(len(r.lines) + 1, 1, "expected a 'grid:' section")
    return sec


def _read_rows_section(
    r: _Reader, sec: _Sections, key: str, lineno: int, col_value: int, value: str
) -> int:
    """A ``grid:`` or ``regions:`` section starting at ``lineno``; returns the next line index."""
    if value:
        raise r.error(lineno, col_value, f"expected the {key} rows on the following lines")
    rows, i = _grid_rows(r, lineno)
    if not rows:
        raise r.error(lineno + 1, 1, f"expected at least one {key} row")
    if key == "grid":
        if sec.grid is not None:
            raise r.error(lineno, 1, "duplicate 'grid:' section")
        sec.grid, sec.grid_line = rows, lineno
    else:
        if sec.layer is not None:
            raise r.error(lineno, 1, "duplicate 'regions:' section")
        sec.layer, sec.layer_line = rows, lineno
    return i


def _read_letter_key(
    r: _Reader,
    sec: _Sections,
    words: list[str],
    lineno: int,
    key_text: str,
    col_value: int,
    value: str,
) -> None:
    """``goal X: colour`` or ``region X: name probability``."""
    kind, letter = words
    if len(letter) != 1 or letter in (FREE, WALL, BOMB, START, "#"):
        raise r.error(
            lineno,
            len(key_text) - len(key_text.lstrip()) + 1 + len(kind) + 1,
            f"expected a single letter for the {kind}, got {letter!r}",
        )
    parts = value.split()
    if kind == "goal":
        if len(parts) != 1 or not parts[0].isidentifier():
            raise r.error(lineno, col_value, "expected a goal colour name, e.g. 'goal R: red'")
        sec.goal_letters[letter] = parts[0]
        return
    if len(parts) != 2 or not parts[0].isidentifier():
        raise r.error(
            lineno,
            col_value,
            "expected a region name and a failure probability, e.g. 'cyan 0.4'",
        )
    if letter in sec.region_defs:
        raise r.error(lineno, 1, f"duplicate region letter {letter!r}")
    prob = _parse_prob(r, parts[1], lineno, col_value + len(value) - len(parts[1]))
    sec.region_defs[letter] = (parts[0], prob, lineno)


def _read_plain_key(
    r: _Reader, sec: _Sections, key: str, lineno: int, raw: str, col_value: int, value: str
) -> None:
    """``name:``, ``order:`` or ``fail:`` (checked later, once the grid is known)."""
    if key not in ("name", "order", "fail"):
        raise r.error(
            lineno,
            len(raw) - len(raw.lstrip()) + 1,
            f"unknown key {key!r}; expected name, order, fail, goal X, region X, grid or regions",
        )
    if key in sec.keys:
        raise r.error(lineno, 1, f"duplicate key {key!r}")
    sec.keys[key] = (lineno, col_value, value)


def _read_grid(r: _Reader, sec: _Sections) -> _Cells:
    """Walls, bombs, goal cells and the start cell of the ``grid:`` section."""
    assert sec.grid is not None
    width = len(sec.grid[0][1])
    walls: set[Cell] = set()
    bombs: set[Cell] = set()
    goal_cells: dict[str, set[Cell]] = {}
    start: Cell | None = None
    for y, (lineno, cells) in enumerate(sec.grid):
        if len(cells) != width:
            col = cells[-1][0] + 1 if cells else 1
            raise r.error(
                lineno, col, f"expected {width} cells in every grid row, got {len(cells)}"
            )
        for x, (col, ch) in enumerate(cells):
            if ch == WALL:
                walls.add((x, y))
            elif ch == BOMB:
                bombs.add((x, y))
            elif ch == START:
                if start is not None:
                    raise r.error(lineno, col, "a second start cell 'S'; expected exactly one")
                start = (x, y)
            elif ch in sec.goal_letters:
                goal_cells.setdefault(sec.goal_letters[ch], set()).add((x, y))
            elif ch != FREE:
                raise r.error(
                    lineno, col, f"unknown cell {ch!r}; expected . # * S or a goal letter"
                )
    if start is None:
        raise r.error(sec.grid_line, 1, "expected a start cell 'S' in the grid")
    return _Cells(width, len(sec.grid), frozenset(walls), frozenset(bombs), goal_cells, start)


def _read_regions(r: _Reader, sec: _Sections, grid: _Cells) -> tuple[Region, ...]:
    """The regions of the ``regions:`` section (its letters declared by ``region X:`` keys)."""
    if sec.layer is None:
        if sec.region_defs:
            lineno = min(line for _, _, line in sec.region_defs.values())
            raise r.error(lineno, 1, "regions are declared but there is no 'regions:' section")
        return ()
    if len(sec.layer) != grid.height:
        raise r.error(
            sec.layer_line, 1, f"expected {grid.height} region rows, got {len(sec.layer)}"
        )
    members: dict[str, set[Cell]] = {letter: set() for letter in sec.region_defs}
    for y, (lineno, cells) in enumerate(sec.layer):
        if len(cells) != grid.width:
            col = cells[-1][0] + 1 if cells else 1
            raise r.error(lineno, col, f"expected {grid.width} cells in every region row")
        for x, (col, ch) in enumerate(cells):
            if ch == FREE:
                continue
            if ch not in sec.region_defs:
                raise r.error(
                    lineno,
                    col,
                    f"undeclared region letter {ch!r}; declare it with "
                    f"'region {ch}: NAME PROBABILITY'",
                )
            members[ch].add((x, y))
    return tuple(
        Region(letter, name, prob, frozenset(members[letter]))
        for letter, (name, prob, _) in sec.region_defs.items()
    )


def _goal_order(r: _Reader, sec: _Sections, grid: _Cells, present: list[str]) -> tuple[str, ...]:
    """The order of the goals: the ``order:`` key, else the report's, else file order."""
    goal_cells = grid.goal_cells
    if "order" in sec.keys:
        lineno, col, value = sec.keys["order"]
        if value in NAMED_ORDERS:
            order = NAMED_ORDERS[value]
        else:
            order = tuple(part.strip() for part in value.split(","))
        for colour in order:
            if colour not in goal_cells:
                raise r.error(lineno, col, f"goal {colour!r} in the order has no cells in the grid")
        if len(set(order)) != len(order) or not order:
            raise r.error(lineno, col, "expected a comma-separated list of distinct goal colours")
    elif all(c in goal_cells for c in REPORT_ORDER):
        order = tuple(c for c in REPORT_ORDER if c in goal_cells)
    else:
        order = tuple(present)
    if not order:
        raise r.error(sec.grid_line, 1, "expected at least one goal cell in the grid")
    return order


def _check_name(r: _Reader, lineno: int, col: int, value: str) -> None:
    """``name:`` becomes part of file names (``<out>/<name>/metrics.json``): keep it one plain
    component (no ``/``, ``..``, leading dot or dash)."""
    from ltlshield.atomic import path_component
    from ltlshield.errors import UserError

    try:
        path_component(value, "name")
    except UserError as err:
        raise r.error(lineno, col, str(err)) from None


def load_map(path: str | os.PathLike[str]) -> GridMap:
    """Read and parse a map file (``FormatError`` with file:line:col on bad input)."""
    p = Path(path)
    try:
        with open(p, "rb") as handle:
            data = handle.read(MAX_MAP_BYTES + 1)
        if len(data) > MAX_MAP_BYTES:
            raise FormatError(f"{p}: map file larger than {MAX_MAP_BYTES} bytes (the limit)")
        text = data.decode("utf-8")
    except OSError as err:
        raise FormatError(f"{p}: cannot read map file: {err.strerror}") from None
    except UnicodeDecodeError:
        raise FormatError(f"{p}:1:1: expected a UTF-8 text file") from None
    return parse_map(text, source=str(p))


def with_order(gmap: GridMap, order: tuple[str, ...]) -> GridMap:
    """The same map with another goal order (e.g. the original code's pink, yellow, green, blue)."""
    missing = [c for c in order if c not in {name for name, _ in gmap.goals}]
    if missing or len(set(order)) != len(order) or not order:
        from ltlshield.errors import UserError

        raise UserError(f"invalid goal order {', '.join(order)}: unknown or repeated colours")
    from dataclasses import replace

    return replace(gmap, order=order)
