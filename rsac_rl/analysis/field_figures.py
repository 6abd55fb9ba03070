"""Pictures of real fields: the boundary, polygon / circle / rectangle obstacles in metres with a scale bar,
optionally a planned path and a robot's path.

:func:`draw_field_shapes` draws one :class:`~rsac_rl.fields.Field` on an axes (one patch per obstacle,
each tagged with a ``gid``: ``"boundary"``, ``"polygon"``, ``"circle"``, ``"rectangle"``; the scale bar is
an ``AnchoredSizeBar`` with gid ``"scalebar"``); :func:`field_figure` makes a whole
:class:`matplotlib.figure.Figure` (no pyplot, so importing this module leaves a notebook's backend
alone); :func:`plot_field_file` opens a field file, plans the exact shortest path and writes the PNG, and
its result shows itself in a notebook.

The evaluator's pictures (:mod:`rsac_rl.analysis.figures`) draw an env's polygon field with these helpers:
:func:`env_field` (the :class:`Field` a :class:`~rsac_rl.envs.FieldEnv` steps, None in rectangle worlds),
:func:`field_at` (the field with its obstacles where an episode's ``[K, 4]`` bounding boxes put them),
:func:`draw_field_outlines` (dashed obstacles: where moving ones were at the start) and
:func:`field_optimum` (the exact shortest path of :mod:`rsac_rl.planning.polygon_planner`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

from rsac_rl.fields import Field, read_field

__all__ = [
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

OBSTACLE_COLOR = "0.45"
GROUND_COLOR = "#eef3e2"
#: Obstacle offsets below this many metres are read as 0 (the env stores its bounding boxes in float32).
OFFSET_TOL = 1e-3


def nice_length(span: float) -> float:
    """A round scale-bar length (1, 2 or 5 times a power of ten) of about a fifth of ``span`` metres."""
    if not (math.isfinite(span) and span > 0):
        return 1.0
    target = span / 5
    p = 10 ** math.floor(math.log10(target))
    return max(m * p for m in (1, 2, 5) if m * p <= target)


def draw_scale_bar(ax: Any, span: float, loc: str = "lower left") -> AnchoredSizeBar:
    """A scale bar of :func:`nice_length` ``(span)`` metres labelled ``"<n> m"`` on ``ax`` (data units: metres)."""
    n = nice_length(span)
    bar = AnchoredSizeBar(
        ax.transData, n, f"{n:g} m", loc, pad=0.4, borderpad=0.6, sep=3, frameon=True, size_vertical=span / 150
    )
    bar.patch.set_alpha(0.8)
    bar.set_gid("scalebar")
    ax.add_artist(bar)
    return bar


def draw_field_shapes(ax: Any, field: Field, scale_bar: bool = True, color: str = OBSTACLE_COLOR) -> dict[str, list]:
    """``field`` on ``ax`` in its local metres: the boundary (outlined, light ground), one patch per obstacle.

    Returns:
        ``{"boundary": [patch], "polygon": [...], "circle": [...], "rectangle": [...], "scalebar": [bar]}``, the
        artists drawn (one per obstacle of each kind, in the field's order; ``scalebar`` empty without one).
    """
    out: dict[str, list] = {k: [] for k in ("boundary", "polygon", "circle", "rectangle", "scalebar")}
    ground = Polygon(np.asarray(field.boundary), closed=True, fc=GROUND_COLOR, ec="k", lw=1.2, zorder=0)
    out["boundary"].append(ground)
    for ring in field.polygons:
        out["polygon"].append(Polygon(np.asarray(ring), closed=True, fc=color, ec="0.25", lw=0.5, zorder=1))
    for cx, cy, r in field.discs:
        out["circle"].append(Circle((cx, cy), r, fc="#5a8a3a" if r >= 0.5 else "0.2", ec="none", zorder=1))
    for x, y, w, h in field.rectangles:
        out["rectangle"].append(Rectangle((x, y), w, h, fc=color, ec="0.25", lw=0.5, zorder=1))
    for kind in ("boundary", "polygon", "circle", "rectangle"):
        for patch in out[kind]:
            patch.set_gid(kind)
            ax.add_patch(patch)
    pad = 0.03 * max(field.width, field.height)
    ax.set_xlim(-pad, field.width + pad)
    ax.set_ylim(-pad, field.height + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)", fontsize=7)
    ax.set_ylabel("y (m)", fontsize=7)
    ax.tick_params(labelsize=6)
    if scale_bar:
        out["scalebar"].append(draw_scale_bar(ax, max(field.width, field.height)))
    return out


def env_field(env: Any) -> Field | None:
    """The polygon :class:`Field` that ``env`` (a :class:`~rsac_rl.envs.FieldEnv`, or anything with
    ``layout.field`` / a ``field`` attribute) steps; None where it takes the rectangle step (the paper map,
    random and rectangle layouts), so rectangle worlds keep their own pictures."""
    own = getattr(env, "field", None)
    if isinstance(own, Field):
        return own
    field = getattr(getattr(env, "layout", None), "field", None)
    if not isinstance(field, Field):
        return None
    from rsac_rl.envs.polygon_geometry import uses_polygons

    return field if uses_polygons(field, float(getattr(env, "robot_radius", 0.0) or 0.0)) else None


def field_at(field: Field, obstacles: Any) -> Field:
    """``field`` with its obstacles where ``obstacles`` ``[K, 4]`` (the env's bounding boxes x, y, w, h in its
    order: polygons, rectangles, circles) puts them; ``field`` itself when nothing moved (or ``K`` differs)."""
    from rsac_rl.envs.layouts import field_bounding_boxes
    from rsac_rl.planning.field_variants import translated_field

    base = np.asarray(field_bounding_boxes(field), dtype=np.float64).reshape(-1, 4)
    boxes = np.asarray(obstacles, dtype=np.float64).reshape(-1, 4)
    if boxes.shape != base.shape:
        return field
    off = boxes[:, :2] - base[:, :2]
    off[np.abs(off) < OFFSET_TOL] = 0.0
    return translated_field(field, off)


def draw_field_outlines(ax: Any, field: Field, lw: float = 0.8) -> list:
    """``field``'s obstacles as dashed outlines (gid ``"outline"``); returns the patches."""
    style = {"fill": False, "ls": "--", "ec": "0.3", "lw": lw, "zorder": 1, "gid": "outline"}
    patches: list = [Polygon(np.asarray(ring), closed=True, **style) for ring in field.polygons]
    patches += [Circle((cx, cy), r, **style) for cx, cy, r in field.discs]
    patches += [Rectangle((x, y), w, h, **style) for x, y, w, h in field.rectangles]
    for patch in patches:
        ax.add_patch(patch)
    return patches


def field_optimum(
    field: Field, start: Sequence[float], target: Sequence[float], radius: float = 0.0, goal_radius: float = 0.0
) -> Any:
    """The exact shortest path of a disk robot of ``radius`` from ``start`` to within ``goal_radius`` of
    ``target`` on ``field`` (:func:`rsac_rl.planning.polygon_planner.shortest_path`, the optimum ``eval.json``
    reports): a ``Plan`` with ``length`` (inf: none), ``path`` ``[P, 2]`` and ``ok``."""
    from rsac_rl.planning.polygon_planner import shortest_path

    s, t = (np.asarray(p, dtype=np.float64).reshape(2) for p in (start, target))
    return shortest_path(field, s, t, radius=radius, goal_radius=goal_radius)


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
