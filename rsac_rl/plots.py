"""Figures: evaluated paths over the obstacles (like the paper's Figs. 7, 8, 10, 11)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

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
