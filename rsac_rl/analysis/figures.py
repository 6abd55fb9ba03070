"""Figures of finished runs: grids of evaluated paths (like the paper's Figs. 7, 8, 10, 11), training curves
with confidence bands (Figs. 9, 12-16) and performance profiles (rliable's score distributions with their
bands).

The episode drawers live in :mod:`rsac_rl.evaluation.figures`, where the evaluation writes its own
``plots/path_<target>.png`` (so training never imports :mod:`rsac_rl.analysis`); they are re-exported here
under their old names: :func:`draw_episode` (the one episode drawer: rectangle worlds as grey rectangles, a
polygon field in metres with a scale bar and the polygon planner's optimum), :func:`draw_episodes`,
:func:`draw_field`, :func:`draw_outlines`, :func:`draw_obstacles`, :func:`plot_paths` and
:data:`OUTCOME_COLORS`. Figures are plain :class:`matplotlib.figure.Figure` objects (no pyplot, no backend
switch), so importing this module leaves a notebook's backend alone.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from rsac_rl.evaluation.figures import (
    OUTCOME_COLORS,
    draw_episode,
    draw_episodes,
    draw_field,
    draw_obstacles,
    draw_outlines,
    plot_paths,
)
from rsac_rl.fields import Field

__all__ = [
    "OUTCOME_COLORS",
    "draw_episode",
    "draw_episodes",
    "draw_field",
    "draw_obstacles",
    "draw_outlines",
    "plot_curve_bands",
    "plot_path_grid",
    "plot_paths",
    "plot_performance_profiles",
]


def plot_path_grid(
    panels: list[list[tuple[str, Any] | None]],
    path: str | Path,
    row_labels: list[str],
    width: float = 600.0,
    height: float = 600.0,
    dynamic: bool = False,
    robot_radius: float = 0.0,
    suptitle: str | None = None,
    goal_radius: float = 0.0,
    field: Field | None = None,
) -> Path:
    """A grid of episode panels: row ``r`` (labelled ``row_labels[r]``) holds ``(title, res)`` panels drawn
    with :func:`draw_episode` (episode 0 of ``res``; on the polygon ``field`` if given); ``res=None`` draws a
    panel saying there are no rollouts, a ``None`` panel is left blank. Returns the written PNG path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    nrows = max(1, len(panels))
    ncols = max(1, max((len(r) for r in panels), default=1))
    fig = Figure(figsize=(3.0 * ncols + 0.4, 3.2 * nrows + 0.4), dpi=100, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    for r in range(nrows):
        row = panels[r] if r < len(panels) else []
        for c in range(ncols):
            ax = axes[r][c]
            panel = row[c] if c < len(row) else None
            if panel is None:
                ax.axis("off")
                continue
            title, res = panel
            if res is None:
                ax.text(0.5, 0.5, "no rollouts", ha="center", va="center", transform=ax.transAxes, fontsize=8)
                ax.set_xticks([])
                ax.set_yticks([])
                ax.set_title(title, fontsize=8)
            else:
                geometry = {
                    "dynamic": dynamic,
                    "robot_radius": robot_radius,
                    "goal_radius": goal_radius,
                    "field": field,
                }
                draw_episode(ax, res, 0, width, height, title=title, **geometry)
        if r < len(row_labels):
            label = textwrap.fill(row_labels[r], 32)
            first = next((c for c in range(ncols) if axes[r][c].axison), None)
            if first is not None:
                axes[r][first].set_ylabel(label, fontsize=8)
            else:
                axes[r][0].text(0.5, 0.5, label, ha="center", va="center", transform=axes[r][0].transAxes)
    if not panels:
        axes[0][0].text(0.5, 0.5, "no rollouts", ha="center", va="center", transform=axes[0][0].transAxes)
        axes[0][0].axis("off")
    if suptitle:
        fig.suptitle(textwrap.fill(suptitle, max(40, 45 * ncols)), fontsize=10)
    fig.savefig(path)
    return path


def plot_curve_bands(
    groups: dict[str, list[dict[str, Any]]],
    path: str | Path,
    ylabel: str,
    xlabel: str = "env frames",
    suptitle: str | None = None,
    logy: bool = False,
) -> Path:
    """Training curves with confidence bands (like the paper's Figs. 9, 12-16): one panel per group.

    Args:
        groups: ``{panel title: [series]}``; a series is ``{"label", "x", "mean", "lo", "hi"}`` with 1-D
            arrays of one length (``lo``/``hi`` may equal ``mean``: no band is drawn then). An empty list
            draws a panel that says there is no data.
        path: the PNG to write.
        ylabel, xlabel: axis labels.
        suptitle: the figure's title.
        logy: log-scaled y axis (when every value is positive).

    Returns the written PNG path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = max(1, len(groups))
    fig = Figure(figsize=(5.2 * n, 3.8), dpi=100, layout="constrained")
    axes = fig.subplots(1, n, squeeze=False)
    items = list(groups.items()) or [("", [])]
    for ax, (title, series) in zip(axes[0], items, strict=False):
        if not series:
            ax.text(0.5, 0.5, f"no {ylabel} logged", ha="center", va="center", transform=ax.transAxes)
        positive = True
        for i, s in enumerate(series):
            color = f"C{i % 10}"
            x, m = np.asarray(s["x"], float), np.asarray(s["mean"], float)
            lo, hi = np.asarray(s["lo"], float), np.asarray(s["hi"], float)
            positive &= bool(np.all(lo[np.isfinite(lo)] > 0))
            ax.plot(x, m, "-", color=color, lw=1.4, label=s["label"], marker="o" if x.size == 1 else None)
            if np.any(hi > lo):
                ax.fill_between(x, lo, hi, color=color, alpha=0.2, lw=0)
        if logy and series and positive:
            ax.set_yscale("log")
        ax.set_title(title, fontsize=9)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        if series:
            ax.legend(fontsize=7)
    if suptitle:
        fig.suptitle(textwrap.fill(suptitle, 55 * n), fontsize=10)
    fig.savefig(path)
    return path


def plot_performance_profiles(
    panels: list[dict[str, Any]],
    path: str | Path,
    suptitle: str | None = None,
) -> Path:
    """Performance profiles, one panel each, drawn like ``rliable.plot_utils.plot_performance_profiles``
    (line per arm, shaded 95 % band) on a plain :class:`~matplotlib.figure.Figure`.

    Args:
        panels: ``{"title", "xlabel", "ylabel", "series": [{"label", "tau", "profile", "lo", "hi"}]}`` with
            1-D arrays of one length per series (from :func:`rsac_rl.analysis.stats.performance_profile`);
            an empty ``series`` draws a panel that says there is no data.
        path: the PNG to write.
        suptitle: the figure's title.

    Returns the written PNG path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = max(1, len(panels))
    fig = Figure(figsize=(5.0 * n, 3.8), dpi=100, layout="constrained")
    axes = fig.subplots(1, n, squeeze=False)[0]
    for ax, panel in zip(axes, panels or [{"title": "", "series": []}], strict=False):
        series = panel.get("series", [])
        if not series:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
        for i, s in enumerate(series):
            color = f"C{i % 10}"
            tau, prof = np.asarray(s["tau"], float), np.asarray(s["profile"], float)
            ls = ("-", "--", "-.", ":")[i % 4]  # arms on the same profile (e.g. all at 0) stay visible
            ax.plot(tau, prof, ls=ls, color=color, lw=1.8, label=s["label"], drawstyle="steps-post")
            ax.fill_between(tau, s["lo"], s["hi"], color=color, alpha=0.15, lw=0, step="post")
        ax.set_ylim(-0.02, 1.02)
        ax.set_yticks([0.0, 0.25, 0.5, 0.75, 1.0])
        ax.set_title(panel.get("title", ""), fontsize=9)
        ax.set_xlabel(panel.get("xlabel", r"$\tau$"))
        ax.set_ylabel(panel.get("ylabel", r"fraction of runs with score $> \tau$"), fontsize=8)
        ax.grid(alpha=0.3)
        if series:
            ax.legend(fontsize=7)
    if suptitle:
        fig.suptitle(textwrap.fill(suptitle, 55 * n), fontsize=10)
    fig.savefig(path)
    return path
