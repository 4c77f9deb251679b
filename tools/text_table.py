"""Plain-text tables for the terminal: the cells the tools print and their aligned columns."""
from __future__ import annotations

from collections.abc import Sequence


def cell(value, fmt: str) -> str:
    """A table cell: the value in `fmt`, or '-' when there is none."""
    return "-" if value is None else format(value, fmt)


def aligned(rows: list[Sequence[str]]) -> list[str]:
    """Rows of string cells as lines, each column left-aligned to its widest cell."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)) for r in rows]
