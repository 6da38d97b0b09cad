"""Fixed-width console tables for the benchmarks.

A table is a sequence of (key, title, format) columns; a column whose format starts
with "{:<" is left-aligned, every other one right-aligned. NaN prints as "-".
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

Columns = Sequence[tuple[str, str, str]]


def _width(fmt: str) -> int:
    return len(fmt.format(0))


def header(columns: Columns) -> str:
    cells = [
        title.ljust(_width(fmt)) if fmt.startswith("{:<") else title.rjust(_width(fmt))
        for _, title, fmt in columns
    ]
    return "  ".join(cells)


def row(columns: Columns, values: Mapping[str, Any]) -> str:
    cells = []
    for key, _, fmt in columns:
        value = values[key]
        if isinstance(value, float) and math.isnan(value):
            cells.append("-".rjust(_width(fmt)))
        else:
            cells.append(fmt.format(value))
    return "  ".join(cells)


def cpu_load() -> tuple[float, int]:
    """(1-minute load average, cores): every rate measured under load is a lower bound."""
    return os.getloadavg()[0], os.cpu_count() or 1
