"""The evaluator's path figures: evaluated episodes drawn over their obstacles in the paper's style (Figs. 7, 8,
10, 11), and :func:`plot_paths`, the ``plots/path_<target>.png`` of a run's final evaluation (``rsac-train``)
and of ``rsac-eval``.

Every episode is drawn by :func:`draw_episode`: on the rectangle worlds (the paper map, random and rectangle
layouts) as grey rectangles, on a polygon field (``field=``, :func:`~rsac_rl.evaluation.field_drawing.env_field`)
as that field in metres with a scale bar (:func:`~rsac_rl.evaluation.field_drawing.draw_field_shapes`) and the
polygon planner's optimum. Paths are coloured by outcome (:data:`~rsac_rl.evaluation.outcomes.OUTCOME_COLORS`).
Figures are plain :class:`matplotlib.figure.Figure` objects (no pyplot, no backend switch), so importing this
module leaves a notebook's backend alone.

The evaluation writes its own plots from here, so training never imports :mod:`rsac_rl.analysis`; the
analysis figures (:mod:`rsac_rl.analysis.figures`: path grids, training curves, performance profiles) build on
these and re-export them under their old names.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from rsac_rl.evaluation.field_drawing import draw_field_outlines, draw_field_shapes, env_field, field_at, field_optimum
from rsac_rl.evaluation.outcomes import OUTCOME_COLORS, outcome_of
from rsac_rl.fields import Field
from rsac_rl.planning.visgraph import shortest_path

__all__ = [
    "OUTCOME_COLORS",
    "draw_episode",
    "draw_episodes",
    "draw_field",
    "draw_obstacles",
    "draw_outlines",
    "plot_paths",
]


def draw_field(ax: Any, obstacles: Any, width: float, height: float, color: str = "0.45") -> None:
    """Obstacles ``[K, 4]`` (x, y, w, h) as grey rectangles on a ``width x height`` field."""
    for x, y, w, h in obstacles.tolist():
        ax.add_patch(Rectangle((x, y), w, h, color=color, zorder=1))
    ax.set_xlim(0, width)
    ax.set_ylim(0, height)
    ax.set_aspect("equal")


def draw_outlines(ax: Any, obstacles: Any, lw: float = 1.0) -> None:
    """Obstacles ``[K, 4]`` as dashed outlines (where moving obstacles were at an episode's start)."""
    for x, y, w, h in obstacles.tolist():
        ax.add_patch(Rectangle((x, y), w, h, fill=False, ls="--", ec="0.3", lw=lw, zorder=1))


def draw_obstacles(ax: Any, obstacles: Any, width: float, height: float, field: Field | None = None) -> None:
    """The obstacles ``[K, 4]`` of one moment: grey rectangles (:func:`draw_field`), or on a polygon ``field``
    that field with its obstacles where these bounding boxes put them (in metres, with a scale bar)."""
    if field is None:
        draw_field(ax, obstacles, width, height)
    else:
        draw_field_shapes(ax, field_at(field, obstacles))


def _background(
    ax: Any, res: Any, index: int, field: Field, dynamic: bool, radius: float, goal_radius: float, optimum: bool
) -> None:
    """:func:`draw_episode`'s background on a polygon ``field``: the field at the episode's end, its start
    layout dashed (moving obstacles) or the polygon planner's optimum (static, with ``optimum``)."""
    draw_field_shapes(ax, field_at(field, res["obstacles_end"][index]))
    at_start = field_at(field, res["obstacles_start"][index])
    if dynamic:
        draw_field_outlines(ax, at_start)
    elif optimum:
        start, target = res["start"][index].tolist(), res["target"][index].tolist()
        plan = field_optimum(at_start, start, target, radius=radius, goal_radius=goal_radius)
        if plan.ok:
            xy = np.asarray(plan.path)
            ax.plot(xy[:, 0], xy[:, 1], "--", color="k", lw=1.0, zorder=2, label=f"optimum {plan.length:.1f} m")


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
    *,
    goal_radius: float = 0.0,
    background: bool = True,
    color: str | None = None,
    label: str | None = None,
    legend: bool = True,
    field: Field | None = None,
) -> None:
    """Episode ``index`` of ``res`` on ``ax`` in the paper's style (Figs. 7, 8, 10, 11): the one episode drawer.

    ``res``: episode results (a TensorDict ``[N]`` or dict of tensors, :func:`rsac_rl.evaluation.rollout.rollout`
    / :func:`rsac_rl.analysis.runs.load_rollouts`) with ``start``, ``target`` ``[N, 2]``, ``obstacles_start``,
    ``obstacles_end`` ``[N, K, 4]``, ``steps`` ``[N]``, ``positions`` ``[N, T + 1, 2]`` and the outcome flags.

    With ``background``: the obstacles ``obstacles_end[index]`` (where they were at the episode's last step)
    in grey, for dynamic fields ``obstacles_start[index]`` dashed, and, for static fields with ``optimum``,
    the exact shortest path to within ``goal_radius`` of the target (black dashed, labelled with its length).
    Always: the path ``positions[index, : steps + 1]`` (``color``, default by outcome, see
    :data:`OUTCOME_COLORS`; legend ``label``), the start (green dot) and the target (red star). Several
    episodes share one axes by drawing the first with ``background`` and the rest without.

    ``field``: the polygon field the episode ran on (:func:`~rsac_rl.evaluation.field_drawing.env_field`); its
    background is that field in metres with a scale bar (obstacles where the bounding boxes put them) and the
    optimum is :mod:`rsac_rl.planning.polygon_planner`'s. None: the rectangle world's picture.
    """
    start, target = res["start"][index].tolist(), res["target"][index].tolist()
    if background and field is not None:
        _background(ax, res, index, field, dynamic, robot_radius, goal_radius, optimum)
    elif background:
        draw_field(ax, res["obstacles_end"][index], width, height)
        if dynamic:
            draw_outlines(ax, res["obstacles_start"][index])
        if optimum and not dynamic:
            obstacles = res["obstacles_start"][index]
            plan = shortest_path(start, target, obstacles, width, height, radius=robot_radius, goal_radius=goal_radius)
            if plan.ok:
                wx, wy = zip(*plan.waypoints, strict=True)
                ax.plot(wx, wy, "--", color="k", lw=1.0, zorder=2, label=f"optimum {plan.length:.1f}")
    xy = np.asarray(res["positions"][index, : int(res["steps"][index]) + 1])
    color = color if color is not None else OUTCOME_COLORS[outcome_of(res, index)]
    ax.plot(xy[:, 0], xy[:, 1], "-", color=color, lw=1.4, alpha=0.85, zorder=3, label=label)
    ax.plot(*start, "o", color="tab:green", ms=5, zorder=4)
    ax.plot(*target, "*", color="tab:red", ms=11, zorder=4)
    if title is not None:
        ax.set_title(title, fontsize=8)
    ax.tick_params(labelsize=6)
    if legend and ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower right", fontsize=6)


def draw_episodes(
    ax: Any, res: Any, indices: Iterable[int], env: Any, optimum: bool = True, title: str | None = None
) -> None:
    """Episodes ``indices`` of ``res`` over one field with :func:`draw_episode` (the first one's obstacles
    and optimum; paths coloured by outcome, each outcome in the legend once). ``env`` supplies ``width``,
    ``height``, ``dynamic``, ``robot_radius``, ``goal_radius`` (and, on a polygon field, the field:
    :func:`~rsac_rl.evaluation.field_drawing.env_field`)."""
    seen: set[str] = set()
    field = env_field(env)
    for j, i in enumerate(indices):
        o = outcome_of(res, i)
        draw_episode(
            ax,
            res,
            i,
            env.width,
            env.height,
            dynamic=bool(getattr(env, "dynamic", False)),
            robot_radius=float(getattr(env, "robot_radius", 0.0)),
            optimum=optimum,
            goal_radius=float(getattr(env, "goal_radius", 0.0)),
            background=j == 0,
            label=o if o not in seen else None,
            legend=False,
            field=field,
        )
        seen.add(o)
    if title is not None:
        ax.set_title(title, fontsize=9)
    if ax.get_legend_handles_labels()[0] and field is not None:  # below the field: it fills its bounding box
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=4, fontsize=7, frameon=False)
    elif ax.get_legend_handles_labels()[0]:
        ax.legend(loc="lower right", fontsize=7)


def plot_paths(rollouts: dict[str, Any], out_dir: str | Path, env: Any, max_paths: int = 8) -> list[Path]:
    """One PNG per target (``out_dir/path_<x>_<y>.png``): up to ``max_paths`` evaluated episodes of
    ``rollouts`` (``{target_key: episode results [N]}``) drawn with :func:`draw_episodes` (dynamic fields:
    obstacles where they were when the first episode ended, its start layout dashed; static: the first
    episode's exact optimum). ``env`` supplies the field geometry; a polygon field is drawn in metres with a
    scale bar, in a figure of its aspect. Returns the written paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    field = env_field(env)
    aspect = 1.0 if field is None else min(3.0, max(1 / 3, field.height / max(field.width, 1e-9)))
    size = (5.0, 5.0) if field is None else ((5.5, 5.5 * aspect + 0.6) if aspect <= 1 else (5.5 / aspect + 0.6, 5.5))
    for key, res in rollouts.items():
        fig = Figure(figsize=size, dpi=110)
        ax = fig.add_subplot()
        success = res["success"]
        sr = float(success.float().mean())
        pl = float(res["path_length"][success].mean()) if success.any() else float("nan")
        n = min(max_paths, res["steps"].shape[0])
        draw_episodes(ax, res, range(n), env, title=f"target {key}: success {sr:.2f}, path {pl:.1f}")
        p = out_dir / f"path_{key.replace(',', '_')}.png"
        fig.savefig(p, bbox_inches="tight")
        written.append(p)
    return written
