"""Figures: evaluated paths over the obstacles (like the paper's Figs. 7, 8, 10, 11) and training curves with
confidence bands (Figs. 9, 12-16)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib
import numpy as np

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from rsac_rl.planning.visgraph import shortest_path  # noqa: E402


def draw_field(ax: Any, obstacles: Any, width: float, height: float, color: str = "0.45") -> None:
    """Obstacles ``[K, 4]`` (x, y, w, h) as grey rectangles on a ``width x height`` field."""
    for x, y, w, h in obstacles.tolist():
        ax.add_patch(Rectangle((x, y), w, h, color=color, zorder=1))
    ax.set_xlim(0, width)
    ax.set_ylim(0, height)
    ax.set_aspect("equal")


def plot_paths(rollouts: dict[str, Any], out_dir: str | Path, env: Any, max_paths: int = 8) -> list[Path]:
    """One PNG per target: up to ``max_paths`` evaluated paths and the exact optimum over the obstacles
    (dynamic fields: obstacles where they were when the first plotted episode ended, the start layout
    dashed). Returns the written paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for key, res in rollouts.items():
        fig, ax = plt.subplots(figsize=(5, 5), dpi=110)
        draw_field(ax, res["obstacles_end"][0], env.width, env.height)
        if env.dynamic:
            for x, y, w, h in res["obstacles_start"][0].tolist():
                ax.add_patch(Rectangle((x, y), w, h, fill=False, ls="--", ec="0.3", zorder=1))
        n = min(max_paths, res.batch_size[0])
        for i in range(n):
            T = int(res["steps"][i]) + 1
            xy = res["positions"][i, :T]
            color = "tab:blue" if res["success"][i] else "tab:red"
            ax.plot(xy[:, 0], xy[:, 1], "-", color=color, lw=1.4, alpha=0.8, zorder=3)
        plan = shortest_path(
            res["start"][0].tolist(),
            res["target"][0].tolist(),
            res["obstacles_start"][0],
            env.width,
            env.height,
            radius=env.robot_radius,
        )
        if plan.ok:
            wx, wy = zip(*plan.waypoints, strict=True)
            ax.plot(wx, wy, "--", color="k", lw=1.0, zorder=2, label=f"optimum {plan.length:.1f}")
        ax.plot(*res["start"][0].tolist(), "go", zorder=4)
        ax.plot(*res["target"][0].tolist(), "r*", ms=12, zorder=4)
        sr = float(res["success"].float().mean())
        pl = float(res["path_length"][res["success"]].mean()) if res["success"].any() else float("nan")
        ax.set_title(f"target {key}: success {sr:.2f}, path {pl:.1f}")
        ax.legend(loc="lower right", fontsize=8)
        p = out_dir / f"path_{key.replace(',', '_')}.png"
        fig.savefig(p, bbox_inches="tight")
        plt.close(fig)
        written.append(p)
    return written


def draw_episode(
    ax: Any,
    res: Any,
    index: int = 0,
    width: float = 600.0,
    height: float = 600.0,
    dynamic: bool = False,
    robot_radius: float = 0.0,
    optimum: bool = True,
    title: str | None = None,
) -> None:
    """One evaluated episode on ``ax`` in the paper's style (Figs. 7, 8, 10, 11).

    ``res`` is one target's rollouts (a TensorDict ``[N]`` or dict of tensors, see
    :func:`rsac_rl.analysis.runs.load_rollouts`): the obstacles ``obstacles_end[index]`` (where they were at the
    episode's last step) in grey, for dynamic fields ``obstacles_start[index]`` dashed, the path
    ``positions[index, : steps + 1]`` (blue: reached the target, red: did not), the start (green dot), the
    target (red star) and, for static fields with ``optimum``, the exact shortest path (black dashed).
    """
    draw_field(ax, res["obstacles_end"][index], width, height)
    if dynamic:
        for x, y, w, h in res["obstacles_start"][index].tolist():
            ax.add_patch(Rectangle((x, y), w, h, fill=False, ls="--", ec="0.3", zorder=1))
    start = res["start"][index].tolist()
    target = res["target"][index].tolist()
    if optimum and not dynamic:
        plan = shortest_path(start, target, res["obstacles_start"][index], width, height, radius=robot_radius)
        if plan.ok:
            wx, wy = zip(*plan.waypoints, strict=True)
            ax.plot(wx, wy, "--", color="k", lw=0.9, zorder=2, label=f"optimum {plan.length:.1f}")
    steps = int(res["steps"][index])
    xy = res["positions"][index, : steps + 1]
    ok = bool(res["success"][index])
    ax.plot(xy[:, 0], xy[:, 1], "-", color="tab:blue" if ok else "tab:red", lw=1.4, zorder=3)
    ax.plot(*start, "go", ms=5, zorder=4)
    ax.plot(*target, "r*", ms=11, zorder=4)
    if title is not None:
        ax.set_title(title, fontsize=8)
    ax.tick_params(labelsize=6)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower right", fontsize=6)


def plot_path_grid(
    panels: list[list[tuple[str, Any] | None]],
    path: str | Path,
    row_labels: list[str],
    width: float = 600.0,
    height: float = 600.0,
    dynamic: bool = False,
    robot_radius: float = 0.0,
    suptitle: str | None = None,
) -> Path:
    """A grid of episode panels: row ``r`` (labelled ``row_labels[r]``) holds ``(title, res)`` panels drawn
    with :func:`draw_episode` (episode 0 of ``res``); ``res=None`` draws a panel saying there are no
    rollouts, a ``None`` panel is left blank. Returns the written PNG path."""
    import textwrap

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    nrows = max(1, len(panels))
    ncols = max(1, max((len(r) for r in panels), default=1))
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(3.0 * ncols + 0.4, 3.2 * nrows + 0.4), dpi=100, squeeze=False, layout="constrained"
    )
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
                draw_episode(ax, res, 0, width, height, dynamic=dynamic, robot_radius=robot_radius, title=title)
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
    plt.close(fig)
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
        logy: log-scaled y axis (when every value is positive).

    Returns the written PNG path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = max(1, len(groups))
    fig, axes = plt.subplots(1, n, figsize=(5.2 * n, 3.8), dpi=100, squeeze=False, layout="constrained")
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
        import textwrap

        fig.suptitle(textwrap.fill(suptitle, 55 * n), fontsize=10)
    fig.savefig(path)
    plt.close(fig)
    return path
