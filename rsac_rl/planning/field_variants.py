"""Variants of a field the polygon expert plans on: translated to where moving obstacles are now, and with
non-convex polygons grown to clear the env's bevelled pieces; and the point-to-segment distance it follows by."""

from __future__ import annotations

import numpy as np
import shapely

from rsac_rl.fields import MITRE_LIMIT, Field

__all__ = ["PAD", "planning_field", "seg_dist", "translated_field"]

#: Extra growth (metres) of every planned path beyond radius + clearance: float32 steps never graze.
PAD = 1e-2


def translated_field(field: Field, offsets: np.ndarray) -> Field:
    """``field`` with obstacle ``k`` moved by ``offsets[k]`` ``[K, 2]`` (env order: polygons, rectangles,
    circles); ``field`` itself where every offset is 0."""
    off = np.asarray(offsets, dtype=np.float64).reshape(-1, 2)
    if not off.any():
        return field
    kp, kr = len(field.polygons), len(field.rectangles)
    polys = tuple(tuple((x + off[i, 0], y + off[i, 1]) for x, y in p) for i, p in enumerate(field.polygons))
    rects = tuple((x + off[kp + i, 0], y + off[kp + i, 1], w, h) for i, (x, y, w, h) in enumerate(field.rectangles))
    discs = tuple((cx + off[kp + kr + i, 0], cy + off[kp + kr + i, 1], r) for i, (cx, cy, r) in enumerate(field.discs))
    return Field(field.boundary, polys, discs, rects, field.name, field.crs, field.origin, field.contain_body)


def planning_field(field: Field, extra: float) -> Field:
    """``field`` with every non-convex polygon grown by ``extra`` (mitre join, holes filled): what the expert
    plans on, so its paths also clear the env's bevelled convex pieces of those polygons."""
    if extra <= 0:
        return field
    polys = []
    for ring in field.polygons:
        shape = shapely.Polygon(ring)
        if shape.convex_hull.area - shape.area > 1e-9 * max(shape.area, 1.0):
            grown = shape.buffer(extra, join_style="mitre", mitre_limit=MITRE_LIMIT)
            ring = tuple(map(tuple, np.asarray(shapely.Polygon(grown.exterior).exterior.coords)[:-1]))
        polys.append(ring)
    return Field(field.boundary, tuple(polys), field.discs, field.rectangles, field.name, field.crs, field.origin,
                 field.contain_body)  # fmt: skip


def seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances ``[B]`` from points ``p`` to segments ``a -> b`` (all ``[B, 2]``)."""
    ab = b - a
    den = (ab * ab).sum(-1)
    u = np.clip(((p - a) * ab).sum(-1) / np.where(den > 0, den, 1.0), 0.0, 1.0)
    return np.linalg.norm(p - (a + u[:, None] * ab), axis=-1)
