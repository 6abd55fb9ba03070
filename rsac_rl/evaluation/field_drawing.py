"""Polygon fields on a matplotlib axes: the boundary, polygon / circle / rectangle obstacles in metres with a
scale bar, obstacles where an episode's bounding boxes put them, dashed start layouts and the exact optimum.

:func:`draw_field_shapes` draws one :class:`~rsac_rl.fields.Field` on an axes (one patch per obstacle,
each tagged with a ``gid``: ``"boundary"``, ``"polygon"``, ``"circle"``, ``"rectangle"``; the scale bar is
an ``AnchoredSizeBar`` with gid ``"scalebar"``). The evaluator's path figures
(:mod:`rsac_rl.evaluation.figures`, ``plots/path_*.png``) draw an env's polygon field with these helpers:
:func:`env_field` (the :class:`Field` a :class:`~rsac_rl.envs.FieldEnv` steps, None in rectangle worlds),
:func:`field_at` (the field with its obstacles where an episode's ``[K, 4]`` bounding boxes put them),
:func:`draw_field_outlines` (dashed obstacles: where moving ones were at the start) and
:func:`field_optimum` (the exact shortest path of :mod:`rsac_rl.planning.polygon_planner`).

Whole figures of a field file (:func:`~rsac_rl.analysis.field_figures.field_figure`,
:func:`~rsac_rl.analysis.field_figures.plot_field_file`) are in :mod:`rsac_rl.analysis.field_figures`, which
re-exports these helpers under their old names. No pyplot here: importing this module leaves a notebook's
backend alone.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.patches import Circle, Polygon, Rectangle
from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

from rsac_rl.fields import Field

__all__ = [
    "GROUND_COLOR",
    "OBSTACLE_COLOR",
    "OFFSET_TOL",
    "draw_field_outlines",
    "draw_field_shapes",
    "draw_scale_bar",
    "env_field",
    "field_at",
    "field_optimum",
    "nice_length",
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
