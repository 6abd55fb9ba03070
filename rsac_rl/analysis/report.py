"""``rsac-report``'s output: tables like the paper's Tables 3-7 and its figures, from run dirs.

Every directory holding an ``eval.json`` at or below each given dir is a run (single ``rsac-train`` runs,
Hydra multirun sweeps, ``rsac-eval`` outputs; see :mod:`rsac_rl.analysis.runs`). Runs are grouped into arms
by their ``experiment`` / ``arm`` tags and into sections by field mode (:mod:`rsac_rl.analysis.grouping`).

:func:`build_report` writes into ``out``:

- ``report.md``: the arms; per section a steps / path-length table (mean and 95 % bootstrap CI over seeds,
  the paper's numbers and the exact optimum beside them) and an outcome / path-quality table (success,
  collision, out-of-field and timeout rates, optimality ratio, SPL); the figures; the list of runs.
- ``report.json``: the same numbers, machine-readable (``rows``: one per section x target x arm).
- ``paths.png`` (``paths_static.png`` and ``paths_dynamic.png`` when both field modes are present): one
  row per arm, one panel per target, the first evaluation episode of the arm's first run (lowest seed)
  over the obstacles (dynamic: obstacles at the last step, start positions dashed), like Figs. 7/8/10/11.
- ``reward_curves.png`` (``train/episode_reward``) and ``td_error_curves.png`` (``train/td_error``): per arm
  the mean over seeds on a common step grid with a 95 % bootstrap band, one panel per field mode, like
  Figs. 9/12/13/15 and 14/16.

The console script is :mod:`rsac_rl.cli.report`.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rsac_rl.analysis.grouping import Section, differing_keys, fmt_value, group_runs
from rsac_rl.analysis.report_figures import curve_figure, path_figure
from rsac_rl.analysis.runs import REWARD_METRIC, TD_METRIC, Run, find_runs, load_run
from rsac_rl.analysis.summary import summarize_section, target_order
from rsac_rl.analysis.tables import MISSING, markdown_grid, quality_table, steps_table, target_title

log = logging.getLogger(__name__)

__all__ = ["build_report", "load_runs"]

#: Config keys shown per arm in the report's arm table (all of them go to report.json).
MAX_ARM_KEYS = 12
#: Keys always shown in the arm table, after the ones that differ between arms.
ARM_TABLE_KEYS = ("experiment", "arm", "algo.name", "algo.n_step", "model.residual", "algo.expert_pretrain")

_HOW_TO_READ = """How to read the tables:

- **Steps** and **Path length**: each run's mean over its *successful* evaluation episodes; the cell is \
the mean over seeds and, with two or more seeds, its 95 % percentile-bootstrap CI ({n_resamples} \
resamples) as `mean [lo, hi]`; `(k/n)`: only k of the n seeds reached the target. Rates, optimality \
ratio and SPL are aggregated over seeds the same way.
- **Paper**: the paper's R-SAC numbers per target (Table 3 static, Table 5 dynamic), DQN / D3QN / R-SAC \
at (500, 500) (Tables 4 / 6) and the ablation arms (Table 7, static, (500, 500)); `—` where the paper \
has no number for that arm. The paper reports a single run.
- **Optimum**: the exact shortest collision-free path from (0, 0) to the target point on the paper's map \
(visibility graph, `rsac_rl.paper.OPTIMAL_LENGTH`). Our `optimal_path_length` in `eval.json` \
(**Optimum to goal disk**) ends where the path enters the goal disk, i.e. optimum − `env.goal_radius` \
(5 by default), the same finish line our robot has; our **Optimality ratio** (path length / that \
optimum, ≥ 1 in static fields) and **SPL** (success weighted by path length) use it. **Paper ratio**: \
the paper's path length / the exact optimum.
"""


def _rel(p: Path, base: Path) -> str:
    try:
        return str(p.resolve().relative_to(base.resolve()))
    except ValueError:
        return str(p)


def _json_safe(o: Any) -> Any:
    if isinstance(o, dict):
        return {str(k): _json_safe(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_json_safe(v) for v in o]
    if isinstance(o, float | np.floating):
        return float(o) if math.isfinite(float(o)) else None
    if isinstance(o, np.integer):
        return int(o)
    return o


def load_runs(dirs: Sequence[str | Path]) -> list[Run]:
    """Every run at or below each of ``dirs`` (without rollouts; unreadable runs skipped with a warning).

    Raises:
        FileNotFoundError: no dir given, a dir does not exist or holds no run, or no run is readable.
    """
    if not dirs:
        raise FileNotFoundError("no run dirs given")
    paths: list[Path] = []
    for d in dirs:
        if not Path(d).is_dir():
            raise FileNotFoundError(f"{d}: no such directory")
        found = find_runs(d)
        if not found:
            raise FileNotFoundError(f"{d}: no runs found (no eval.json at or below it)")
        paths += [p for p in found if p not in paths]
    runs = []
    for p in paths:
        try:
            runs.append(load_run(p, rollouts=False))
        except (OSError, ValueError) as e:
            log.warning("skipping %s: %s", p, e)
    if not runs:
        raise FileNotFoundError(f"no readable runs under {', '.join(map(str, dirs))}")
    return runs


def _arms_lines(sections: Sequence[Section]) -> list[str]:
    body = []
    for sec in sections:
        diff = differing_keys([a.config for a in sec.arms])
        shown = [*diff, *(k for k in ARM_TABLE_KEYS if k not in diff)]
        for a in sec.arms:
            kv = [f"`{k}={fmt_value(a.config.get(k))}`" for k in shown if k in a.config]
            more = len(kv) - MAX_ARM_KEYS
            cfg = ", ".join(kv[:MAX_ARM_KEYS]) + (f" … (+{more} more in report.json)" if more > 0 else "")
            seeds = ", ".join(MISSING if s is None else str(s) for s in a.seeds)
            body.append([a.label, sec.slug, len(a.runs), seeds, cfg or MISSING])
    header = ["Arm", "Field", "Runs", "Seeds", "Config (differing keys first)"]
    return ["## Arms", "", markdown_grid(header, body), ""]


def _paths_lines(sec: Section, name: str) -> list[str]:
    where = (
        "; obstacles where they were at the episode's last step, start positions dashed, like the paper's Figs. 10/11)."
        if sec.dynamic
        else "), like the paper's Figs. 7/8."
    )
    return [
        "### Paths",
        "",
        f"![paths]({name})",
        "",
        "One row per arm, one panel per target: the first evaluation episode of the arm's first run (lowest seed) "
        "over the obstacles (blue: reached the target, red: did not; black dashed: the exact optimum" + where,
        "",
    ]


def _section_lines(
    sec: Section, rows: list[dict[str, Any]], out_dir: Path, name: str, figures: dict[str, str]
) -> list[str]:
    lines = [f"## {sec.title}", "", "### Steps and path length (the paper's Tables 3-7)", "", steps_table(rows), ""]
    lines += ["### Outcomes and path quality", "", quality_table(rows), ""]
    try:
        path_figure(sec, out_dir / name)
    except Exception as e:  # a figure must not cost the tables
        log.exception("path figure of %s failed", sec.slug)
        return [*lines, f"Path figure failed: {e}", ""]
    figures[f"paths_{sec.slug}"] = name
    return lines + _paths_lines(sec, name)


def _curve_lines(
    sections: Sequence[Section], out_dir: Path, smooth: int, n_resamples: int, seed: int, figures: dict[str, str]
) -> list[str]:
    lines = ["## Training curves", ""]
    for metric, fname, ylabel, figs in (
        (REWARD_METRIC, "reward_curves.png", "episode reward", "Figs. 9/12/13/15"),
        (TD_METRIC, "td_error_curves.png", "TD error", "Figs. 14/16"),
    ):
        _, counts = curve_figure(sections, metric, out_dir / fname, ylabel, smooth, n_resamples, seed)
        figures[metric] = fname
        missing = [k for k, v in counts.items() if v == 0]
        lines += [
            f"![{ylabel}]({fname})",
            "",
            f"`{metric}` per arm (like the paper's {figs}): the mean over seeds on a common step grid (env frames "
            "after pre-training; each seed's curve interpolated linearly) with a 95 % bootstrap band across seeds"
            + (f"; each curve smoothed by a {smooth}-point moving average" if smooth > 1 else "")
            + "."
            + (f" No `{metric}` logged by: {', '.join(missing)}." if missing else ""),
            "",
        ]
    return lines


def _runs_lines(runs: Sequence[Run], sections: Sequence[Section], out_dir: Path) -> list[str]:
    label_of = {id(r): a.label for s in sections for a in s.arms for r in a.runs}
    body = [
        [
            f"`{_rel(r.path, out_dir)}`",
            label_of.get(id(r), MISSING),
            MISSING if r.seed is None else r.seed,
            ", ".join(target_title(t) for t in target_order(r.targets)) or MISSING,
            r.eval.get("env_frames", MISSING),
            r.eval.get("train_wall_s", MISSING),
            "yes" if r.curves else "no",
            "yes" if (r.path / "rollouts.pt").is_file() else "no",
        ]
        for r in runs
    ]
    header = ["Run dir", "Arm", "Seed", "Targets", "Env frames", "Train s", "Curves", "Rollouts"]
    return ["## Runs", "", markdown_grid(header, body), ""]


def _arm_records(sections: Sequence[Section]) -> list[dict[str, Any]]:
    return [
        {
            "label": a.label,
            "section": s.slug,
            "experiment": a.experiment,
            "arm": a.tag,
            "seeds": a.seeds,
            "runs": [str(r.path) for r in a.runs],
            "config": {k: fmt_value(v) for k, v in a.config.items()},
        }
        for s in sections
        for a in s.arms
    ]


def build_report(
    dirs: Sequence[str | Path],
    out: str | Path | None = None,
    n_resamples: int = 2000,
    seed: int = 0,
    smooth: int = 1,
    ignore: Sequence[str] = (),
) -> Path:
    """Build ``report.md``, ``report.json`` and the figures in ``out`` (default: ``dirs[0]``) from every run
    below ``dirs`` (see the module docstring); ``ignore``: config keys that do not separate untagged runs.
    Returns the path of ``report.md``.

    Raises:
        FileNotFoundError: a dir does not exist or holds no run (no ``eval.json``).
    """
    runs = load_runs(dirs)
    out_dir = Path(out if out is not None else dirs[0])
    out_dir.mkdir(parents=True, exist_ok=True)
    sections = group_runs(runs, ignore)
    n_arms = sum(len(s.arms) for s in sections)
    lines = [
        "# R-SAC report",
        "",
        f"{len(runs)} run(s) in {n_arms} arm(s) from " + ", ".join(f"`{d}`" for d in dirs) + ".",
    ]
    lines += ["", _HOW_TO_READ.format(n_resamples=n_resamples)]
    lines += _arms_lines(sections)
    all_rows: list[dict[str, Any]] = []
    figures: dict[str, str] = {}
    for sec in sections:
        rows = summarize_section(sec, n_resamples, seed)
        all_rows += rows
        name = "paths.png" if len(sections) == 1 else f"paths_{sec.slug}.png"
        lines += _section_lines(sec, rows, out_dir, name, figures)
    lines += _curve_lines(sections, out_dir, smooth, n_resamples, seed, figures)
    lines += _runs_lines(runs, sections, out_dir)
    report = out_dir / "report.md"
    report.write_text("\n".join(lines))
    data = {
        "dirs": [str(d) for d in dirs],
        "n_resamples": n_resamples,
        "arms": _arm_records(sections),
        "rows": all_rows,
        "figures": figures,
    }
    (out_dir / "report.json").write_text(json.dumps(_json_safe(data), indent=1))
    log.info("wrote %s", report)
    return report
