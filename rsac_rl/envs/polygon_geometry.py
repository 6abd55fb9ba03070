"""The constant tensors of a polygon field's step (:class:`PolyTables`), built once from a
:class:`~rsac_rl.fields.Field` with shapely, and the field's static description (:class:`PolyGeometry`).

A polygon field is stepped with three kinds of geometry (the batched math is in
:mod:`rsac_rl.envs.polygon_physics`):

* **Convex pieces** for swept collisions and the out-of-field test. Every polygon (and rectangle) obstacle is
  split into convex pieces (constrained Delaunay triangles merged greedily while their union stays convex,
  Hertel-Mehlhorn); so is the *outside* of the boundary (a box ``margin`` larger than the field's bounding box
  minus the boundary). A piece is the intersection of half-planes ``n . x < c`` (unit ``n``): one per edge
  plus a *bevel* per vertex (normal along the corner's bisector). Grown by ``g`` (``c + g`` on every plane)
  a piece contains the piece dilated by a disk of radius ``g`` (so a round robot's body never overlaps it)
  and lies within ``sqrt(2) g`` of it. Pieces are padded to ``Q`` planes (``n = 0, c = inf``: always
  satisfied) and each obstacle to ``Pk`` pieces (``n = 0, c = -inf``: empty).
* **Edges** for the lidar: the obstacles' edges (counter-clockwise) and the boundary's (reversed, so the
  free side is on every edge's right), with per (edge, ray) the reciprocal of ``u x e``, NaN where the ray
  meets the edge from behind (only front faces stop a ray; a robot in the free space meets a front face first).
* **Circles** ``(cx, cy, r)`` (trees, poles): exact disks, for collisions (grown by the robot radius) and lidar.

Obstacles are numbered polygons first (the field's ``polygons`` then ``rectangles``), then circles; moving
obstacles are rigid bodies: obstacle ``k`` translated by its offset, kept within the box of offsets
``[lo_k, hi_k]`` that keeps its convex hull inside the boundary (:func:`offset_box`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import shapely
import torch

from rsac_rl.envs.layouts import field_bounding_boxes
from rsac_rl.fields import Field, circle_polygon

__all__ = ["PolyGeometry", "PolyTables", "convex_pieces", "offset_box", "poly_tables", "uses_polygons"]

#: The outside of the boundary is modelled out to this many step lengths (plus obstacle speed) beyond it.
_OUT_MARGIN = 4.0


@dataclass(frozen=True)
class PolyGeometry:
    """Static facts of a polygon field's step (hashable: part of :class:`~rsac_rl.envs.step.StepConfig`).

    ``wall_growth``: the outside pieces' growth (the robot radius with ``contain_body``, else 0);
    ``back_off``: how far (field units) before the boundary a step that would leave the field stops;
    ``num_polygons``: obstacles ``0 .. num_polygons - 1`` are polygons, the rest circles.
    """

    wall_growth: float
    back_off: float
    num_polygons: int
    num_circles: int


class PolyTables(NamedTuple):
    """Constant tensors of a polygon field (``K = Kp + C`` obstacles, ``R`` rays).

    ``planes`` ``[3, Kp * Pk, Q]`` (nx, ny, c planes, each contiguous: a compiled loop vectorises them) of the
    obstacles' convex pieces, ``Pk`` per obstacle in order; ``out_planes`` ``[3, Pb, Q]``: the outside of
    the boundary; ``piece_box`` ``[Kp * Pk, 4]`` and
    ``out_box`` ``[Pb, 4]``: their bounding boxes (x0, y0, x1, y1) before growth; ``edges`` ``[E, 4]``
    (ax, ay, ex, ey): start and direction; ``edge_owner`` ``[E]`` int64 (obstacle index, ``K`` for the
    boundary) and ``edge_onehot`` ``[K + 1, E]`` (its one-hot matrix: offsets ``[N, K + 1] @ onehot`` are the
    edges' offsets, exactly, without a gather); ``edge_inv`` ``[E, R]`` (``1 / (u x e)``, NaN for back
    faces); ``circles`` ``[C, 3]``;
    ``rays`` ``[R, 2]`` unit vectors; ``base`` ``[K, 4]`` obstacles' bounding boxes (x, y, w, h) as laid
    out; ``lo``, ``hi`` ``[K, 2]`` the allowed offsets. The same edges for the dense (compiled) lidar:
    ``obs_edges`` ``[Kp, Emax, 4]`` and ``obs_inv`` ``[Kp, Emax, R]`` per polygon obstacle (padded with
    zero edges, NaN: never hit), ``wall_edges`` ``[Eb, 4]`` and ``wall_inv`` ``[Eb, R]`` of the boundary
    (offsets then broadcast, with no gather: a compiled loop vectorises it).
    """

    planes: torch.Tensor
    out_planes: torch.Tensor
    piece_box: torch.Tensor
    out_box: torch.Tensor
    edges: torch.Tensor
    edge_owner: torch.Tensor
    edge_onehot: torch.Tensor
    edge_inv: torch.Tensor
    circles: torch.Tensor
    rays: torch.Tensor
    base: torch.Tensor
    lo: torch.Tensor
    hi: torch.Tensor
    obs_edges: torch.Tensor
    obs_inv: torch.Tensor
    wall_edges: torch.Tensor
    wall_inv: torch.Tensor


def uses_polygons(field: Field | None, robot_radius: float) -> bool:
    """Whether ``field`` needs the polygon step: a non-rectangular boundary, polygons or circles (or a
    rectangle field whose walls keep a round robot's body inside, which the rectangle step does not do)."""
    if field is None:
        return False
    return not field.is_rectangle or (field.contain_body and robot_radius > 0)


def _merge_convex(pieces: list[shapely.Polygon]) -> list[shapely.Polygon]:
    """Greedy Hertel-Mehlhorn: merge two pieces sharing an edge while their union stays convex."""
    merged = True
    while merged:
        merged = False
        for i in range(len(pieces)):
            for j in range(i + 1, len(pieces)):
                a, b = pieces[i], pieces[j]
                if a.intersection(b).length <= 1e-9:
                    continue
                u = shapely.simplify(a.union(b), 0.0)
                if u.geom_type == "Polygon" and u.convex_hull.area - u.area <= 1e-9 * max(u.area, 1.0):
                    pieces[i] = u
                    del pieces[j]
                    merged = True
                    break
            if merged:
                break
    return pieces


def convex_pieces(shape: shapely.Geometry) -> list[np.ndarray]:
    """Convex pieces covering ``shape`` (a polygon, holes allowed), each ``[M, 2]`` float64 counter-clockwise."""
    if shape.is_empty:
        return []
    if shape.convex_hull.area - shape.area <= 1e-12 * max(shape.area, 1.0) and not list(
        getattr(shape, "interiors", [])
    ):
        pieces = [shapely.simplify(shape, 0.0)]
    else:
        tris = [t for t in shapely.constrained_delaunay_triangles(shape).geoms if t.area > 0]
        pieces = _merge_convex(tris)
    out = []
    for p in pieces:
        ring = shapely.orient_polygons(p).exterior.coords
        out.append(np.asarray(ring, dtype=np.float64)[:-1])
    return out


def _piece_planes(v: np.ndarray) -> np.ndarray:
    """Half-planes ``[2M, 3]`` (nx, ny, c) of the convex counter-clockwise ring ``v`` ``[M, 2]``: edges, then
    bevels at the vertices."""
    e = np.roll(v, -1, 0) - v
    n = np.stack([e[:, 1], -e[:, 0]], -1) / np.linalg.norm(e, axis=1, keepdims=True)
    c = (n * v).sum(1)
    nb = n + np.roll(n, 1, 0)  # the vertex's two edge normals (edge i - 1 and i)
    nb /= np.maximum(np.linalg.norm(nb, axis=1, keepdims=True), 1e-300)
    cb = (nb * v).sum(1)
    return np.concatenate([np.concatenate([n, c[:, None]], 1), np.concatenate([nb, cb[:, None]], 1)], 0)


def _pad_planes(groups: list[list[np.ndarray]], q: int, pk: int) -> np.ndarray:
    """Pieces' planes per group, padded to ``pk`` pieces (empty) of ``q`` planes (always true):
    ``[len(groups) * pk, q, 3]``."""
    out = np.zeros((len(groups) * pk, q, 3))
    out[..., 2] = np.inf
    for g, pieces in enumerate(groups):
        for i in range(pk):
            row = out[g * pk + i]
            if i < len(pieces):
                row[: len(pieces[i])] = pieces[i]
            else:
                row[0] = (0.0, 0.0, -np.inf)
    return out


def offset_box(shape: shapely.Geometry, inside: shapely.Geometry, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """The offsets ``[lo, hi]`` (each ``[2]``) of an axis-aligned box grown greedily around 0 (per side, by
    bisection, two rounds, at most ``reach``) such that ``shape``'s convex hull swept over it stays in ``inside``."""
    hull = shape.convex_hull
    lo, hi = np.zeros(2), np.zeros(2)

    def ok(lo_: np.ndarray, hi_: np.ndarray) -> bool:
        corners = [(lo_[0], lo_[1]), (lo_[0], hi_[1]), (hi_[0], lo_[1]), (hi_[0], hi_[1])]
        swept = shapely.union_all([shapely.affinity.translate(hull, x, y) for x, y in corners]).convex_hull
        return bool(inside.covers(swept))

    if not ok(lo, hi):
        return lo, hi
    for _ in range(2):
        for axis, side in ((0, 1), (1, 1), (0, -1), (1, -1)):
            a, b = 0.0, reach
            for _ in range(18):
                m = (a + b) / 2
                lo2, hi2 = lo.copy(), hi.copy()
                (hi2 if side > 0 else lo2)[axis] += side * m
                a, b = (m, b) if ok(lo2, hi2) else (a, m)
            (hi if side > 0 else lo)[axis] += side * a
    return lo, hi


def _obstacle_shapes(field: Field) -> list[shapely.Polygon]:
    """The field's polygon and rectangle obstacles as shapely polygons, in obstacle order."""
    rects = [shapely.box(x, y, x + w, y + h) for x, y, w, h in field.rectangles]
    return [shapely.Polygon(p) for p in field.polygons] + rects


def _edges(field: Field, shapes: list[shapely.Polygon], k: int) -> tuple[np.ndarray, np.ndarray]:
    """Lidar edges ``[E, 4]`` (ax, ay, ex, ey) and owners ``[E]``: obstacle edges CCW, boundary edges reversed."""
    rows, owner = [], []
    rings = [(np.asarray(shapely.orient_polygons(s).exterior.coords)[:-1], i) for i, s in enumerate(shapes)]
    rings.append((np.asarray(field.boundary)[::-1], k))
    for v, i in rings:
        e = np.roll(v, -1, 0) - v
        rows.append(np.concatenate([v, e], 1))
        owner += [i] * len(v)
    return np.concatenate(rows, 0), np.asarray(owner)


def poly_tables(
    field: Field, rays: torch.Tensor, step_length: float, speed: float, robot_radius: float, dynamic: bool
) -> tuple[PolyTables, PolyGeometry]:
    """The tables and geometry of ``field`` for lidar directions ``rays`` ``[R, 2]`` (float32)."""
    shapes = _obstacle_shapes(field)
    kp, circ = len(shapes), field.circles().astype(np.float64)
    k = kp + len(circ)
    rings = [convex_pieces(s) for s in shapes]
    groups = [[_piece_planes(v) for v in r] for r in rings]
    w, h = field.width, field.height
    m = _OUT_MARGIN * (step_length + speed) + 1.0
    outside = shapely.box(-m, -m, w + m, h + m).difference(field.shape)
    out_rings = convex_pieces(outside)
    out_group = [_piece_planes(v) for v in out_rings]
    q = max([len(p) for g in [*groups, out_group] for p in g] or [3])
    pk = max([len(g) for g in groups] or [1])
    planes = _pad_planes(groups, q, pk).transpose(2, 0, 1)
    out_planes = _pad_planes([out_group], q, len(out_group)).transpose(2, 0, 1)

    def boxes(pieces: list[np.ndarray], count: int) -> np.ndarray:
        b = np.tile([[np.inf, np.inf, -np.inf, -np.inf]], (count, 1))
        for i, v in enumerate(pieces):
            b[i] = (*v.min(0), *v.max(0))
        return b

    piece_box = np.concatenate([boxes(r, pk) for r in rings] or [np.zeros((0, 4))])
    out_box = boxes(out_rings, len(out_group))
    edges, owner = _edges(field, shapes, k)
    u = rays.double().numpy()
    cross = u[:, None, 0] * edges[None, :, 3] - u[:, None, 1] * edges[None, :, 2]  # [R, E] u x e
    with np.errstate(divide="ignore"):
        inv = np.where(cross < 0, 1.0 / np.where(cross < 0, cross, 1.0), np.nan).T
    all_shapes = shapes + [circle_polygon(cx, cy, r) for cx, cy, r in circ]
    base = np.asarray(field_bounding_boxes(field), dtype=np.float64).reshape(-1, 4)
    lo, hi = np.zeros((k, 2)), np.zeros((k, 2))
    if dynamic:
        shapely.prepare(field.shape)
        for i, s in enumerate(all_shapes):
            lo[i], hi[i] = offset_box(s, field.shape, max(w, h))
    emax = max([int((owner == i).sum()) for i in range(kp)] or [1])
    obs_edges, obs_inv = np.zeros((kp, emax, 4)), np.full((kp, emax, len(u)), np.nan)
    for i in range(kp):
        obs_edges[i, : int((owner == i).sum())] = edges[owner == i]
        obs_inv[i, : int((owner == i).sum())] = inv[owner == i]
    f32 = lambda a: torch.as_tensor(np.ascontiguousarray(a), dtype=torch.float32)  # noqa: E731
    tables = PolyTables(
        f32(planes), f32(out_planes), f32(piece_box), f32(out_box), f32(edges), torch.as_tensor(owner).long(),
        f32(np.eye(k + 1)[:, owner]), f32(inv), f32(circ.reshape(-1, 3)), rays.float(), f32(base), f32(lo), f32(hi),
        f32(obs_edges), f32(obs_inv), f32(edges[owner == k]), f32(inv[owner == k]),
    )  # fmt: skip
    wall = float(robot_radius) if field.contain_body else 0.0
    back_off = max(1e-5 * max(w, h), 1e-4)
    return tables, PolyGeometry(wall, back_off, kp, len(circ))


def field_obstacle_count(field: Field) -> int:
    """``K``, the obstacles of a polygon field (polygons, rectangles, circles)."""
    return len(field.polygons) + len(field.rectangles) + len(field.discs)
