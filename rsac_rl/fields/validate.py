"""Validation of fields: one-line :class:`FieldError` messages that name the file and the problem.

Everything a reader or a user can get wrong about a field ends here as a :class:`FieldError` (a
:class:`~rsac_rl.configs.ConfigError`, so the CLIs print it as one line and exit 2): an unclosed or
self-intersecting ring, a ring of fewer than three distinct vertices, an obstacle outside the boundary,
a start or target outside the field or inside an obstacle (:func:`check_point`), a field too narrow for
the robot (:func:`check_reachable`).

Repairs (the only ones; nothing else is silently changed): duplicate consecutive vertices are dropped
(logged at INFO), a ring given with its closing vertex is stored open, and rings are stored
counter-clockwise. A self-intersecting ring is never repaired (``buffer(0)`` / ``make_valid`` would
guess which part the user meant): it is an error naming the point where it crosses itself.
"""

from __future__ import annotations

import logging
import math
import re
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING

import numpy as np
import shapely
from shapely.validation import explain_validity

from rsac_rl.configs import ConfigError

if TYPE_CHECKING:
    from rsac_rl.fields.model import Field

log = logging.getLogger(__name__)

__all__ = ["FieldError", "check_point", "check_reachable", "clean_ring", "fail"]

Ring = tuple[tuple[float, float], ...]


class FieldError(ConfigError):
    """A field (file, YAML mapping or point in it) is invalid; the message is one line naming the source."""


def fail(source: str, problem: str) -> FieldError:
    """The :class:`FieldError` ``"<source>: <problem>"``, on one line (newlines and runs of spaces folded)."""
    return FieldError(" ".join(f"{source}: {problem}".split()))


def _fmt(xy: Iterable[float]) -> str:
    """``(x, y)`` with up to 6 significant digits, for messages."""
    return "(" + ", ".join(f"{v:.6g}" for v in xy) + ")"


def clean_ring(coords: Sequence[Sequence[float]], what: str, source: str, *, require_closed: bool = False) -> Ring:
    """Check and normalise one polygon ring.

    Args:
        coords: ``[N, 2+]`` positions (a third coordinate, e.g. GeoJSON's altitude, is dropped).
        what: the ring's name in messages (``"the boundary"``, ``"feature 3 ring 0"``).
        source: the file or mapping the ring came from (first word of the message).
        require_closed: the ring must repeat its first position last (RFC 7946); otherwise either is fine.

    Returns:
        The ring as ``M >= 3`` distinct ``(x, y)`` vertices, open (no closing repeat), counter-clockwise.

    Raises:
        FieldError: not a list of numeric positions, non-finite values, unclosed (with ``require_closed``),
            fewer than 3 distinct vertices, zero area, or self-intersecting.
    """
    try:
        pts = [(float(p[0]), float(p[1])) for p in coords]
    except (TypeError, ValueError, IndexError, KeyError):
        raise fail(source, f"{what}: positions must be [x, y] numbers") from None
    if not pts:
        raise fail(source, f"{what}: empty ring")
    if not all(math.isfinite(v) for p in pts for v in p):
        raise fail(source, f"{what}: non-finite coordinate")
    if require_closed and (len(pts) < 2 or pts[0] != pts[-1]):
        raise fail(source, f"{what}: ring is not closed (first position {_fmt(pts[0])} != last {_fmt(pts[-1])})")
    if len(pts) > 1 and pts[0] == pts[-1]:
        pts = pts[:-1]
    dedup = [p for i, p in enumerate(pts) if p != pts[i - 1]] if len(pts) > 1 else pts
    if len(dedup) < len(pts):
        log.info("%s: %s: dropped %d duplicate consecutive vertices", source, what, len(pts) - len(dedup))
    if len(dedup) < 3:
        raise fail(source, f"{what}: a ring needs at least 3 distinct vertices, got {len(dedup)}")
    poly = shapely.Polygon(dedup)
    if not poly.is_valid:
        why = re.sub(
            r"\[(\S+) (\S+)\]$", lambda m: f" at ({float(m[1]):.9g}, {float(m[2]):.9g})", explain_validity(poly)
        )
        raise fail(source, f"{what}: invalid ring: {why}")
    if not poly.area > 0:
        raise fail(source, f"{what}: ring has zero area")
    if not poly.exterior.is_ccw:
        dedup.reverse()
    return tuple(dedup)


def check_obstacles_inside(field: Field) -> None:
    """Every obstacle must overlap the field (a piece outside is fine: a tree on the fence line).

    Raises:
        FieldError: an obstacle lies wholly outside the boundary (most likely wrong coordinates).
    """
    inner = field.shape
    shapely.prepare(inner)
    named: list[tuple[str, shapely.Geometry]] = []
    named += [(f"polygon {i} at {_fmt(p[0])}", shapely.Polygon(p)) for i, p in enumerate(field.polygons)]
    named += [(f"circle {i} at {_fmt(c[:2])}", shapely.Point(c[:2]).buffer(c[2], 8)) for i, c in enumerate(field.discs)]
    named += [(f"rectangle {i} at {_fmt(r[:2])}", shapely.box(*_xyxy(r))) for i, r in enumerate(field.rectangles)]
    for name, geom in named:
        if not inner.intersects(geom) or inner.intersection(geom).area <= 0:
            raise fail(field.name, f"obstacle {name} lies outside the field boundary")


def _xyxy(r: Sequence[float]) -> tuple[float, float, float, float]:
    """``(x, y, w, h)`` -> ``(x0, y0, x1, y1)``."""
    return r[0], r[1], r[0] + r[2], r[1] + r[3]


def check_point(field: Field, xy: Sequence[float], what: str, radius: float = 0.0, clearance: float = 0.0) -> None:
    """A start or target must be free: inside the field, in no obstacle, ``radius + clearance`` clear of both.

    On an edge counts as free (as in the planners); circles count as their circumscribed polygons.

    Args:
        field: the field; xy: ``(x, y)`` in its local metres; what: ``"start"`` / ``"target"``.
        radius, clearance: the robot's radius and the extra margin the planner keeps.

    Raises:
        FieldError: naming ``field.name``, the point, why it is not free and what to do (:func:`_what_to_do`:
            the field's extent in metres, ``<what>=random`` for a config key such as ``env.start``, and a free
            point inside).
    """
    try:
        x, y = (float(v) for v in xy)
    except (TypeError, ValueError):
        raise fail(field.name, f"{what} must be [x, y], got {xy!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise fail(field.name, f"{what} {_fmt((x, y))} is not finite")
    tol = 1e-9 * max(field.width, field.height, 1.0)
    pt = shapely.Point(x, y)
    if field.shape.distance(pt) > tol:
        raise fail(
            field.name, f"{what} {_fmt((x, y))} is outside the field; {_what_to_do(field, what, radius + clearance)}"
        )
    if not bool(field.contains(np.array([[x, y]]))[0]):
        raise fail(
            field.name, f"{what} {_fmt((x, y))} is inside an obstacle; {_what_to_do(field, what, radius + clearance)}"
        )
    grow = float(radius) + float(clearance)
    if grow > 0 and not bool(field.contains(np.array([[x, y]]), grow)[0]):
        where = "an obstacle or the field boundary" if field.contain_body else "an obstacle"
        raise fail(
            field.name,
            f"{what} {_fmt((x, y))} is closer than {grow:g} m (robot radius + clearance) to {where}; "
            + _what_to_do(field, what, grow),
        )


def _what_to_do(field: Field, what: str, grow: float) -> str:
    """The hint that ends a bad-point message: the field's extent (local metres, origin at the lower-left
    corner of its bounding box), random starts and targets where ``what`` is a config key (``env.start``),
    and a free point inside (:func:`_free_point`), e.g. ``"the field spans x 0 to 90.0 m, y 0 to 80.0 m (local
    metres): use env.start=random env.target=random, or a free point such as env.start=[4.5,4.0]"``."""
    extent = f"the field spans x 0 to {field.width:.1f} m, y 0 to {field.height:.1f} m (local metres)"
    pt = _free_point(field, grow + 1.0, upper_right="target" in what)
    if "." in what:  # a config key: env.start, env.target
        prefix = what.rsplit(".", 1)[0]
        hint = f"{extent}: use {prefix}.start=random {prefix}.target=random"
        return hint if pt is None else f"{hint}, or a free point such as {what}=[{pt[0]:g},{pt[1]:g}]"
    return f"{extent}: pick a free point" + ("" if pt is None else f" such as ({pt[0]:g}, {pt[1]:g})")


def _free_point(field: Field, grow: float, upper_right: bool, n: int = 24) -> tuple[float, float] | None:
    """A free point (``grow`` clear of every obstacle and, for a ``contain_body`` field, of the boundary) on an
    ``n x n`` grid over the field's bounding box, rounded to 0.1 m: the one nearest the lower-left corner (a
    start, like the default ``(0, 0)``), or the upper-right corner (a target); None where no grid point is free."""
    xs = np.round(np.linspace(0.0, field.width, n + 2)[1:-1], 1)
    ys = np.round(np.linspace(0.0, field.height, n + 2)[1:-1], 1)
    pts = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
    free = pts[np.asarray(field.contains(pts, grow), dtype=bool)]
    if not len(free):
        return None
    corner = np.array([field.width, field.height]) if upper_right else np.zeros(2)
    x, y = free[np.argmin(np.linalg.norm(free - corner, axis=-1))]
    return float(x), float(y)


def check_reachable(
    field: Field, start: Sequence[float], target: Sequence[float], radius: float = 0.0, clearance: float = 0.0
) -> None:
    """The start and the target must be free (:func:`check_point`) and joined by free space.

    Raises:
        FieldError: the grown free space is empty (the field is too narrow for the robot), or the start and
            the target lie in different pieces of it (too narrow somewhere between them).
    """
    grow = float(radius) + float(clearance)
    free = field.grown(grow)
    if free.is_empty:
        raise fail(field.name, f"field too narrow for a robot of radius {radius:g} m + clearance {clearance:g} m")
    check_point(field, start, "start", radius, clearance)
    check_point(field, target, "target", radius, clearance)
    tol = 1e-9 * max(field.width, field.height, 1.0)
    parts = list(getattr(free, "geoms", [free]))
    s, t = shapely.Point(*map(float, start)), shapely.Point(*map(float, target))
    part_s = [i for i, p in enumerate(parts) if p.distance(s) <= tol]
    part_t = [i for i, p in enumerate(parts) if p.distance(t) <= tol]
    if not set(part_s) & set(part_t):
        raise fail(
            field.name,
            f"start {_fmt(start)} and target {_fmt(target)} are not connected: the field is too narrow between "
            f"them for a robot of radius {radius:g} m + clearance {clearance:g} m",
        )
