"""Pictures of real fields: a field file drawn in metres with a scale bar, optionally a planned path and a
robot's path.

:func:`field_figure` makes a whole :class:`matplotlib.figure.Figure` of a :class:`~rsac_rl.fields.Field`
(no pyplot, so importing this module leaves a notebook's backend alone); :func:`plot_field_file` opens a
field file, plans the exact shortest path and writes the PNG, and its result shows itself in a notebook.

The axes-level helpers both draw with live in :mod:`rsac_rl.evaluation.field_drawing` (the evaluator's path
figures, ``plots/path_*.png``, use them too, and nothing below :mod:`rsac_rl.analysis` imports it); they
are re-exported here under their old names: :func:`draw_field_shapes` (one patch per obstacle, each tagged
with a ``gid``; an ``AnchoredSizeBar`` scale bar with gid ``"scalebar"``), :func:`draw_scale_bar`,
:func:`nice_length`, :func:`env_field`, :func:`field_at`, :func:`draw_field_outlines` and
:func:`field_optimum`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from rsac_rl.evaluation.field_drawing import (
    GROUND_COLOR,
    OBSTACLE_COLOR,
    OFFSET_TOL,
    draw_field_outlines,
    draw_field_shapes,
    draw_scale_bar,
    env_field,
    field_at,
    field_optimum,
    nice_length,
)
from rsac_rl.fields import Field, read_field

__all__ = [
    "GROUND_COLOR",
    "OBSTACLE_COLOR",
    "OFFSET_TOL",
    "FieldPicture",
    "draw_field_outlines",
    "draw_field_shapes",
    "draw_scale_bar",
    "env_field",
    "field_at",
    "field_figure",
    "field_optimum",
    "nice_length",
    "plot_field_file",
]


def _points(xy: np.ndarray | Sequence[Sequence[float]] | None) -> np.ndarray | None:
    """``[P, 2]`` float64 or None."""
    return None if xy is None else np.asarray(xy, dtype=np.float64).reshape(-1, 2)


def field_figure(
    field: Field,
    planned: np.ndarray | None = None,
    robot: np.ndarray | None = None,
    start: Sequence[float] | None = None,
    target: Sequence[float] | None = None,
    *,
    title: str | None = None,
    planned_label: str = "planned path",
    robot_label: str = "robot path",
    size: float = 6.0,
    dpi: int = 110,
) -> Figure:
    """A figure of ``field`` (:func:`draw_field_shapes`) with optional paths, all in local metres.

    Args:
        field: the field.
        planned: ``[P, 2]`` a planned path (black dashed); robot: ``[T, 2]`` the path a robot drove (blue).
        start, target: ``(x, y)`` drawn as a green dot and a red star (default: the paths' ends).
        title: the axes title (default: the field's name and size).
        size: the longer side of the figure in inches.
    """
    w, h = max(field.width, 1e-9), max(field.height, 1e-9)
    fig = Figure(figsize=(size, max(2.5, size * h / w + 0.6)) if w >= h else (size * w / h + 0.8, size), dpi=dpi)
    ax = fig.add_subplot()
    draw_field_shapes(ax, field)
    styles = ((_points(planned), planned_label, "--", "k"), (_points(robot), robot_label, "-", "tab:blue"))
    paths = [(xy, label, ls, c) for xy, label, ls, c in styles if xy is not None]
    for xy, label, ls, c in paths:
        ax.plot(xy[:, 0], xy[:, 1], ls=ls, color=c, lw=1.4, zorder=3, label=label, gid="path")
    ends = [p[0] for p in paths if len(p[0])]
    start = start if start is not None else (ends[0][0] if ends else None)
    target = target if target is not None else (ends[0][-1] if ends else None)
    if start is not None:
        ax.plot(*np.asarray(start, dtype=float), "o", color="tab:green", ms=6, zorder=4, label="start")
    if target is not None:
        ax.plot(*np.asarray(target, dtype=float), "*", color="tab:red", ms=11, zorder=4, label="target")
    ax.set_title(
        title if title is not None else f"{field.name}: {field.width:.0f} m x {field.height:.0f} m", fontsize=8
    )
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=4, fontsize=6, frameon=False)
    fig.tight_layout()
    return fig


@dataclass(frozen=True)
class FieldPicture:
    """What :func:`plot_field_file` made: the figure, the plan (``length``, ``path [P, 2]`` local metres), the PNG.

    A notebook shows it as the picture (``_repr_png_``).
    """

    figure: Figure
    plan: Any
    png: Path
    field: Field

    def _repr_png_(self) -> bytes:
        """The written PNG's bytes (Jupyter's rich display)."""
        return self.png.read_bytes()


def plot_field_file(
    path: str | Path,
    start: Sequence[float],
    target: Sequence[float],
    out_png: str | Path,
    *,
    radius: float = 0.5,
    clearance: float = 0.0,
    lonlat: bool = False,
    robot_path: np.ndarray | None = None,
) -> FieldPicture:
    """Open a field file (GeoJSON / YAML), plan the exact shortest path and write the picture to ``out_png``.

    Args:
        path: the field file (:func:`rsac_rl.fields.read_field`).
        start, target: ``(x, y)`` in the field's local metres, or ``(lon, lat)`` with ``lonlat``.
        out_png: where the PNG goes (parent folders are made).
        radius, clearance: the robot's radius and the planner's extra margin (obstacles grow by both).
        robot_path: ``[T, 2]`` a policy's path to draw too (local metres, or lon/lat with ``lonlat``).

    Returns:
        :class:`FieldPicture` (figure, plan, png, field).

    Raises:
        FieldError: a bad field file, or a start / target that is outside the field, in an obstacle or cut off.
    """
    from rsac_rl.fields import check_reachable
    from rsac_rl.planning.polygon_planner import shortest_path

    field = read_field(path)
    s, t = (np.asarray(p, dtype=np.float64).reshape(2) for p in (start, target))
    robot = _points(robot_path)
    if lonlat:
        s, t = field.from_lonlat(s), field.from_lonlat(t)
        robot = field.from_lonlat(robot) if robot is not None else None
    check_reachable(field, s, t, radius, clearance)
    plan = shortest_path(field, s, t, radius=radius, clearance=clearance)
    label = f"optimum {plan.length:.1f} m" if plan.ok else "no path"
    fig = field_figure(field, plan.path if plan.ok else None, robot, s, t, planned_label=label)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    return FieldPicture(fig, plan, out, field)
