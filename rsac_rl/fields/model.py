"""The field model: a boundary polygon with polygon, circle and rectangle obstacles, in local metres.

A :class:`Field` is static geometry in a local frame whose origin is the lower-left corner of the
boundary's bounding box, so the boundary spans ``[0, width] x [0, height]``; units are metres (for a
field read from lon/lat: grid metres of a UTM zone, within 0.1 % of ground metres). ``crs`` and
``origin`` convert back to lon/lat (:meth:`Field.to_lonlat`).

Growing by a robot radius (:meth:`Field.grown`): the free space of a disk robot of radius ``g`` is the
boundary eroded by ``g`` minus the obstacles dilated by ``g``. Polygons and rectangles are grown with
shapely's buffer and a **mitre** join (``mitre_limit`` :data:`MITRE_LIMIT`):

* it is conservative: a mitred corner contains the round one (the exact Minkowski sum with the disk),
  so a path in the grown free space keeps the whole robot clear. A round join would not: shapely places
  its arc vertices *on* the arc, and the chords between them cut into the robot's clearance;
* an axis-aligned rectangle stays the rectangle grown by ``g`` on every side, exactly the obstacles of
  today's rectangle planner (:mod:`rsac_rl.planning.visgraph`), so rectangles stay a special case;
* one vertex per corner keeps the visibility graph small. The price: at a convex corner where a path
  turns by ``phi`` the mitre adds at most ``g (2 tan(phi / 2) - phi)`` over the round corner; corners
  sharper than 60 degrees are bevelled at ``MITRE_LIMIT * g`` (still outside the disk).

Circles ``(cx, cy, r)`` have no corners: they become regular ``n``-gons *circumscribed* about the circle
of radius ``r + g`` (``n = circle_sides``, default :data:`CIRCLE_SIDES`), so the robot never touches the
true circle, and the part of a shortest path that wraps around one is at most ``1 / cos(pi / n)``
longer than around the circle (``n = 32``: 0.48 %; the straight parts are not affected).

``contain_body`` says whether the boundary is eroded too: True (real fields) keeps the whole robot
inside the boundary; False (:meth:`Field.rectangle`, the paper world) only its centre, as today's env
and rectangle planner do. Holes of a boundary become obstacles in :attr:`Field.polygons`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
import shapely

from rsac_rl.fields.validate import check_obstacles_inside, clean_ring, fail

__all__ = ["CIRCLE_SIDES", "MITRE_LIMIT", "Field", "circle_polygon"]

#: Sides of the circumscribed polygon standing in for a circle (length bound: factor 1 / cos(pi / n) on arcs).
CIRCLE_SIDES = 32
#: Mitre limit of every buffer: corners whose mitre would reach farther than this many radii are bevelled
#: (>= sqrt(2), so a rectangle's corners are never bevelled).
MITRE_LIMIT = 2.0

Ring = tuple[tuple[float, float], ...]


def circle_polygon(cx: float, cy: float, r: float, sides: int = CIRCLE_SIDES) -> shapely.Polygon:
    """The regular ``sides``-gon circumscribed about the circle ``(cx, cy, r)`` (vertices at ``r / cos(pi / n)``).

    The first vertex is at angle ``pi / n``, so ``sides = 4`` gives the circle's axis-aligned bounding square.
    """
    n = int(sides)
    if n < 3:
        raise ValueError(f"circle_sides must be >= 3, got {sides}")
    a = (2 * np.arange(n) + 1) * math.pi / n
    rr = r / math.cos(math.pi / n)
    return shapely.Polygon(np.stack([cx + rr * np.cos(a), cy + rr * np.sin(a)], -1))


def _floats(values: Sequence[float], n: int, what: str, source: str) -> tuple[float, ...]:
    """``n`` finite floats from ``values`` or a :class:`FieldError` naming ``what``."""
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise fail(source, f"{what} must be {n} numbers, got {values!r}") from None
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise fail(source, f"{what} must be {n} finite numbers, got {list(values)!r}")
    return out


@dataclass(frozen=True)
class Field:
    """A field in local metres: boundary polygon and obstacles (hashable: planners cache per field).

    Attributes:
        boundary: ``[N, 2]`` vertices of the boundary ring (non-convex allowed; stored open and CCW). Its
            bounding box must start at ``(0, 0)``.
        polygons: obstacle rings, each ``[M, 2]`` (convex or not; open, CCW); holes of the boundary go here.
        discs: circles ``(cx, cy, r)``, ``r > 0`` (trees, poles). Named ``discs`` because :meth:`circles`
            is their ``[C, 3]`` array.
        rectangles: axis-aligned rectangles ``(x, y, w, h)``, lower-left corner and size (``w, h > 0``).
        name: where the field came from (a file path, ``"paper"``); the first word of every error message.
        crs: the projected CRS of the local frame (e.g. ``"EPSG:32632"``), None for a purely local field.
        origin: the local origin's coordinates in ``crs`` (easting, northing).
        contain_body: True: the robot's whole body stays inside the boundary (the boundary is eroded by
            the robot radius); False: only its centre (the paper world's rule).
    """

    boundary: Ring
    polygons: tuple[Ring, ...] = ()
    discs: tuple[tuple[float, float, float], ...] = ()
    rectangles: tuple[tuple[float, float, float, float], ...] = ()
    name: str = "field"
    crs: str | None = None
    origin: tuple[float, float] = (0.0, 0.0)
    contain_body: bool = True

    def __post_init__(self) -> None:
        src = self.name
        put = object.__setattr__
        put(self, "boundary", clean_ring(self.boundary, "the boundary", src))
        put(self, "polygons", tuple(clean_ring(p, f"polygon {i}", src) for i, p in enumerate(self.polygons)))
        discs = tuple(_floats(c, 3, f"circle {i} (cx, cy, r)", src) for i, c in enumerate(self.discs))
        rects = tuple(_floats(r, 4, f"rectangle {i} (x, y, w, h)", src) for i, r in enumerate(self.rectangles))
        for i, c in enumerate(discs):
            if c[2] <= 0:
                raise fail(src, f"circle {i} at ({c[0]:g}, {c[1]:g}) needs a radius > 0, got {c[2]:g}")
        for i, r in enumerate(rects):
            if r[2] <= 0 or r[3] <= 0:
                raise fail(src, f"rectangle {i} must have positive width and height, got {list(r)}")
        put(self, "discs", discs)
        put(self, "rectangles", rects)
        put(self, "origin", _floats(self.origin, 2, "origin", src))
        x0, y0, x1, y1 = self.shape.bounds
        if max(abs(x0), abs(y0)) > 1e-9 * max(x1 - x0, y1 - y0, 1.0):
            raise fail(
                src, f"the boundary's bounding box must start at (0, 0) (the local origin), got ({x0:g}, {y0:g})"
            )
        check_obstacles_inside(self)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def rectangle(
        cls,
        width: float,
        height: float,
        obstacles: Sequence[Sequence[float]] = (),
        name: str = "rectangle",
        contain_body: bool = False,
    ) -> Field:
        """The paper world: the field ``[0, width] x [0, height]`` with ``[K, 4]`` rectangles ``(x, y, w, h)``.

        ``contain_body`` defaults to False, today's rule (the robot's centre stays in the field).
        """
        w, h = _floats((width, height), 2, "width, height", name)
        if w <= 0 or h <= 0:
            raise fail(name, f"width and height must be > 0, got {w:g}, {h:g}")
        ring = ((0.0, 0.0), (w, 0.0), (w, h), (0.0, h))
        return cls(ring, rectangles=tuple(tuple(o) for o in obstacles), name=name, contain_body=contain_body)

    # ------------------------------------------------------------------ geometry
    @cached_property
    def shape(self) -> shapely.Polygon:
        """The boundary as a shapely polygon (no holes: they are obstacles)."""
        return shapely.Polygon(self.boundary)

    @property
    def width(self) -> float:
        """Width of the boundary's bounding box (its x extent), metres."""
        return float(self.shape.bounds[2])

    @property
    def height(self) -> float:
        """Height of the boundary's bounding box (its y extent), metres."""
        return float(self.shape.bounds[3])

    @property
    def is_rectangle(self) -> bool:
        """The paper's special case: the boundary is ``[0, width] x [0, height]`` and only rectangles are obstacles."""
        box = shapely.box(0.0, 0.0, self.width, self.height)
        return not self.polygons and not self.discs and self.shape.symmetric_difference(box).area == 0

    def obstacle_shapes(self, radius: float = 0.0, circle_sides: int = CIRCLE_SIDES) -> list[shapely.Polygon]:
        """Every obstacle grown by ``radius`` (mitre join; circles circumscribed): polygons, circles, rectangles."""
        g = float(radius)
        out = [shapely.Polygon(p) for p in self.polygons]
        if g > 0:
            out = [p.buffer(g, join_style="mitre", mitre_limit=MITRE_LIMIT) for p in out]
        out += [circle_polygon(cx, cy, r + g, circle_sides) for cx, cy, r in self.discs]
        out += [shapely.box(x - g, y - g, x + w + g, y + h + g) for x, y, w, h in self.rectangles]
        return out

    def grown(self, radius: float = 0.0, circle_sides: int = CIRCLE_SIDES) -> shapely.Geometry:
        """The free space of a disk robot of ``radius`` (its centre's allowed region; cached per field).

        The boundary eroded by ``radius`` (only with ``contain_body``) minus every obstacle dilated by it
        (see the module docstring for the join style and the circles). Closed: touching is allowed.

        Returns:
            A shapely ``Polygon`` or ``MultiPolygon`` (several pieces where the robot cannot pass), empty when
            the field is too narrow for the robot.
        """
        if not (math.isfinite(radius) and radius >= 0):
            raise ValueError(f"radius must be a finite number >= 0, got {radius!r}")
        return _grown(self, float(radius), int(circle_sides))

    def free_space(self) -> shapely.Geometry:
        """The free space of a point robot: the boundary minus the obstacles (``grown(0)``)."""
        return self.grown(0.0)

    def contains(self, points: np.ndarray, radius: float = 0.0) -> np.ndarray:
        """Which points are free for a robot of ``radius`` (vectorised; on an edge counts as free).

        Args:
            points: ``[N, 2]`` (or ``[2]``) local coordinates.
            radius: the robot radius (0: a point).

        Returns:
            ``[N]`` bool (a scalar bool array for one ``[2]`` point).
        """
        p = np.asarray(points, dtype=np.float64)
        free = self.grown(radius)
        return shapely.intersects_xy(free, p[..., 0], p[..., 1])

    # ------------------------------------------------------------------ arrays for a batched step
    def edge_segments(self, rectangles: bool = True) -> np.ndarray:
        """Every edge of the boundary and of the obstacle polygons as ``[E, 4]`` float32 ``(x0, y0, x1, y1)``.

        Boundary edges first (CCW), then each polygon's (CCW), then each rectangle's 4 (unless
        ``rectangles=False``, for a step that tests rectangles on their own). Circles are in :meth:`circles`.
        """
        rings = [self.boundary, *self.polygons]
        if rectangles:
            rings += [((x, y), (x + w, y), (x + w, y + h), (x, y + h)) for x, y, w, h in self.rectangles]
        segs = [np.concatenate([np.asarray(r), np.roll(np.asarray(r), -1, axis=0)], 1) for r in rings]
        return np.concatenate(segs, 0).astype(np.float32).reshape(-1, 4)

    def circles(self) -> np.ndarray:
        """The circles as ``[C, 3]`` float32 ``(cx, cy, r)`` (true radii, not grown)."""
        return np.asarray(self.discs, dtype=np.float32).reshape(-1, 3)

    def rects(self) -> np.ndarray:
        """The rectangles as ``[R, 4]`` float32 ``(x, y, w, h)``."""
        return np.asarray(self.rectangles, dtype=np.float32).reshape(-1, 4)

    # ------------------------------------------------------------------ coordinates
    def _transformer(self, inverse: bool):  # noqa: ANN202 (a pyproj.Transformer)
        if self.crs is None:
            raise fail(self.name, "the field has no CRS, so it has no lon/lat (it was not read from a map)")
        return _transformer(self.crs, inverse)

    def to_lonlat(self, xy: np.ndarray) -> np.ndarray:
        """Local metres ``[N, 2]`` -> lon/lat degrees ``[N, 2]`` (EPSG:4326 axis order lon, lat)."""
        p = np.asarray(xy, dtype=np.float64)
        lon, lat = self._transformer(inverse=True).transform(p[..., 0] + self.origin[0], p[..., 1] + self.origin[1])
        return np.stack([np.asarray(lon), np.asarray(lat)], -1)

    def from_lonlat(self, lonlat: np.ndarray) -> np.ndarray:
        """Lon/lat degrees ``[N, 2]`` -> local metres ``[N, 2]``."""
        p = np.asarray(lonlat, dtype=np.float64)
        x, y = self._transformer(inverse=False).transform(p[..., 0], p[..., 1])
        return np.stack([np.asarray(x) - self.origin[0], np.asarray(y) - self.origin[1]], -1)

    @property
    def origin_lonlat(self) -> tuple[float, float]:
        """The local origin ``(0, 0)`` in lon/lat degrees."""
        lon, lat = self.to_lonlat(np.zeros(2))
        return float(lon), float(lat)


@lru_cache(maxsize=128)
def _grown(field: Field, radius: float, circle_sides: int) -> shapely.Geometry:
    """:meth:`Field.grown`, cached (the field is hashable and immutable)."""
    inner = field.shape
    if field.contain_body and radius > 0:
        inner = inner.buffer(-radius, join_style="mitre", mitre_limit=MITRE_LIMIT)
    obstacles = field.obstacle_shapes(radius, circle_sides)
    free = inner.difference(shapely.union_all(obstacles)) if obstacles else inner
    free = shapely.normalize(free)
    if free.geom_type == "GeometryCollection":  # slivers of lower dimension: keep the polygons
        free = shapely.union_all([g for g in free.geoms if g.geom_type in ("Polygon", "MultiPolygon")])
    shapely.prepare(free)
    return free


@lru_cache(maxsize=32)
def _transformer(crs: str, inverse: bool):  # noqa: ANN202
    """A cached pyproj transformer between ``crs`` and lon/lat (``always_xy``)."""
    from pyproj import Transformer

    a, b = ("EPSG:4326", crs) if not inverse else (crs, "EPSG:4326")
    return Transformer.from_crs(a, b, always_xy=True)
