"""Exact shortest paths on real fields: a point among grown polygons and circles inside a non-convex boundary.

The robot's free space is :meth:`Field.grown(radius + clearance) <rsac_rl.fields.Field.grown>`: the
boundary eroded (with ``contain_body``) minus the obstacles dilated by a mitre buffer, circles as
circumscribed ``n``-gons (``n = circle_sides``; the arcs of a path around a circle come out at most
``1 / cos(pi / n)`` longer, straight parts exact; see :mod:`rsac_rl.fields.model`). It is a polygon (or
several) with holes, and a shortest path inside a polygon bends only at its *reflex* vertices: the convex
corners of obstacles and the reflex corners of the boundary (interior angle over 180 degrees, seen from
the free side). So the path is a shortest path in the visibility graph whose nodes are those vertices
plus the start and the target.

Graph (built once per field, growth and ``circle_sides``; cached, :func:`field_graph`): a pair of nodes
is a candidate only if the segment is *tangent* at both ends (both neighbours of each end vertex on one
side of its line: a path bending there wraps around the corner; all others cannot be legs of a shortest
path), and an edge if the free space *covers* the segment (shapely, prepared, vectorised over all
candidates). The free space is widened by ``tol = 1e-9 * max(width, height, 1)`` for that test, so a
segment that runs along an edge or touches a corner is never a miss because of round-off; a path may
therefore cut into a grown obstacle by at most ``tol``.

Query (:func:`shortest_path`): the start's and the target's edges to the nodes (tangent at the node) and
the direct segment, tested the same way, then Dijkstra with a heap. Goal region, as in the rectangle
planner (:mod:`rsac_rl.planning.visgraph`): with ``goal_radius = R > 0`` the length is that of the
shortest path to the disk of radius ``R`` around the target, ``min_u g(u) + max(|u - target| - R, 0)``
over the nodes ``u`` (start included) that see the target, exact when no grown obstacle reaches into the
goal disk and an upper bound otherwise; a start inside the disk has length 0. The returned path still
ends at the target.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from dataclasses import field as dc_field
from functools import lru_cache
from typing import NamedTuple

import numpy as np
import shapely
from shapely.geometry.polygon import orient

from rsac_rl.fields.model import CIRCLE_SIDES, MITRE_LIMIT, Field
from rsac_rl.planning.graph_search import dijkstra

__all__ = ["FieldGraph", "Plan", "field_graph", "shortest_path", "visible"]

#: Candidate pairs tested per chunk (bounds the temporaries when a field has thousands of nodes).
_CHUNK = 1 << 18
#: Sine below which a neighbour counts as on the line (tangency test).
_SIN_TOL = 1e-9


class Plan(NamedTuple):
    """One robot's plan: ``length`` (``inf`` when there is none) and ``path`` ``[P, 2]`` start..target."""

    length: float
    path: np.ndarray

    @property
    def ok(self) -> bool:
        """Whether a path exists."""
        return math.isfinite(self.length)


@dataclass(frozen=True)
class FieldGraph:
    """The visibility graph of one field at one growth.

    Attributes:
        free: the grown free space (shapely Polygon / MultiPolygon, possibly empty).
        test: ``free`` widened by ``tol`` and prepared: the geometry every visibility test uses.
        nodes: ``[V, 2]`` reflex vertices of ``free``.
        prev, next: ``[V, 2]`` each node's neighbours on its ring (for the tangency test).
        adj: ``V`` lists of ``(length, node)`` edges.
        tol: the round-off tolerance in metres.
        disks: ``[C, 3]`` (cx, cy, R): the grown circles shrunk by ``4 tol`` (inside the obstacles: a
            segment through one is not visible, no shapely test needed).
    """

    free: shapely.Geometry
    test: shapely.Geometry
    nodes: np.ndarray
    prev: np.ndarray
    next: np.ndarray
    adj: tuple[tuple[tuple[float, int], ...], ...]
    tol: float
    disks: np.ndarray = dc_field(default_factory=lambda: np.zeros((0, 3)))

    @property
    def num_edges(self) -> int:
        """Undirected edges between nodes."""
        return sum(len(a) for a in self.adj) // 2


def _reflex_vertices(free: shapely.Geometry, tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``[V, 2]`` reflex vertices of every ring of ``free`` and their ``[V, 2]`` previous / next neighbours."""
    nodes, prev, nxt = [], [], []
    for part in getattr(free, "geoms", [free]):
        if part.is_empty:
            continue
        part = orient(part, 1.0)
        for ring in (part.exterior, *part.interiors):  # free side on the left of every ring
            r = np.asarray(ring.coords)[:-1]
            a, b = np.roll(r, 1, axis=0), np.roll(r, -1, axis=0)
            e1, e2 = r - a, b - r
            cross = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
            reflex = cross < -_SIN_TOL * np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
            nodes.append(r[reflex])
            prev.append(a[reflex])
            nxt.append(b[reflex])
    if not nodes:
        z = np.zeros((0, 2))
        return z, z, z
    return np.concatenate(nodes), np.concatenate(prev), np.concatenate(nxt)


def _tangent(v: np.ndarray, a: np.ndarray, b: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``[S]``: the line from vertex ``v`` towards ``q`` has both neighbours ``a``, ``b`` on one side (or on it)."""
    d = q - v
    da, db = a - v, b - v
    nd = np.linalg.norm(d, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        sa = (d[..., 0] * da[..., 1] - d[..., 1] * da[..., 0]) / (nd * np.linalg.norm(da, axis=-1))
        sb = (d[..., 0] * db[..., 1] - d[..., 1] * db[..., 0]) / (nd * np.linalg.norm(db, axis=-1))
    opposite = ((sa < -_SIN_TOL) & (sb > _SIN_TOL)) | ((sa > _SIN_TOL) & (sb < -_SIN_TOL))
    return ~opposite | (nd == 0)


def _through_disks(p: np.ndarray, q: np.ndarray, disks: np.ndarray) -> np.ndarray:
    """``[S]``: segment ``p[s] -> q[s]`` passes strictly inside one of ``disks`` ``[C, 3]`` (cx, cy, R)."""
    out = np.zeros(len(p), dtype=bool)
    if not len(disks) or not len(p):
        return out
    c, r2 = disks[:, :2], disks[:, 2] ** 2
    rows = max(1, _CHUNK // len(disks))
    for i in range(0, len(p), rows):
        a, d = p[i : i + rows], q[i : i + rows] - p[i : i + rows]
        f = c[None] - a[:, None]  # [s, C, 2]
        dd = (d * d).sum(-1)[:, None]
        t = np.clip((f * d[:, None]).sum(-1) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
        gap = f - t[..., None] * d[:, None]
        out[i : i + rows] = ((gap * gap).sum(-1) < r2).any(-1)
    return out


def _covered(test: shapely.Geometry, p: np.ndarray, q: np.ndarray, disks: np.ndarray | None = None) -> np.ndarray:
    """``[S]``: the free space (widened by tol) covers each segment ``p[s] -> q[s]`` (vectorised, chunked).

    ``disks`` ``[C, 3]``: disks inside the obstacles (a grown circle's, shrunk by a margin): a segment through
    one is not covered, and is not handed to shapely (the costly test; an orchard has hundreds of trees)."""
    out = np.zeros(len(p), dtype=bool)
    todo = np.flatnonzero(~_through_disks(p, q, disks)) if disks is not None else np.arange(len(p))
    for i in range(0, len(todo), _CHUNK):
        idx = todo[i : i + _CHUNK]
        out[idx] = shapely.covers(test, shapely.linestrings(np.stack([p[idx], q[idx]], 1)))
    return out


def visible(
    field: Field, p: np.ndarray, q: np.ndarray, radius: float = 0.0, circle_sides: int = CIRCLE_SIDES
) -> np.ndarray:
    """Whether a robot of ``radius`` can move straight from ``p`` to ``q`` (``[S, 2]`` each -> ``[S]`` bool).

    The same test the planner uses (the grown free space, widened by its round-off tolerance, covers the
    segment), so a step between two points of a non-convex field that leaves it is not visible.
    """
    g = field_graph(field, float(radius), int(circle_sides))
    p2, q2 = (np.asarray(v, dtype=np.float64).reshape(-1, 2) for v in (p, q))
    return _covered(g.test, p2, q2, g.disks)


def _unit(v: np.ndarray) -> np.ndarray:
    """Rows of ``v`` ``[N, 2]`` scaled to unit length (zero rows stay zero)."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, n, out=np.zeros_like(v), where=n > 0)


def _candidates(nodes: np.ndarray, prev: np.ndarray, nxt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Node pairs ``i < j`` whose segment is tangent at both ends (``[S]`` each), in row blocks of ``[b, V]``.

    The same rule as :func:`_tangent` without square roots: with unit neighbour directions ``u``, a
    neighbour is strictly on one side when ``|d x u| > SIN_TOL * (|dx| + |dy|)``.
    """
    v = len(nodes)
    ua, ub = _unit(prev - nodes), _unit(nxt - nodes)
    rows = max(1, _CHUNK // max(v, 1))
    out_i, out_j = [], []
    jj = np.arange(v)
    for r0 in range(0, v, rows):
        sl = slice(r0, min(v, r0 + rows))
        dx = nodes[None, :, 0] - nodes[sl, None, 0]  # [b, V]: from node i (row) to node j
        dy = nodes[None, :, 1] - nodes[sl, None, 1]
        eps = _SIN_TOL * (np.abs(dx) + np.abs(dy))
        ok = jj[None, :] > np.arange(sl.start, sl.stop)[:, None]
        ca_i = dx * ua[sl, None, 1] - dy * ua[sl, None, 0]
        cb_i = dx * ub[sl, None, 1] - dy * ub[sl, None, 0]
        ok &= ~(((ca_i < -eps) & (cb_i > eps)) | ((ca_i > eps) & (cb_i < -eps)))
        ca_j = dy * ua[None, :, 0] - dx * ua[None, :, 1]  # at node j the segment points back: d -> -d
        cb_j = dy * ub[None, :, 0] - dx * ub[None, :, 1]
        ok &= ~(((ca_j < -eps) & (cb_j > eps)) | ((ca_j > eps) & (cb_j < -eps)))
        i, j = np.nonzero(ok)
        out_i.append(i + r0)
        out_j.append(j)
    if not out_i:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(out_i), np.concatenate(out_j)


@lru_cache(maxsize=160)  # generated-field slots: 16 fields x up to 4 growths, two generations
def field_graph(field: Field, grow: float, circle_sides: int = CIRCLE_SIDES) -> FieldGraph:
    """The visibility graph of ``field`` with everything grown by ``grow`` metres (cached per arguments)."""
    free = field.grown(grow, circle_sides)
    tol = 1e-9 * max(field.width, field.height, 1.0)
    test = free.buffer(tol, join_style="mitre", mitre_limit=MITRE_LIMIT) if not free.is_empty else free
    shapely.prepare(test)
    nodes, prev, nxt = _reflex_vertices(free, tol)
    adj: list[list[tuple[float, int]]] = [[] for _ in range(len(nodes))]
    i, j = _candidates(nodes, prev, nxt)
    disks = field.circles().astype(np.float64).reshape(-1, 3)
    disks[:, 2] = np.maximum(disks[:, 2] + grow - 4 * tol, 0.0)
    ok = _covered(test, nodes[i], nodes[j], disks)
    i, j = i[ok], j[ok]
    w = np.linalg.norm(nodes[i] - nodes[j], axis=1)
    for a, b, c in zip(i.tolist(), j.tolist(), w.tolist(), strict=True):
        adj[a].append((c, b))
        adj[b].append((c, a))
    return FieldGraph(free, test, nodes, prev, nxt, tuple(tuple(a) for a in adj), tol, disks)


def _end_costs(g: FieldGraph, s: np.ndarray, t: np.ndarray, goal_radius: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Start-to-node lengths ``[V]``, node-to-goal costs ``[V]`` and the start-to-goal cost (``inf``: no edge)."""
    n = g.nodes
    v = len(n)
    ts = _tangent(n, g.prev, g.next, np.broadcast_to(s, n.shape))
    tt = _tangent(n, g.prev, g.next, np.broadcast_to(t, n.shape))
    p = np.concatenate([np.broadcast_to(s, (int(ts.sum()), 2)), n[tt], s[None]])
    q = np.concatenate([n[ts], np.broadcast_to(t, (int(tt.sum()), 2)), t[None]])
    ok = _covered(g.test, p, q, g.disks)
    k = int(ts.sum())
    w_s = np.full(v, math.inf)
    h0 = np.full(v, math.inf)
    idx_s, idx_t = np.flatnonzero(ts), np.flatnonzero(tt)
    w_s[idx_s[ok[:k]]] = np.linalg.norm(n[idx_s[ok[:k]]] - s, axis=1)
    seen = idx_t[ok[k:-1]]
    h0[seen] = np.maximum(np.linalg.norm(n[seen] - t, axis=1) - goal_radius, 0.0)
    direct = max(float(np.linalg.norm(t - s)) - goal_radius, 0.0) if ok[-1] else math.inf
    return w_s, h0, direct


def _dijkstra(g: FieldGraph, w_s: np.ndarray, h0: np.ndarray, direct: float) -> tuple[float, list[int]]:
    """Dijkstra over nodes ``0..V-1``, start ``V`` and goal ``V + 1``: (length, node chain start..goal)."""
    v = len(g.nodes)
    start, goal = v, v + 1
    h = h0.tolist()
    first = [(c, j) for j, c in enumerate(w_s.tolist()) if c < math.inf] + [(direct, goal)]
    dist, prev = dijkstra(v + 2, start, goal, lambda u: first if u == start else [*g.adj[u], (h[u], goal)])
    chain, u = [], goal
    while u != -1 and math.isfinite(dist[goal]):
        chain.append(u)
        u = prev[u]
    return dist[goal], chain[::-1]


def shortest_path(
    field: Field,
    start: Sequence[float] | np.ndarray,
    target: Sequence[float] | np.ndarray,
    radius: float = 0.0,
    clearance: float = 0.0,
    goal_radius: float = 0.0,
    circle_sides: int = CIRCLE_SIDES,
) -> Plan:
    """The shortest collision-free path of a disk robot on ``field`` (see the module docstring).

    Args:
        field: the field (local metres).
        start, target: ``(x, y)`` in the field's local metres.
        radius, clearance: the free space is :meth:`Field.grown` by ``radius + clearance``.
        goal_radius: plan to the disk of this radius around the target (as the rectangle planner does).
        circle_sides: sides of the polygon circumscribed about each grown circle.

    Returns:
        :class:`Plan` ``(length, path [P, 2])``: ``path`` runs from the start to the target through the graph's
        nodes; ``length`` is to the goal disk. ``(inf, [0, 2])`` when the start or the target is not free
        (outside the field or more than ``tol`` inside a grown obstacle) or no path joins them.
    """
    for name, val in (("radius", radius), ("clearance", clearance), ("goal_radius", goal_radius)):
        if not (math.isfinite(val) and val >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {val!r}")
    g = field_graph(field, float(radius) + float(clearance), int(circle_sides))
    s = np.asarray(start, dtype=np.float64).reshape(2)
    t = np.asarray(target, dtype=np.float64).reshape(2)
    fail = Plan(math.inf, np.zeros((0, 2)))
    if g.free.is_empty or not shapely.intersects_xy(g.test, [s[0], t[0]], [s[1], t[1]]).all():
        return fail
    if float(np.linalg.norm(t - s)) <= goal_radius:
        return Plan(0.0, np.stack([s, t]))
    w_s, h0, direct = _end_costs(g, s, t, float(goal_radius))
    length, chain = _dijkstra(g, w_s, h0, direct)
    if not math.isfinite(length):
        return fail
    v = len(g.nodes)
    pts = [s if u == v else t if u == v + 1 else g.nodes[u] for u in chain]
    return Plan(float(length), np.asarray(pts, dtype=np.float64))
