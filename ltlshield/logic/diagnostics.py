"""Error messages that point into the input: ``file:line:col: message``, the line, a caret.

Long lines (a 10 MB formula is one line) are cut to a window around the column.
"""

from __future__ import annotations

_WINDOW = 60


def source_line(text: str, line: int) -> str:
    """Line ``line`` (1-based) of ``text`` without its newline; '' past the end."""
    start = 0
    for _ in range(line - 1):
        nl = text.find("\n", start)
        if nl < 0:
            return ""
        start = nl + 1
    end = text.find("\n", start)
    return text[start : end if end >= 0 else len(text)].rstrip("\r")


def caret_excerpt(text: str, line: int, column: int) -> str:
    """Two lines: the source line (windowed) and a caret under ``column`` (1-based)."""
    raw = source_line(text, line).replace("\t", " ")
    col = max(column - 1, 0)
    prefix = ""
    if col > _WINDOW:
        cut = col - _WINDOW // 2
        raw, col, prefix = raw[cut:], col - cut, "..."
    suffix = ""
    if len(raw) > col + _WINDOW:
        raw, suffix = raw[: col + _WINDOW], "..."
    shown = prefix + raw + suffix
    return f"  {shown}\n  {' ' * (col + len(prefix))}^"


def located(source: str, text: str, line: int, column: int, message: str) -> str:
    """The full message ``source:line:col: message`` followed by the caret excerpt."""
    return f"{source}:{line}:{column}: {message}\n{caret_excerpt(text, line, column)}"
