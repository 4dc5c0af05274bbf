"""Small Markdown helpers of the validation report: numbers with sensible digits, pipe tables."""

from __future__ import annotations

import math

import numpy as np


def fmt(x, digits=4) -> str:
    """A number for the page: booleans as yes/no, ints as is, floats with ``digits`` significant digits."""
    if x is None:
        return "-"
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    x = float(x)
    if not math.isfinite(x):
        return "nan"
    if x == 0.0:
        return "0"
    if abs(x) >= 1e-3 and abs(x) < 1e5:
        return f"{x:.{digits}g}"
    return f"{x:.{max(digits - 2, 1)}e}"


def cell(c) -> str:
    """A table cell (a literal | would end it)."""
    return str(c).replace("|", "\\|")          # a literal | would end the Markdown cell


def table(header, rows) -> str:
    """A GitHub Markdown table."""
    lines = ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)
