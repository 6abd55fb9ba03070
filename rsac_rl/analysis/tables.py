"""Markdown tables: the one table writer of the package (:func:`markdown_grid`), rows of dicts on top of it
(:func:`markdown_table`, for notebooks and trajectory tables), the report's two tables of
:func:`~rsac_rl.analysis.summary.summarize_section` rows (:func:`steps_table`, :func:`quality_table`) and
its table of :func:`~rsac_rl.analysis.summary.aggregate_section` rows (:func:`aggregate_table`)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from rsac_rl.analysis.stats import statistic_for

__all__ = [
    "MISSING",
    "STAT_NAMES",
    "aggregate_table",
    "format_ci",
    "format_cell",
    "markdown_grid",
    "markdown_table",
    "quality_table",
    "steps_table",
    "target_title",
]

#: The cell of a missing value.
MISSING = "—"
#: How a statistic (:func:`rsac_rl.analysis.stats.statistic_for`) is named in the tables.
STAT_NAMES = {"mean": "mean", "iqm": "IQM"}


def markdown_grid(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A Markdown table of a header and rows of cells (``str(cell)``, ``|`` escaped)."""
    esc = [[str(c).replace("|", "\\|") for c in r] for r in rows]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in esc])


def _cell(v: Any) -> str:
    if v is None:
        return MISSING
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list | tuple):
        return "(" + ", ".join(_cell(x) for x in v) + ")" if v else MISSING
    return str(v)


def markdown_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None) -> str:
    """Rows (dicts) as a Markdown table (for ``IPython.display.Markdown``); ``columns``: which and in what
    order (default: the first row's keys). Floats are printed with ``:g``, None as ``—``."""
    if not rows:
        return "_no rows_"
    cols = list(columns) if columns is not None else list(rows[0])
    return markdown_grid(cols, [[_cell(r.get(c)) for c in cols] for r in rows])


def target_title(key: str) -> str:
    """A target key as a table cell: ``"500,500" -> "(500, 500)"``; ``"random"`` as it is."""
    return f"({key.replace(',', ', ')})" if key != "random" else "random"


def _num(x: float | None, nd: int) -> str:
    return MISSING if x is None or not math.isfinite(x) else f"{x:.{nd}f}"


def format_ci(mean: float | None, lo: float | None, hi: float | None, spec: str = ".4g") -> str:
    """``mean [lo, hi]`` with format ``spec``, a plain ``mean`` when ``lo == hi``, ``—`` when not finite."""
    if mean is None or not math.isfinite(mean):
        return MISSING
    if lo == hi:
        return f"{mean:{spec}}"
    return f"{mean:{spec}} [{lo:{spec}}, {hi:{spec}}]"


def format_cell(stat: Mapping[str, Any], nd: int, seeds: int | None = None, row_stat: str | None = None) -> str:
    """A summary metric ``{"mean", "lo", "hi", "n"[, "stat"]}`` as ``mean [lo, hi]`` (the point estimate and
    its 95 % CI over seeds) with ``nd`` decimals, a plain ``mean`` for one seed, ``—`` for none; ``(k/n)``
    appended when only ``k`` of ``seeds`` seeds had a value, and ``(mean)`` / ``(IQM)`` when the cell's
    ``stat`` differs from its row's ``row_stat``."""
    n = stat["n"]
    if n == 0:
        return MISSING
    s = (
        _num(stat["mean"], nd)
        if n == 1
        else f"{_num(stat['mean'], nd)} [{_num(stat['lo'], nd)}, {_num(stat['hi'], nd)}]"
    )
    if seeds is not None and n < seeds:
        s += f" ({n}/{seeds})"
    if row_stat is not None and stat.get("stat", row_stat) != row_stat:
        s += f" ({STAT_NAMES[stat['stat']]})"
    return s


def _row_stat(r: Mapping[str, Any]) -> str:
    return statistic_for(int(r["seeds"]))


def steps_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Markdown: Target | Arm | Seeds | Stat | Steps | Path length | Paper steps | Paper path length | Paper
    source | Optimum to point (the paper's format, Tables 3-7, with our CI and the exact optimum to the target
    point, not to the goal disk; Stat: the row's statistic over its seeds, mean or IQM)."""
    body = []
    for r in rows:
        m, p, st = r["metrics"], r["paper"], _row_stat(r)
        body.append(
            [
                target_title(r["target"]),
                r["arm"],
                r["seeds"],
                STAT_NAMES[st],
                format_cell(m["steps"], 1, r["seeds"], st),
                format_cell(m["path_length"], 2, r["seeds"], st),
                MISSING if p is None else f"{p['steps']:g}",
                MISSING if p is None else f"{p['path_length']:.2f}",
                MISSING if p is None else p["source"],
                _num(r["optimum"], 2),
            ]
        )
    header = ["Target", "Arm", "Seeds", "Stat", "Steps", "Path length", "Paper steps", "Paper path length"]
    header.append("Paper source")
    return markdown_grid([*header, "Optimum to point"], body)


def quality_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Markdown: Target | Arm | Seeds | Stat | Episodes | Success | Collision | Timeout (the endings) | Touched
    boundary (``out_of_field_rate``: not an ending, so after them) | Optimality ratio | SPL | Optimum to goal
    disk | Paper ratio."""
    body = []
    for r in rows:
        m, p, st = r["metrics"], r["paper"], _row_stat(r)
        ratio = f"{p['path_length'] / r['optimum']:.3f}" if p is not None and r["optimum"] else MISSING
        body.append(
            [
                target_title(r["target"]),
                r["arm"],
                r["seeds"],
                STAT_NAMES[st],
                r["episodes"],
                *(
                    format_cell(m[k], 2, row_stat=st)
                    for k in ("success_rate", "collision_rate", "timeout_rate", "out_of_field_rate")
                ),
                format_cell(m["optimality_ratio"], 3, r["seeds"], st),
                format_cell(m["spl"], 3, row_stat=st),
                format_cell(m["optimal_path_length"], 2, row_stat=st),
                ratio,
            ]
        )
    header = ["Target", "Arm", "Seeds", "Stat", "Episodes", "Success", "Collision", "Timeout", "Touched boundary"]
    return markdown_grid([*header, "Optimality ratio", "SPL", "Optimum to goal disk (ours)", "Paper ratio"], body)


def aggregate_table(rows: Sequence[Mapping[str, Any]]) -> str:
    """Markdown of :func:`~rsac_rl.analysis.summary.aggregate_section` rows: Arm | Targets | Runs x targets |
    Success | Optimality ratio | SPL, each cell ``stat mean [lo, hi]`` (``stat``: mean or IQM) with ``(k/n)``
    when only ``k`` of the ``n`` (run, target) pairs had a value."""
    body = []
    for r in rows:
        cells = []
        for k, nd in (("success_rate", 2), ("optimality_ratio", 3), ("spl", 3)):
            c = r["metrics"][k]
            cells.append(MISSING if c["n"] == 0 else f"{STAT_NAMES[c['stat']]} {format_cell(c, nd, r['runs'])}")
        body.append([r["arm"], r["targets"], r["runs"], *cells])
    return markdown_grid(["Arm", "Targets", "Runs x targets", "Success", "Optimality ratio", "SPL"], body)
