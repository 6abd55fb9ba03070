"""The report's figures of sections of arms: the path grid (first evaluation episode per arm and target, like
the paper's Figs. 7/8/10/11), training curves with rliable's per-point 95 % bands (Figs. 9/12-16; the TD
error also per step of the n-step return, :func:`td_step_scale`) and performance profiles of success rate
and optimality ratio. Drawing is :mod:`rsac_rl.analysis.figures`; this module picks the data."""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rsac_rl import paper
from rsac_rl.analysis.grouping import Arm, Section
from rsac_rl.analysis.runs import Run, load_rollouts
from rsac_rl.analysis.stats import IQM_MIN_RUNS, curve_band, performance_profile
from rsac_rl.analysis.summary import METRIC_KEYS, target_order
from rsac_rl.analysis.tables import target_title

log = logging.getLogger(__name__)

__all__ = ["curve_figure", "first_episodes", "path_figure", "profile_figure", "td_step_scale"]

#: Thresholds of the success-rate profile; the optimality-ratio profile spans 1 to the largest ratio (at most
#: :data:`MAX_PROFILE_RATIO`) in :data:`PROFILE_POINTS` steps.
SUCCESS_TAUS = np.linspace(0.0, 1.0, 101)
MAX_PROFILE_RATIO = 3.0
PROFILE_POINTS = 201
#: ``env.goal_radius`` of a run without a config (:class:`~rsac_rl.envs.FieldEnv`'s default).
DEFAULT_GOAL_RADIUS = 5.0


def _field(run: Run | None) -> tuple[float, float, float, Any]:
    """(width, height, robot_radius, polygon field or None) of a run's field: the paper's 600 x 600 unless its
    layout says else; a real field (GeoJSON / YAML with polygons or circles) also gives its
    :class:`~rsac_rl.fields.Field` (:func:`~rsac_rl.evaluation.field_drawing.env_field`), drawn in metres."""
    env_cfg = run.config.get("env") if run is not None and run.has_config else None
    if env_cfg is None:
        return (*paper.FIELD_SIZE, 0.0, None)
    radius = float(env_cfg.get("robot_radius", 0.0) or 0.0)
    layout = env_cfg.get("layout", "paper")
    if layout in ("paper", None):
        return (*paper.FIELD_SIZE, radius, None)
    try:
        from rsac_rl.configs import env_kwargs
        from rsac_rl.envs import FieldEnv
        from rsac_rl.evaluation.field_drawing import env_field

        env = FieldEnv(**{**env_kwargs(env_cfg), "num_envs": 1})
        return (float(env.width), float(env.height), radius, env_field(env))
    except Exception as e:  # the figure falls back to the paper's field size
        log.warning("field size of layout %r unknown (%s): using %s", layout, e, paper.FIELD_SIZE)
        return (*paper.FIELD_SIZE, radius, None)


def _goal_radius(run: Run | None) -> float:
    """A run's ``env.goal_radius`` (FieldEnv's default 5 without a config): where the optimum drawn in its
    path figure ends, as ``eval.json``'s ``optimal_path_length`` does."""
    env_cfg = run.config.get("env") if run is not None and run.has_config else None
    value = env_cfg.get("goal_radius") if env_cfg is not None else None
    return float(DEFAULT_GOAL_RADIUS if value is None else value)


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
    width, height, radius, field = _field(first)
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
        goal_radius=_goal_radius(first),
        field=field,
        suptitle=f"{section.title}: first evaluation episode of each arm{note}",
    )


def td_step_scale(run: Run) -> float:
    """``sum_{k<n} gamma**k = (1 - gamma**n) / (1 - gamma)`` of a run's ``algo.n_step`` (default 1) and
    ``algo.gamma`` (default 0.99): the discounted step count of the n-step return in its TD target
    (1 for 1-step TD). The windows that an episode end cuts short (k < n steps) have a smaller scale, which
    ``curves.json`` does not record."""
    algo = run.config.get("algo") if run.has_config else None
    n = int((algo.get("n_step") if algo is not None else None) or 1)
    gamma = float((algo.get("gamma") if algo is not None else None) or 0.99)
    return float(n) if gamma == 1.0 else (1.0 - gamma**n) / (1.0 - gamma)


def curve_figure(
    sections: Sequence[Section],
    metric: str,
    path: Path,
    ylabel: str,
    smooth: int = 1,
    n_resamples: int = 2000,
    seed: int = 0,
    logy: bool = False,
    scale: Callable[[Run], float] | None = None,
    title: str | None = None,
) -> tuple[Path, dict[str, int]]:
    """Write per-arm curves of ``metric`` (a ``curves.json`` key) with rliable's per-point 95 % bands
    (:func:`~rsac_rl.analysis.stats.curve_band`: the mean over seeds, the IQM from ``IQM_MIN_RUNS`` seeds
    on), one panel per section, to ``path``; ``scale``: each run's values are divided by ``scale(run)``
    first. Returns the path and ``{"<section>/<arm label>": seeds with the metric}``."""
    from rsac_rl.analysis.figures import plot_curve_bands

    groups: dict[str, list[dict[str, Any]]] = {}
    counts: dict[str, int] = {}
    for sec in sections:
        series = []
        for a in sec.arms:
            runs = [r for r in a.runs if metric in r.curves and len(r.curves[metric])]
            curves = [r.curves[metric] / np.array([1.0, scale(r) if scale else 1.0]) for r in runs]
            band = curve_band(curves, smooth=smooth, n_resamples=n_resamples, seed=seed)
            counts[f"{sec.slug}/{a.label}"] = len(curves)
            if band["x"].size:
                stat = "IQM" if band["iqm"].any() else "mean"
                label = f"{a.label} ({stat} of {len(curves)} seed{'s' if len(curves) > 1 else ''})"
                series.append({"label": label, **band})
        groups[sec.title] = series
    title = (
        (title or metric)
        + f": mean (IQM from {IQM_MIN_RUNS} seeds on) over seeds, rliable 95 % band"
        + (f", {smooth}-point moving average" if smooth > 1 else "")
    )
    return plot_curve_bands(groups, path, ylabel, suptitle=title, logy=logy), counts


def _ratio_taus(values: Sequence[float | None]) -> np.ndarray:
    finite = [float(v) for v in values if v is not None and np.isfinite(float(v))]
    lo = min([1.0, *finite])
    hi = min(max([1.05, *finite]), MAX_PROFILE_RATIO)
    return np.linspace(lo, max(hi, lo + 0.05), PROFILE_POINTS)


def profile_data(section: Section, n_resamples: int = 2000, seed: int = 0) -> list[dict[str, Any]]:
    """The two profile panels of a section (see :func:`profile_figure`): ``[{"title", "xlabel", "ylabel",
    "series": [{"label", "tau", "profile", "lo", "hi", "n"}]}]``, success rate then optimality ratio."""
    panels = []
    ratios = [r.targets[t].get("optimality_ratio") for a in section.arms for r in a.runs for t in r.targets]
    for metric, taus, lower, ylabel in (
        ("success_rate", SUCCESS_TAUS, False, r"fraction of runs with success rate $> \tau$"),
        ("optimality_ratio", _ratio_taus(ratios), True, r"fraction of runs with path ratio $\leq \tau$"),
    ):
        series = []
        for a in section.arms:
            targets = target_order({t for r in a.runs for t in r.targets})
            tasks = [[r.targets[t].get(METRIC_KEYS[metric]) for r in a.runs if t in r.targets] for t in targets]
            prof = performance_profile(tasks, taus, lower, n_resamples=n_resamples, seed=seed)
            if int(prof["n"]):
                series.append({"label": f"{a.label} ({int(prof['n'])} run x target evaluations)", **prof})
        title = f"{section.title}: {'success rate' if not lower else 'optimality ratio (path / optimum)'}"
        panels.append({"title": title, "xlabel": r"$\tau$", "ylabel": ylabel, "series": series})
    return panels


def profile_figure(section: Section, path: Path, n_resamples: int = 2000, seed: int = 0) -> Path:
    """Write the performance profiles of a section to ``path`` (two panels: the fraction of (run, target)
    evaluations with success rate ``> tau``, and with optimality ratio ``<= tau``; a run with no successful
    episode has no ratio and counts as never ``<= tau``), with rliable's stratified-bootstrap 95 % bands
    (:func:`~rsac_rl.analysis.stats.performance_profile`). Returns ``path``."""
    from rsac_rl.analysis.figures import plot_performance_profiles

    title = f"{section.title}: performance profiles over runs x targets, rliable 95 % bands"
    return plot_performance_profiles(profile_data(section, n_resamples, seed), path, suptitle=title)
