"""Random real-field generators: ``polygons``, ``orchard`` and ``farmyard`` :class:`~rsac_rl.fields.Field` s.

:func:`generate` ``(kind, seed, radius=...)`` returns a :class:`Field` in local metres (``contain_body``
True, no CRS, name ``"<kind>:<seed>"``):

* ``polygons``: an irregular, usually non-convex star-shaped boundary (6-14 vertices, about 60-300 m a
  side, sometimes a deep notch) with 5-14 obstacles drawn (fewer placed when they do not fit): convex
  polygons (hulls of random points), non-convex star polygons and circles (trees, poles).
* ``orchard``: a block (rotated up to 25 degrees, corners pushed out irregularly) of 4-10 rows of 10-30
  trees (circles 2.5-6 m apart in a row, canopy radius 0.3-0.48 of that, 0.5-2.5 m: often nearly
  touching), rows 5-9 m apart (always wide enough for the robot), a 6-12 m headland all round, 2-10 % of
  the trees missing and often a cross alley through every row. At least 60 m along the rows and 40 m
  across, at most about 210 x 110 m.
* ``farmyard``: a yard (60-150 m, often L-shaped) cut in two by a fence line (0.3 m thick, ending 0.1 m
  past the yard's edge, posts on it) with a single gate, so the gate is the only way between the halves;
  2-5 buildings (axis-aligned rectangles, rotated or L-shaped polygons), a pond (a smooth blob), silos and
  trees (circles).

Seed stream: each kind draws from its own ``numpy.random.Generator`` seeded by a SHA-256 hash of the
kind and the seed (as :mod:`rsac_rl.envs.generators` does for the rectangle generators), so the same
``(kind, seed)`` always gives the same field, and seed ``s`` of one kind has nothing to do with seed ``s``
of another. Coordinates lie on a grid of ``1/64`` m (exact in float32 up to 2**18 m).

Valid and connected **by retry**: obstacles are placed by rejection, each at least ``2 * radius +
passage`` from every other obstacle and from the boundary (the farmyard's fence touches the boundary on
purpose), an obstacle that finds no place in its tries is left out; then the whole field is checked:
:class:`Field` validation passes and the free space :meth:`Field.grown(radius) <Field.grown>` (circles as
the default circumscribed 32-gons) is one connected polygon. A field that fails is drawn again from the
same stream (still deterministic); nothing is repaired.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely

from rsac_rl.fields.model import Field, circle_polygon
from rsac_rl.fields.validate import FieldError

__all__ = ["FIELD_GENERATORS", "KINDS", "free_points", "generate", "generated_field", "parse_generated"]

#: The generator kinds of :func:`generate`.
KINDS = ("polygons", "orchard", "farmyard")
#: The real-field names of ``env.random_layout.generator``: a kind, or ``fields`` (seed ``s`` is kind
#: ``KINDS[s % 3]``: the three kinds in turn).
FIELD_GENERATORS = (*KINDS, "fields")
#: The robot radius and passage every named generated field (``"orchard:12"``) is drawn for: a name is one
#: field wherever it is used (rsac-plan, env.layout, the training pool, evaluation).
NAMED_RADIUS, NAMED_PASSAGE = 0.5, 1.0
#: Coordinate grid (metres).
_Q = 1.0 / 64.0
#: Placement tries per obstacle; whole-field draws before giving up.
_TRIES = 60
_DRAWS = 50


def _stream(kind: str, seed: int) -> np.random.Generator:
    """The generator ``kind``'s own random stream for ``seed``."""
    digest = hashlib.sha256(f"rsac_rl.fields.generator.{kind}:{int(seed)}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def _snap(a: np.ndarray) -> np.ndarray:
    """``a`` rounded to the :data:`_Q` grid."""
    return np.round(np.asarray(a, dtype=np.float64) / _Q) * _Q


def _rot(xy: np.ndarray, angle: float, about: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """``[N, 2]`` points rotated by ``angle`` radians about ``about``."""
    c, s = math.cos(angle), math.sin(angle)
    p = np.asarray(xy, dtype=np.float64) - about
    return np.stack([c * p[:, 0] - s * p[:, 1], s * p[:, 0] + c * p[:, 1]], -1) + about


def _star(rng: np.random.Generator, c: np.ndarray, rx: float, ry: float, n: int, jitter: float) -> np.ndarray:
    """``[n, 2]``: a simple star-shaped ring around ``c``, one vertex per angular sector, radii ``[1 - jitter, 1]``
    of the ellipse ``rx, ry``."""
    a = (np.arange(n) + rng.uniform(0.15, 0.85, n)) * 2 * math.pi / n
    r = rng.uniform(1 - jitter, 1, n)
    return np.stack([c[0] + rx * r * np.cos(a), c[1] + ry * r * np.sin(a)], -1)


def _blob(rng: np.random.Generator, c: np.ndarray, rho: float, n: int = 20) -> np.ndarray:
    """``[n, 2]``: a smooth pond-like ring (low-frequency radius waves) of mean radius ``rho`` around ``c``."""
    a = np.arange(n) * 2 * math.pi / n
    ph = rng.uniform(0, 2 * math.pi, 3)
    r = rho * (1 + 0.22 * np.sin(2 * a + ph[0]) + 0.12 * np.sin(3 * a + ph[1]) + 0.06 * np.sin(5 * a + ph[2]))
    ring = np.stack([r * np.cos(a), r * np.sin(a)], -1) * [1.0, rng.uniform(0.6, 1.0)]
    return _rot(ring, rng.uniform(0, math.pi)) + c


def _box(c: np.ndarray, w: float, h: float, angle: float) -> np.ndarray:
    """``[4, 2]``: the ``w x h`` rectangle centred at ``c`` rotated by ``angle``."""
    ring = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2
    return _rot(ring, angle) + c


def _ell(c: np.ndarray, w: float, h: float, angle: float, rng: np.random.Generator) -> np.ndarray:
    """``[6, 2]``: an L-shaped building (``w x h`` box less one corner quarter-ish), rotated by ``angle``."""
    a, b = w * rng.uniform(0.35, 0.6), h * rng.uniform(0.35, 0.6)
    ring = np.array([[0, 0], [w, 0], [w, b], [a, b], [a, h], [0, h]], dtype=np.float64) - [w / 2, h / 2]
    return _rot(ring, angle) + c


@dataclass
class _Layout:
    """Obstacles being placed: every footprint keeps ``gap`` to the others and lies within ``region``."""

    region: shapely.Geometry
    gap: float
    placed: list[shapely.Geometry] = field(default_factory=list)
    polygons: list[np.ndarray] = field(default_factory=list)
    discs: list[tuple[float, float, float]] = field(default_factory=list)
    rectangles: list[tuple[float, float, float, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        shapely.prepare(self.region)

    def fits(self, geom: shapely.Geometry) -> bool:
        """Whether ``geom`` lies within the region and at least ``gap`` from every placed footprint."""
        if not self.region.contains(geom):
            return False
        return not self.placed or not shapely.dwithin(np.asarray(self.placed), geom, self.gap).any()

    def add(self, geom: shapely.Geometry, kind: str, value: object) -> None:
        """Keep ``geom``'s footprint and the obstacle ``value`` (a ring, a disc or a rectangle)."""
        self.placed.append(geom)
        getattr(self, kind).append(value)

    def place(self, rng: np.random.Generator, draw: Callable[[np.ndarray], tuple[str, object]]) -> bool:
        """Up to :data:`_TRIES` draws of ``draw(centre) -> (kind, value)`` at random centres in the region."""
        x0, y0, x1, y1 = self.region.bounds
        for _ in range(_TRIES):
            c = rng.uniform((x0, y0), (x1, y1))
            kind, value = draw(c)
            geom = _footprint(kind, value)
            if self.fits(geom):
                self.add(geom, kind, value)
                return True
        return False


def _footprint(kind: str, value: object) -> shapely.Geometry:
    """The shapely shape of a ring (``polygons``), disc (``discs``, a circumscribed 16-gon) or rectangle."""
    if kind == "discs":
        cx, cy, r = value  # type: ignore[misc]
        return circle_polygon(cx, cy, r, 16)
    if kind == "rectangles":
        x, y, w, h = value  # type: ignore[misc]
        return shapely.box(x, y, x + w, y + h)
    return shapely.Polygon(value)  # type: ignore[arg-type]


def _field(kind: str, seed: int, ring: np.ndarray, lay: _Layout, extra: Sequence[np.ndarray] = ()) -> Field:
    """Snap everything to the grid, move the boundary's bounding box to the origin and build the Field."""
    ring = _snap(ring)
    o = ring.min(0)
    rings = [_snap(p) - o for p in [*lay.polygons, *extra]]
    discs = [(*(_snap(np.array(d[:2])) - o), float(_snap(d[2]))) for d in lay.discs]
    rects = [(*(_snap(np.array(r[:2])) - o), *map(float, _snap(np.array(r[2:])))) for r in lay.rectangles]
    return Field(
        tuple(map(tuple, (ring - o).tolist())),
        polygons=tuple(tuple(map(tuple, p.tolist())) for p in rings),
        discs=tuple(tuple(map(float, d)) for d in discs),
        rectangles=tuple(tuple(map(float, r)) for r in rects),
        name=f"{kind}:{seed}",
        contain_body=True,
    )


def _polygons(rng: np.random.Generator, seed: int, radius: float, passage: float) -> Field | None:
    """One draw of a ``polygons`` field (None: the eroded boundary is not one piece)."""
    w = rng.uniform(60, 300)
    h = float(np.clip(w * rng.uniform(0.5, 2.0), 60, 300))
    ring = _star(rng, np.array([w, h]) / 2, w / 2, h / 2, int(rng.integers(6, 15)), 0.35)
    if rng.random() < 0.3:  # a deep notch
        k = int(rng.integers(len(ring)))
        ring[k] = (ring[k] - [w / 2, h / 2]) * rng.uniform(0.3, 0.5) + [w / 2, h / 2]
    gap = 2 * radius + passage
    region = shapely.Polygon(ring).buffer(-gap, join_style="mitre")
    if region.geom_type != "Polygon" or region.is_empty:
        return None
    lay = _Layout(region, gap)
    scale = min(w, h)

    def draw(c: np.ndarray) -> tuple[str, object]:
        u, size = rng.random(), max(2.0, scale * rng.uniform(0.06, 0.22))
        if u < 0.35:
            pts = c + _rot(rng.uniform(-0.5, 0.5, (7, 2)) * [size, size * rng.uniform(0.3, 1)], rng.uniform(0, 3.2))
            return "polygons", np.asarray(shapely.MultiPoint(pts).convex_hull.exterior.coords)[:-1]
        if u < 0.65:
            return "polygons", _star(rng, c, size / 2, size / 2 * rng.uniform(0.5, 1), int(rng.integers(5, 10)), 0.6)
        r = rng.uniform(0.5, 3.0) if rng.random() < 0.7 else rng.uniform(0.1, 0.4)
        return "discs", (float(c[0]), float(c[1]), float(r))

    for _ in range(int(rng.integers(5, 15))):
        lay.place(rng, draw)
    return _field("polygons", seed, ring, lay)


def _orchard(rng: np.random.Generator, seed: int, radius: float, passage: float) -> Field | None:
    """One draw of an ``orchard`` field."""
    st = rng.uniform(2.5, 6.0)  # tree spacing in a row
    rc = float(np.clip(st * rng.uniform(0.3, 0.48), 0.5, 2.5))  # canopy radius: neighbours often nearly touch
    sr = max(rng.uniform(5.0, 9.0), 2 * rc + 2 * radius + passage)  # row spacing: alleys always passable
    head = max(rng.uniform(6.0, 12.0), 2 * radius + passage)
    rows = max(int(rng.integers(4, 11)), math.ceil((40 - 2 * (head + rc)) / sr) + 1)  # at least 40 m wide
    per_row = max(int(rng.integers(10, 31)), math.ceil((60 - 2 * (head + rc)) / st) + 1)  # 60 m long
    length, width = (per_row - 1) * st + 2 * (head + rc), (rows - 1) * sr + 2 * (head + rc)
    push = rng.uniform(0, head / 2, (4, 2)) * [[-1, -1], [1, -1], [1, 1], [-1, 1]]  # corners pushed outwards
    ring = np.array([[0, 0], [length, 0], [length, width], [0, width]]) + push
    u = head + rc + st * np.arange(per_row)
    keep = np.ones((rows, per_row), dtype=bool)
    keep &= rng.random((rows, per_row)) >= rng.uniform(0.02, 0.1)  # missing trees
    m = max(1, math.ceil((2 * radius + passage + 2 * rc) / st - 1))  # trees left out for a cross alley
    if rng.random() < 0.6 and per_row >= 8 + m:  # a cross alley through every row
        k = int(rng.integers(3, per_row - 3 - m))
        keep[:, k : k + m] = False
    ii, jj = np.nonzero(keep)
    centres = np.stack([u[jj], head + rc + sr * ii], -1)
    angle = rng.uniform(-25, 25) * math.pi / 180 if rng.random() < 0.7 else 0.0
    ring, centres = _rot(ring, angle), _rot(centres, angle)
    lay = _Layout(shapely.Polygon(ring), 0.0)
    lay.discs = [(float(x), float(y), float(rc)) for x, y in centres]
    return _field("orchard", seed, ring, lay)


def _yard(rng: np.random.Generator) -> np.ndarray:
    """``[N, 2]``: a 60-150 m yard, rectangular or L-shaped, corners jittered by up to 1.5 m."""
    w, h = rng.uniform(60, 150, 2)
    if rng.random() < 0.5:
        a, b = w * rng.uniform(0.25, 0.45), h * rng.uniform(0.25, 0.45)
        ring = np.array([[0, 0], [w, 0], [w, h - b], [w - a, h - b], [w - a, h], [0, h]])
        ring = ring if rng.random() < 0.5 else ring * [-1, 1] + [w, 0]  # the cut corner on either side
    else:
        ring = np.array([[0, 0], [w, 0], [w, h], [0, h]])
    return ring + rng.uniform(-1.5, 1.5, ring.shape)


def _fence(rng: np.random.Generator, yard: shapely.Polygon, radius: float, passage: float):  # noqa: ANN202
    """The fence across the yard: ``(pieces [2 rings], posts [(x, y, r)], gate centre, keep-out)`` or None."""
    x0, y0, x1, y1 = yard.bounds
    across = rng.random() < 0.5  # the fence runs along x (splitting y) or along y
    f, tilt = rng.uniform(0.35, 0.65), rng.uniform(-6, 6) * math.pi / 180
    c = np.array([x0 + (x1 - x0) * (f if not across else 0.5), y0 + (y1 - y0) * (f if across else 0.5)])
    d = np.array([math.cos(tilt), math.sin(tilt)]) if across else np.array([-math.sin(tilt), math.cos(tilt)])
    span = 2 * max(x1 - x0, y1 - y0)
    seg = yard.intersection(shapely.LineString([c - span * d, c + span * d]))
    if seg.geom_type != "LineString":
        return None
    a, b = np.asarray(seg.coords)[[0, -1]]
    n, t, gate_post = np.array([-d[1], d[0]]), 0.3, 0.25
    gate = max(rng.uniform(4.0, 8.0), 2 * radius + passage + 2 * gate_post)
    end_gap = 2 * radius + passage + gate
    total = float(np.linalg.norm(b - a))
    if total < 2 * end_gap + gate:
        return None
    g0 = rng.uniform(end_gap, total - end_gap - gate)
    pieces, posts = [], []
    past = yard.buffer(0.1, join_style="mitre")  # the fence ends 0.1 m past the yard's edge: no sliver after the snap
    for s0, s1 in ((-1.0, g0), (g0 + gate, total + 1.0)):
        p0, p1 = a + s0 * d, a + s1 * d
        strip = shapely.Polygon([p0 - n * t / 2, p1 - n * t / 2, p1 + n * t / 2, p0 + n * t / 2]).intersection(past)
        if strip.geom_type != "Polygon":
            return None
        pieces.append(np.asarray(strip.exterior.coords)[:-1])
    for s in (g0, g0 + gate):
        posts.append((*(a + s * d), gate_post))
    step = rng.uniform(8, 12)
    posts += [(*(a + s * d), 0.12) for s in np.arange(step, total - 1, step) if not g0 - 1 < s < g0 + gate + 1]
    centre = a + (g0 + gate / 2) * d
    return pieces, posts, shapely.Point(centre).buffer(gate + 2 * (2 * radius + passage))


def _farmyard(rng: np.random.Generator, seed: int, radius: float, passage: float) -> Field | None:
    """One draw of a ``farmyard`` field (None: the fence could not be laid)."""
    ring = _yard(rng)
    yard = shapely.Polygon(ring)
    fence = _fence(rng, yard, radius, passage)
    if fence is None:
        return None
    pieces, posts, keep_out = fence
    gap = 2 * radius + passage
    region = yard.buffer(-gap, join_style="mitre").difference(keep_out)
    region = region.difference(shapely.union_all([shapely.Polygon(p) for p in pieces]).buffer(gap))
    lay = _Layout(region, gap)

    def building(c: np.ndarray) -> tuple[str, object]:
        w, h, u = rng.uniform(8, 30), rng.uniform(6, 20), rng.random()
        if u < 0.5:
            return "rectangles", (float(c[0] - w / 2), float(c[1] - h / 2), float(w), float(h))
        angle = rng.uniform(0, math.pi)
        return "polygons", _ell(c, w, h, angle, rng) if u < 0.75 else _box(c, w, h, angle)

    for _ in range(int(rng.integers(2, 6))):
        lay.place(rng, building)
    if rng.random() < 0.85:
        lay.place(rng, lambda c: ("polygons", _blob(rng, c, rng.uniform(4, 12))))
    for _ in range(int(rng.integers(0, 3))):  # silos, tanks
        lay.place(rng, lambda c: ("discs", (float(c[0]), float(c[1]), float(rng.uniform(2, 4)))))
    for _ in range(int(rng.integers(0, 7))):  # trees
        lay.place(rng, lambda c: ("discs", (float(c[0]), float(c[1]), float(rng.uniform(0.8, 2.5)))))
    lay.discs += posts
    return _field("farmyard", seed, ring, lay, pieces)


_BUILDERS = {"polygons": _polygons, "orchard": _orchard, "farmyard": _farmyard}


def generate(kind: str, seed: int, radius: float = 0.5, passage: float = 1.0) -> Field:
    """Field ``seed`` of generator ``kind`` (see the module docstring), connected for a robot of ``radius``.

    Args:
        kind: one of :data:`KINDS`.
        seed: any integer; the same ``(kind, seed, radius, passage)`` always gives the same field.
        radius: the robot radius (plus any clearance) the free space must stay connected for, metres.
        passage: how much wider than the robot (``2 * radius``) the narrowest gap between two obstacles, or
            an obstacle and the boundary, is made (the farmyard's fence meets the boundary on purpose).

    Returns:
        A valid :class:`Field` whose ``grown(radius)`` is one polygon.

    Raises:
        ValueError: an unknown ``kind`` or a negative ``radius`` / ``passage``.
        RuntimeError: no connected field in :data:`_DRAWS` draws (not seen for radii up to a few metres).
    """
    if kind not in _BUILDERS:
        raise ValueError(f"field generator must be one of {', '.join(KINDS)}, got {kind!r}")
    if not (math.isfinite(radius) and radius >= 0 and math.isfinite(passage) and passage >= 0):
        raise ValueError(f"radius and passage must be finite and >= 0, got {radius!r}, {passage!r}")
    rng = _stream(kind, seed)
    for _ in range(_DRAWS):
        try:
            f = _BUILDERS[kind](rng, int(seed), float(radius), float(passage))
        except FieldError:  # a ring the snap made invalid (not seen): draw again
            continue
        if f is not None and f.grown(radius).geom_type == "Polygon":
            return f
    raise RuntimeError(f"field generator {kind!r}: no connected field for seed {seed} and radius {radius:g}")


def free_points(f: Field, n: int, seed: int = 0, radius: float = 0.5) -> np.ndarray:
    """``[n, 2]`` points drawn uniformly from ``f``'s free space for a robot of ``radius`` (rejection, seeded)."""
    rng = np.random.default_rng(seed)
    out = np.zeros((0, 2))
    while len(out) < n:
        p = rng.uniform((0, 0), (f.width, f.height), (4 * n, 2))
        out = np.concatenate([out, p[f.contains(p, radius)]])
    return out[:n]


def parse_generated(spec: object) -> tuple[str, int] | None:
    """``(kind, seed)`` of a generated field's name ``"KIND:SEED"`` (a kind of :data:`KINDS`, an integer
    seed), else None (a file path, ``"paper"``, ...)."""
    if not isinstance(spec, str) or spec.count(":") != 1:
        return None
    kind, seed = spec.split(":")
    if kind not in KINDS or not seed.lstrip("-").isdigit():
        return None
    return kind, int(seed)


def generated_field(generator: str, seed: int) -> Field:
    """Field ``seed`` of ``env.random_layout.generator`` ``generator`` (:data:`FIELD_GENERATORS`; ``fields``:
    kind ``KINDS[seed % 3]``), for the named radius and passage; named ``"<kind>:<seed>"``."""
    if generator not in FIELD_GENERATORS:
        raise ValueError(f"real-field generator must be one of {', '.join(FIELD_GENERATORS)}, got {generator!r}")
    kind = KINDS[int(seed) % len(KINDS)] if generator == "fields" else generator
    return generate(kind, int(seed), NAMED_RADIUS, NAMED_PASSAGE)
