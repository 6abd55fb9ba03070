"""``rsac-report``'s output: tables like the paper's Tables 3-7 and its figures, from run dirs.

Every directory holding an ``eval.json`` at or below each given dir is a run (single ``rsac-train`` runs,
Hydra multirun sweeps, ``rsac-eval`` outputs; see :mod:`rsac_rl.analysis.runs`). Runs are grouped into arms
by their ``experiment`` / ``arm`` tags and into sections by field mode (:mod:`rsac_rl.analysis.grouping`).

:func:`build_report` writes into ``out``:

- ``report.md``: the arms; per section a steps / path-length table (the mean over seeds, the IQM from
  :data:`~rsac_rl.analysis.stats.IQM_MIN_RUNS` seeds on, with rliable's stratified-bootstrap 95 % CI; the
  paper's numbers and the exact optimum beside them), an outcome / path-quality table (success, collision,
  out-of-field and timeout rates, optimality ratio, SPL) and, where arms have several targets, the
  aggregate over targets; the figures; the list of runs.
- ``report.json``: the same numbers, machine-readable (``rows``: one per section x target x arm;
  ``aggregates``: one per section x arm).
- ``paths.png`` (``paths_static.png`` and ``paths_dynamic.png`` when both field modes are present): one
  row per arm, one panel per target, the first evaluation episode of the arm's first run (lowest seed)
  over the obstacles (dynamic: obstacles at the last step, start positions dashed), like Figs. 7/8/10/11.
- ``profiles.png`` (``profiles_static.png`` / ``profiles_dynamic.png``): rliable performance profiles per
  arm, the fraction of (run, target) evaluations with success rate > tau and with optimality ratio <= tau.
- ``reward_curves.png`` (``train/episode_reward``), ``td_error_curves.png`` (``train/td_error``) and
  ``td_error_per_step_curves.png`` (the TD error divided by each run's
  :func:`~rsac_rl.analysis.report_figures.td_step_scale`): per arm the mean (IQM) over seeds on a common
  step grid with rliable's per-point 95 % band, one panel per field mode, like Figs. 9/12/13/15 and 14/16.

Runs of several experiments (``experiment`` tags, e.g. ``make paper``'s ten grids) get one such report each, in
``out/<experiment>/``, and ``out/report.md`` / ``report.json`` hold them all
(:mod:`rsac_rl.analysis.report_experiments`; ``by_experiment=False``, ``rsac-report --one-report``: one set of
tables for all of them).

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
from rsac_rl.analysis.report_figures import curve_figure, path_figure, profile_figure, td_step_scale
from rsac_rl.analysis.runs import REWARD_METRIC, TD_METRIC, Run, find_runs, load_run
from rsac_rl.analysis.stats import IQM_MIN_RUNS
from rsac_rl.analysis.summary import aggregate_section, summarize_section, target_order
from rsac_rl.analysis.tables import MISSING, aggregate_table, markdown_grid, quality_table, steps_table, target_title

log = logging.getLogger(__name__)

__all__ = ["build_report", "load_runs", "write_report"]

#: Config keys shown per arm in the report's arm table (all of them go to report.json).
MAX_ARM_KEYS = 12
#: Keys always shown in the arm table, after the ones that differ between arms.
ARM_TABLE_KEYS = ("experiment", "arm", "algo.name", "algo.n_step", "model.residual", "algo.expert_pretrain")

_HOW_TO_READ = """How to read the tables:

- **Statistics** (rliable, Agarwal et al. 2021): a cell aggregates its seeds by the **mean** when it has \
fewer than {iqm_min} values and by the **IQM** (interquartile mean: the mean of the middle 50 %, \
`rliable.metrics.aggregate_iqm`) from {iqm_min} values on; **Stat** names the row's statistic, a cell \
whose own count (`(k/n)`) gives the other one says so. With two or more values the cell shows \
`point [lo, hi]`: the 95 % percentile interval of `rliable.library.get_interval_estimates` \
({n_resamples} stratified-bootstrap resamples of the runs within each target, numpy seed {seed}).
- **Steps** and **Path length**: each run's mean over its *successful* evaluation episodes; the cell \
aggregates them over seeds; `(k/n)`: only k of the n seeds reached the target. Rates, optimality ratio \
and SPL are aggregated over seeds the same way.
- **Success**, **Collision** and **Timeout** end an episode (each episode has one of them, the three sum to \
1). **Touched boundary** (`touched_boundary_rate` in `eval.json`, the same number as its older \
`out_of_field_rate`) does not: it is the share of episodes in which the robot tried to leave the field at \
least once (it is held at the boundary, gets `reward.out_of_field`, and the episode goes on), so it can \
stand beside any of them.
- **Aggregate over targets** (sections whose arms have several targets): per arm all (run, target) \
scores of success rate, optimality ratio (runs with a successful episode only) and SPL, the mean of the \
per-target means or, from {iqm_min} pooled scores on, the IQM of the pooled scores; the CI resamples runs \
within each target.
- **Paper**: the paper's R-SAC numbers per target (Table 3 static, Table 5 dynamic), DQN / D3QN / R-SAC \
at (500, 500) (Tables 4 / 6) and the ablation arms (Table 7, static, (500, 500)); `—` where the paper \
has no number for that arm. The paper reports a single run.
- **Optimum to point**: the exact shortest collision-free path from (0, 0) to the target point on the paper's map \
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
    from rsac_rl.analysis.episodes import outcome_legend  # the figures' colours (path_figure imported them)

    where = (
        "obstacles where they were at the episode's last step, their start positions dashed), like the paper's "
        "Figs. 10/11."
        if sec.dynamic
        else "black dashed: the exact optimum to the goal disk), like the paper's Figs. 7/8."
    )
    return [
        "### Paths",
        "",
        f"![paths]({name})",
        "",
        "One row per arm, one panel per target: the first evaluation episode of the arm's first run (lowest seed) "
        f"over the obstacles (path colours: {outcome_legend()}; green dot: the start, red star: the target; " + where,
        "",
    ]


def _section_lines(
    sec: Section,
    rows: tuple[list[dict[str, Any]], list[dict[str, Any]]],
    out_dir: Path,
    names: dict[str, str],
    figures: dict[str, str],
    **bs: int,
) -> list[str]:
    cells, aggregates = rows
    lines = [f"## {sec.title}", "", "### Steps and path length (the paper's Tables 3-7)", "", steps_table(cells), ""]
    lines += ["### Outcomes and path quality", "", quality_table(cells), ""]
    if any(len({t for r in a.runs for t in r.targets}) > 1 for a in sec.arms):
        lines += ["### Aggregate over targets", "", aggregate_table(aggregates), ""]
    try:
        profile_figure(sec, out_dir / names["profiles"], **bs)
        figures[f"profiles_{sec.slug}"] = names["profiles"]
        lines += _profile_lines(names["profiles"])
    except Exception as e:  # a figure must not cost the tables
        log.exception("profile figure of %s failed", sec.slug)
        lines += [f"Performance-profile figure failed: {e}", ""]
    try:
        path_figure(sec, out_dir / names["paths"])
    except Exception as e:
        log.exception("path figure of %s failed", sec.slug)
        return [*lines, f"Path figure failed: {e}", ""]
    figures[f"paths_{sec.slug}"] = names["paths"]
    return lines + _paths_lines(sec, names["paths"])


def _profile_lines(name: str) -> list[str]:
    return [
        "### Performance profiles",
        "",
        f"![performance profiles]({name})",
        "",
        "rliable run-score profiles per arm over all (run, target) evaluations: left, the fraction with "
        "success rate > τ; right, the fraction with optimality ratio (path length / optimum to the goal disk) "
        "≤ τ, where a run with no successful episode has no ratio and counts as never ≤ τ. Bands: 95 % "
        "stratified-bootstrap intervals (runs resampled within each target).",
        "",
    ]


_TD_PER_STEP = (
    "`train/td_error` divided by each run's n-step discount sum S_n = Σ_(k<n) γ^k = (1 − γ^n)/(1 − γ) "
    "(`algo.n_step`, `algo.gamma`; S_1 = 1, S_5 = 4.90, S_10 = 9.56 at γ = 0.99), the scale of the n-step "
    "return in the TD target, so that arms with different n compare per step of that return. `curves.json` "
    "holds only the batch mean of the loss' per-sample |Q − (R_n + γ^k V)|, so this is an approximation: if "
    "the n-step error were the discounted sum of n one-step errors of one sign, it would be their discounted "
    "mean; with errors of mixed sign it understates the one-step error, and windows cut short by an episode "
    "end (k < n) have a smaller S than S_n. The raw curves are above."
)


def _curve_lines(
    sections: Sequence[Section], out_dir: Path, smooth: int, n_resamples: int, seed: int, figures: dict[str, str]
) -> list[str]:
    lines = ["## Training curves", ""]
    for metric, fname, ylabel, figs, scale in (
        (REWARD_METRIC, "reward_curves.png", "episode reward", "Figs. 9/12/13/15", None),
        (TD_METRIC, "td_error_curves.png", "TD error", "Figs. 14/16", None),
        (TD_METRIC, "td_error_per_step_curves.png", "TD error / S_n", "Figs. 14/16, per step", td_step_scale),
    ):
        title = f"{metric} / S_n (per step of the n-step return)" if scale else None
        _, counts = curve_figure(
            sections, metric, out_dir / fname, ylabel, smooth, n_resamples, seed, scale=scale, title=title
        )
        figures[f"{metric}_per_step" if scale else metric] = fname
        missing = [k for k, v in counts.items() if v == 0]
        lines += [
            f"![{ylabel}]({fname})",
            "",
            (_TD_PER_STEP + " " if scale else "")
            + f"`{metric}` per arm (like the paper's {figs}): the mean over seeds (IQM from {IQM_MIN_RUNS} seeds "
            "on) on a common step grid (env frames after pre-training; each seed's curve interpolated linearly) "
            "with rliable's 95 % stratified-bootstrap band across seeds at each grid point"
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
    by_experiment: bool = True,
) -> Path:
    """Build ``report.md``, ``report.json`` and the figures in ``out`` (default: ``dirs[0]``) from every run
    below ``dirs`` (see the module docstring); ``ignore``: config keys that do not separate untagged runs.
    With runs of several experiments (``experiment`` tags) and ``by_experiment``, each experiment gets its own
    report in ``out/<experiment>/`` and ``out/report.md`` holds them all, one section each
    (:mod:`rsac_rl.analysis.report_experiments`). Returns the path of ``report.md``.

    Raises:
        FileNotFoundError: a dir does not exist or holds no run (no ``eval.json``).
    """
    from rsac_rl.analysis.report_experiments import split_by_experiment, write_index

    runs = load_runs(dirs)
    out_dir = Path(out if out is not None else dirs[0])
    out_dir.mkdir(parents=True, exist_ok=True)
    groups = split_by_experiment(runs) if by_experiment else {}
    if len(groups) <= 1:
        return write_report(runs, dirs, out_dir, n_resamples, seed, smooth, ignore)[0]
    parts = {}
    for name, subset in groups.items():
        _, body, data = write_report(subset, dirs, out_dir / name, n_resamples, seed, smooth, ignore)
        parts[name] = (body, data)
    head = _HOW_TO_READ.format(n_resamples=n_resamples, seed=seed, iqm_min=IQM_MIN_RUNS)
    return write_index(out_dir, dirs, len(runs), head, parts, {"n_resamples": n_resamples, "seed": seed})


def write_report(
    runs: Sequence[Run],
    dirs: Sequence[str | Path],
    out_dir: Path,
    n_resamples: int,
    seed: int,
    smooth: int,
    ignore: Sequence[str],
) -> tuple[Path, list[str], dict[str, Any]]:
    """One report of ``runs`` into ``out_dir``: ``(report.md's path, its body lines (after the how-to-read
    text, without the list of runs), report.json's content)``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    sections = group_runs(runs, ignore)
    n_arms = sum(len(s.arms) for s in sections)
    lines = [
        "# R-SAC report",
        "",
        f"{len(runs)} run(s) in {n_arms} arm(s) from " + ", ".join(f"`{d}`" for d in dirs) + ".",
    ]
    lines += ["", _HOW_TO_READ.format(n_resamples=n_resamples, seed=seed, iqm_min=IQM_MIN_RUNS)]
    body = _arms_lines(sections)
    all_rows: list[dict[str, Any]] = []
    aggregates: list[dict[str, Any]] = []
    figures: dict[str, str] = {}
    for sec in sections:
        rows, agg = summarize_section(sec, n_resamples, seed), aggregate_section(sec, n_resamples, seed)
        all_rows += rows
        aggregates += agg
        names = {k: f"{k}.png" if len(sections) == 1 else f"{k}_{sec.slug}.png" for k in ("paths", "profiles")}
        body += _section_lines(sec, (rows, agg), out_dir, names, figures, n_resamples=n_resamples, seed=seed)
    body += _curve_lines(sections, out_dir, smooth, n_resamples, seed, figures)
    report = out_dir / "report.md"
    report.write_text("\n".join(lines + body + _runs_lines(runs, sections, out_dir)))
    data = {
        "dirs": [str(d) for d in dirs],
        "n_resamples": n_resamples,
        "seed": seed,
        "iqm_min_runs": IQM_MIN_RUNS,
        "arms": _arm_records(sections),
        "rows": all_rows,
        "aggregates": aggregates,
        "figures": figures,
    }
    data = _json_safe(data)
    (out_dir / "report.json").write_text(json.dumps(data, indent=1))
    log.info("wrote %s", report)
    return report, body, data
