"""The report's figures of sections of arms: the path grid (first evaluation episode per arm and target, like
the paper's Figs. 7/8/10/11) and mean training curves with bootstrap bands (Figs. 9/12-16). Drawing is
:mod:`rsac_rl.analysis.figures`; this module picks the data."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rsac_rl import paper
from rsac_rl.analysis.grouping import Arm, Section
from rsac_rl.analysis.runs import Run, load_rollouts
from rsac_rl.analysis.stats import curve_band
from rsac_rl.analysis.summary import target_order
from rsac_rl.analysis.tables import target_title

log = logging.getLogger(__name__)

__all__ = ["curve_figure", "first_episodes", "path_figure"]


def _field(run: Run | None) -> tuple[float, float, float]:
    """(width, height, robot_radius) of a run's field (the paper's 600 x 600 unless its layout says else)."""
    env_cfg = run.config.get("env") if run is not None and run.has_config else None
    if env_cfg is None:
        return (*paper.FIELD_SIZE, 0.0)
    radius = float(env_cfg.get("robot_radius", 0.0) or 0.0)
    layout = env_cfg.get("layout", "paper")
    if layout in ("paper", None):
        return (*paper.FIELD_SIZE, radius)
    try:
        from rsac_rl.configs import env_kwargs
        from rsac_rl.envs import FieldEnv

        env = FieldEnv(**{**env_kwargs(env_cfg), "num_envs": 1})
        return (float(env.width), float(env.height), radius)
    except Exception as e:  # the figure falls back to the paper's field size
        log.warning("field size of layout %r unknown (%s): using %s", layout, e, paper.FIELD_SIZE)
        return (*paper.FIELD_SIZE, radius)


def first_episodes(arm: Arm) -> dict[str, tuple[Run, Any]]:
    """Per target, the first evaluation episode (a TensorDict ``[1]``) of the arm's first run (lowest seed)
    whose ``rollouts.pt`` holds that target (sweeps over ``env.target`` evaluate one target per run)."""
    out: dict[str, tuple[Run, Any]] = {}
    for r in arm.runs:
        if r.targets and not set(r.targets) - set(out):
            continue
        ro = r.rollouts
        if ro is None and (r.path / "rollouts.pt").is_file():
            try:
                ro = load_rollouts(r.path)
            except Exception as e:  # a broken file: try the next seed
                log.warning("cannot read %s: %s", r.path / "rollouts.pt", e)
        for t, td in (ro or {}).items():
            if t not in out and td.batch_size[0] > 0:
                out[t] = (r, td[:1].clone())
    return out


def _panel(target: str, run: Run, res: Any) -> tuple[str, Any]:
    """The title and episode of one path panel."""
    ok = bool(res["success"][0])
    status = "reached" if ok else ("collision" if bool(res["collision"][0]) else "not reached")
    seed = run.seed if run.seed is not None else "?"
    title = (
        f"{target_title(target)}, seed {seed}: {status}\n"
        f"{int(res['steps'][0])} steps, path {float(res['path_length'][0]):.1f}"
    )
    return (title, res)


def path_figure(section: Section, path: Path) -> Path:
    """Write the path grid of a section (rows: arms, columns: targets) to ``path``; returns ``path``."""
    from rsac_rl.analysis.figures import plot_path_grid

    episodes = [first_episodes(a) for a in section.arms]
    evaluated = [{t for r in a.runs for t in r.targets} | set(e) for a, e in zip(section.arms, episodes, strict=True)]
    targets = target_order(set().union(*evaluated))
    first = next((run for e in episodes for run, _ in e.values()), section.arms[0].runs[0] if section.arms else None)
    width, height, radius = _field(first)
    panels: list[list[tuple[str, Any] | None]] = []
    for eps, done in zip(episodes, evaluated, strict=True):
        row: list[tuple[str, Any] | None] = []
        for t in targets:
            if t not in done:
                row.append(None)
            else:
                row.append(_panel(t, *eps[t]) if t in eps else (target_title(t), None))
        panels.append(row)
    note = " (obstacles at the last step, start positions dashed)" if section.dynamic else ""
    return plot_path_grid(
        panels,
        path,
        [a.label for a in section.arms],
        width=width,
        height=height,
        dynamic=section.dynamic,
        robot_radius=radius,
        suptitle=f"{section.title}: first evaluation episode of each arm{note}",
    )


def curve_figure(
    sections: Sequence[Section],
    metric: str,
    path: Path,
    ylabel: str,
    smooth: int = 1,
    n_resamples: int = 2000,
    seed: int = 0,
    logy: bool = False,
) -> tuple[Path, dict[str, int]]:
    """Write mean curves with 95 % bootstrap bands of ``metric`` (a ``curves.json`` key) per arm, one panel
    per section, to ``path``. Returns the path and ``{"<section>/<arm label>": seeds with the metric}``."""
    from rsac_rl.analysis.figures import plot_curve_bands

    groups: dict[str, list[dict[str, Any]]] = {}
    counts: dict[str, int] = {}
    for sec in sections:
        series = []
        for a in sec.arms:
            curves = [r.curves[metric] for r in a.runs if metric in r.curves and len(r.curves[metric])]
            band = curve_band(curves, smooth=smooth, n_resamples=n_resamples, seed=seed)
            counts[f"{sec.slug}/{a.label}"] = len(curves)
            if band["x"].size:
                series.append({"label": f"{a.label} ({len(curves)} seed{'s' if len(curves) > 1 else ''})", **band})
        groups[sec.title] = series
    title = f"{metric}: mean over seeds, 95 % bootstrap band" + (
        f", {smooth}-point moving average" if smooth > 1 else ""
    )
    return plot_curve_bands(groups, path, ylabel, suptitle=title, logy=logy), counts
