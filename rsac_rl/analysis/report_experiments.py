"""A report over several experiments (``make paper``'s ten grids): one report per experiment, and one
``report.md`` that holds them all, in the paper's order, one section each.

:func:`~rsac_rl.analysis.report.build_report` calls this when its runs carry more than one ``experiment`` tag:
each experiment's report (tables, figures, runs) is written to ``out/<experiment>/`` exactly as a report of that
grid alone would be, so an arm is compared only with the arms of its own grid and its labels need no grid
suffix; ``out/report.md`` has an index and every experiment's tables and figures (headings one level down,
figure links into the sub-directory), ``out/report.json`` the sub-reports' JSON under ``experiments`` and their
rows, aggregates and arms concatenated, each tagged with its ``experiment``.
"""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rsac_rl.analysis.runs import Run
from rsac_rl.experiments import titles

log = logging.getLogger(__name__)

__all__ = ["EXPERIMENT_TITLES", "split_by_experiment", "write_index"]

#: What each experiment of ``conf/experiment/`` is, in the order a combined report shows them (the paper's tables
#: first; the registry's order, :data:`rsac_rl.experiments.EXPERIMENTS`); experiments not listed follow in
#: alphabetical order, untagged runs last.
EXPERIMENT_TITLES: dict[str, str] = titles()
UNTAGGED = "untagged"


def split_by_experiment(runs: Sequence[Run]) -> dict[str, list[Run]]:
    """``runs`` by their ``experiment`` tag (``"untagged"`` without one), in :data:`EXPERIMENT_TITLES`'s order."""
    groups: dict[str, list[Run]] = {}
    for r in runs:
        groups.setdefault(r.experiment or UNTAGGED, []).append(r)
    known = list(EXPERIMENT_TITLES)

    def rank(name: str) -> tuple[int, str]:
        return (known.index(name) if name in known else len(known) + (name == UNTAGGED), name)

    return {name: groups[name] for name in sorted(groups, key=rank)}


def _inlined(body: list[str], sub: str) -> list[str]:
    """A sub-report's body lines as a section of the combined report: headings one level down, figure links
    into ``sub/``."""
    out = []
    for line in body:
        if line.startswith("#"):
            line = "#" + line
        out.append(re.sub(r"\]\(([^)/]+\.png)\)", rf"]({sub}/\1)", line))
    return out


def _grid_times(out_dir: Path, dirs: Sequence[str | Path]) -> dict[str, str]:
    """Per grid, ``"<wall_min> min"`` (with its copies' count) from ``out_dir/grid_times.json`` (``make paper``
    writes it with ``rsac-report grid-times``), for the grids whose ``dir`` is one of the reported ``dirs``;
    empty without a readable file (a stale or broken one is ignored, not trusted)."""
    try:
        grids = json.loads((out_dir / "grid_times.json").read_text()).get("grids", {})
    except (OSError, ValueError, AttributeError):
        return {}
    reported = {str(Path(d).resolve()) for d in dirs}
    cells = {}
    for name, g in grids.items():
        if isinstance(g, dict) and g.get("dir") in reported and g.get("wall_min") is not None:
            copies = f" ({g['reused']} of {g['runs']} runs copied)" if g.get("reused") else ""
            cells[name] = f"{g['wall_min']} min{copies}"
    return cells


def write_index(
    out_dir: Path,
    dirs: Sequence[str | Path],
    n_runs: int,
    how_to_read: str,
    parts: dict[str, tuple[list[str], dict[str, Any]]],
    meta: dict[str, Any],
) -> Path:
    """``out_dir/report.md`` and ``report.json`` over the experiments in ``parts`` (name -> the body lines and
    the JSON of its report in ``out_dir/<name>/``). Returns the path of ``report.md``."""
    lines = [
        "# R-SAC report",
        "",
        f"{n_runs} run(s) in {len(parts)} experiment(s) from " + ", ".join(f"`{d}`" for d in dirs) + ".",
        "Each experiment's own report (with its list of runs) is in its sub-directory. A",
        "`before_after_<experiment>.md` beside this file (`make paper` writes them with",
        "`rsac-report before-after`) is shown at the end of its experiment's section: per arm the ratio",
        "pre-trained and after RL, RL's change, success and collisions, the paired difference from the grid's",
        "reference arm.",
    ]
    times = _grid_times(out_dir, dirs)
    if times:
        lines += [
            "",
            "**Wall time**: from `grid_times.json` beside this file (`rsac-report grid-times`: the first run's start",
            "to the last run's end; a copied run takes none; a re-run grid counts from its last start, and runs that",
            "had finished before are left out).",
        ]
    lines += ["", "| Experiment | What | Runs | Arms | " + ("Wall time | " if times else "") + "Report |"]
    lines.append("|---|---|---|---|" + ("---|" if times else "") + "---|")
    for name, (_, data) in parts.items():
        n = len({run for a in data["arms"] for run in a["runs"]})
        what = EXPERIMENT_TITLES.get(name, "—")
        wall = f"{times.get(name, '—')} | " if times else ""
        lines.append(f"| `{name}` | {what} | {n} | {len(data['arms'])} | {wall}[{name}/report.md]({name}/report.md) |")
    lines += ["", how_to_read]
    merged: dict[str, Any] = {"dirs": [str(d) for d in dirs], **meta, "experiments": {}}
    if times:
        merged["wall_time"] = times
    for key in ("arms", "rows", "aggregates"):
        merged[key] = []
    for name, (body, data) in parts.items():
        lines += [f"## {name}: {EXPERIMENT_TITLES.get(name, name)}", "", *_inlined(body, name)]
        before_after = out_dir / f"before_after_{name}.md"
        if before_after.is_file():
            title = f"### Before and after RL (`{before_after.name}`; IQM [95 % CI] from 5 runs on, else the mean)"
            lines += [title, "", before_after.read_text(), ""]
        merged["experiments"][name] = data
        for key in ("arms", "rows", "aggregates"):
            merged[key] += [{"experiment": name, **item} for item in data[key]]
    report = out_dir / "report.md"
    report.write_text("\n".join(lines))
    (out_dir / "report.json").write_text(json.dumps(merged, indent=1))
    log.info("wrote %s (%d experiments)", report, len(parts))
    return report
