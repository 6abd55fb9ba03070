"""Markdown tables: the one table writer of the package (reports, notebooks, trajectory tables)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["markdown_table"]


def markdown_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None) -> str:
    """Rows (dicts) as a Markdown table (for ``IPython.display.Markdown``); ``columns``: which and in what
    order (default: the first row's keys). Floats are printed with ``:g``, None as ``—``."""
    if not rows:
        return "_no rows_"
    cols = list(columns) if columns is not None else list(rows[0])

    def cell(v: Any) -> str:
        if v is None:
            return "—"
        if isinstance(v, float):
            return f"{v:g}"
        if isinstance(v, list | tuple):
            return "(" + ", ".join(cell(x) for x in v) + ")" if v else "—"
        return str(v).replace("|", "\\|")

    lines = ["| " + " | ".join(cols) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    lines += ["| " + " | ".join(cell(r.get(c)) for c in cols) + " |" for r in rows]
    return "\n".join(lines)
