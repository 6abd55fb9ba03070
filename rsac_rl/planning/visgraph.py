"""Exact shortest collision-free paths among axis-aligned rectangles (the expert's planner).

The robot is a point moving in the field ``[0, width] x [0, height]``; every obstacle ``(x, y, w, h)``
(lower-left corner and size) is grown by ``radius + clearance`` on every side. Touching an edge or a
corner of a grown obstacle is allowed, entering its open interior is not. A shortest path among convex
polygons bends only at their corners, so it is a shortest path in the *visibility graph* whose nodes are
the grown corners (minus those outside the field or strictly inside another grown obstacle) plus the
start and the target, and whose edges join every pair of nodes that see each other.

Two searches share one visibility test:

* :func:`shortest_path` (one robot, the whole path): Dijkstra with a heap over that graph.
* :func:`plan_batch` (``B`` robots, each with its own obstacles): fully vectorised, no Python loop over
  robots (only over cache-sized chunks of them on a CPU). The visibility of the candidate segments
  against all ``K`` obstacles is one batched separating-axis test, then a batched Bellman-Ford
  relaxation of the distance-to-goal over the ``M = 4 K`` corners runs until nothing changes (at most
  ``M`` rounds). Only the length and the first waypoint come back, which is what an expert that
  re-plans every step needs. Obstacles given once (``[K, 4]``) share one corner graph.

Candidate segments: a leg of a shortest path that bends at a corner lies on a supporting line of that
corner's rectangle, so two corners of different rectangles whose supporting directions are opposite
(``ll``/``ur`` against ``lr``/``ul``) can only be joined by an axis-parallel leg; those pairs are tested
only where they are aligned. All other corner pairs, and start/target to every corner, are tested.

Round-off: the visibility test is done against obstacles shrunk by a tolerance ``tol`` (``1e-9`` of the
field size in float64, ``2e-6`` in float32), so a segment that touches a corner or runs along an edge is
never a hit because of round-off. A path may therefore cut into an obstacle by at most ``tol``, and a
start or target counts as free unless it is more than ``tol`` inside an obstacle.

Touching obstacles: two (grown) obstacles that share a piece of edge form one solid wall: a segment may
not run along the shared piece (it is inside their union), and a point on it is not free. Obstacles that
only meet at a corner leave a zero-width gap a point may pass, and an obstacle flush with the field
boundary leaves a zero-width lane along it (touching is allowed; the field boundary is no obstacle).

Goal region: with ``goal_radius = R > 0`` the length is that of the shortest path to the disk of radius
``R`` around the target, ``min_u g(u) + max(|u - target| - R, 0)`` over the nodes ``u`` (start included)
that see the target, ``g`` being the shortest distance from the start. This is exact when no grown
obstacle reaches into the goal disk (the last leg of such a path points at the target) and an upper
bound otherwise. A start already inside the disk has length 0.

Obstacles with ``w <= 0`` or ``h <= 0`` (before growing) are ignored, so ragged obstacle sets can be
padded with zero rows.
"""

from __future__ import annotations

import heapq
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import torch

log = logging.getLogger(__name__)

__all__ = [
    "BatchPlan",
    "PlanResult",
    "blocked_reason",
    "plan_batch",
    "shortest_path",
]

#: Relative round-off tolerance per compute dtype (times ``max(width, height, 1)``).
_REL_TOL = {torch.float64: 1e-9, torch.float32: 2e-6}
#: Field units within which the start counts as standing on a corner (float32 positions carry ~1e-4).
_SAME_POINT = 1e-3
#: Soft cap on the number of ``[segment, obstacle]`` tests held in memory at once (per chunk of robots).
_MAX_TESTS = {"cpu": 1 << 18, "cuda": 1 << 26}


@dataclass(frozen=True)
class PlanResult:
    """One robot's plan.

    Attributes:
        length: path length (to the goal disk when ``goal_radius > 0``); ``math.inf`` if there is no path
            or the start or target is not free.
        waypoints: ``(x, y)`` points from the start to the target, both included; empty when ``ok`` is
            False. With ``goal_radius > 0`` the last leg still ends at the target; ``length`` stops where
            it reaches the goal disk.
        ok: whether a collision-free path exists.
    """

    length: float
    waypoints: list[tuple[float, float]]
    ok: bool


class BatchPlan(NamedTuple):
    """Plans for ``B`` robots (tensors in the compute dtype, on the inputs' device).

    Attributes:
        length: ``[B]`` path lengths, ``inf`` where there is no path.
        next_waypoint: ``[B, 2]`` first point after the start on an optimal path (the target itself when
            it is directly visible); the start where there is no path.
        ok: ``[B]`` bool, a path exists.
    """

    length: torch.Tensor
    next_waypoint: torch.Tensor
    ok: torch.Tensor


def _tolerance(dtype: torch.dtype, width: float, height: float) -> float:
    return _REL_TOL.get(dtype, 1e-9) * max(float(width), float(height), 1.0)


class _Boxes(NamedTuple):
    lo: torch.Tensor  # [Bo, K, 2] grown lower-left corners
    hi: torch.Tensor  # [Bo, K, 2] grown upper-right corners
    active: torch.Tensor  # [Bo, K] bool
    c: torch.Tensor  # [Bo, K + Z, 2] centres of the test boxes: the K obstacles, then Z seams
    hs: torch.Tensor  # [Bo, K + Z, 2] their half sizes shrunk by tol; -1 for no box (nothing is inside)
    tlo: torch.Tensor  # [Bo, K + Z, 2] c - hs
    thi: torch.Tensor  # [Bo, K + Z, 2] c + hs


def _seams(lo: torch.Tensor, hi: torch.Tensor, active: torch.Tensor, tol: float) -> tuple[torch.Tensor, ...]:
    """Thin test boxes on the lines where two obstacles touch along an edge (``[Bo, Z, 2]`` each).

    Two obstacles sharing a piece of edge form one solid wall; the shared piece is inside their union
    although it is in neither open interior. A box ``2 tol`` thick along it (half size ``tol`` once
    shrunk) blocks segments running along it. ``Z`` is the largest number of seams in a set (0: none).
    """
    bo, k = lo.shape[0], lo.shape[1]
    pair = active.unsqueeze(-1) & active.unsqueeze(-2) & ~torch.eye(k, dtype=torch.bool, device=lo.device)
    cs, hss, masks = [], [], []
    for a in (0, 1):  # a = 1: box i on top of box j (horizontal seam); a = 0: i right of j (vertical)
        o = 1 - a
        touch = (lo[..., a].unsqueeze(-1) - hi[..., a].unsqueeze(-2)).abs() <= tol  # [Bo, K, K]
        s0 = torch.maximum(lo[..., o].unsqueeze(-1), lo[..., o].unsqueeze(-2))
        s1 = torch.minimum(hi[..., o].unsqueeze(-1), hi[..., o].unsqueeze(-2))
        masks.append(pair & touch & (s1 - s0 > 4 * tol))
        line = lo[..., a].unsqueeze(-1).expand(-1, -1, k)
        c = torch.stack([0.5 * (s0 + s1), line] if a else [line, 0.5 * (s0 + s1)], -1)
        half = 0.5 * (s1 - s0) - tol
        thin = torch.full_like(half, tol)
        hs = torch.stack([half, thin] if a else [thin, half], -1)
        cs.append(c.reshape(bo, k * k, 2))
        hss.append(hs.reshape(bo, k * k, 2))
    mask = torch.cat(masks, 1).reshape(bo, -1) if k else lo.new_zeros(bo, 0, dtype=torch.bool)
    z = int(mask.sum(-1).max()) if mask.numel() else 0
    if z == 0:
        return lo.new_zeros(bo, 0, 2), lo.new_zeros(bo, 0, 2)
    order = torch.argsort(mask.to(torch.int8), dim=-1, descending=True, stable=True)[:, :z]
    c = torch.cat(cs, 1).gather(1, order.unsqueeze(-1).expand(-1, -1, 2))
    hs = torch.cat(hss, 1).gather(1, order.unsqueeze(-1).expand(-1, -1, 2))
    hs = torch.where(mask.gather(1, order).unsqueeze(-1), hs, torch.full_like(hs, -1.0))
    return c, hs


def _boxes(obstacles: torch.Tensor, grow: float, tol: float) -> _Boxes:
    """``[Bo, K, 4]`` obstacles grown by ``grow``, plus their shrunk-by-``tol`` test boxes and seams."""
    active = (obstacles[..., 2] > 0) & (obstacles[..., 3] > 0)
    lo = obstacles[..., :2] - grow
    hi = obstacles[..., :2] + obstacles[..., 2:] + grow
    c = 0.5 * (lo + hi)
    hs = 0.5 * (hi - lo) - tol
    use = active & (hs > 0).all(-1)
    hs = torch.where(use.unsqueeze(-1), hs, torch.full_like(hs, -1.0))
    sc, shs = _seams(lo, hi, active, tol)
    if sc.shape[1]:
        c, hs = torch.cat([c, sc], 1), torch.cat([hs, shs], 1)
    return _Boxes(lo, hi, active, c, hs, c - hs, c + hs)


def _corners(lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    """``[B, K, 2]`` boxes -> ``[B, 4K, 2]`` corners, box ``k`` at ``4k .. 4k + 3`` (ll, lr, ur, ul)."""
    lr = torch.stack([hi[..., 0], lo[..., 1]], -1)
    ul = torch.stack([lo[..., 0], hi[..., 1]], -1)
    return torch.stack([lo, lr, hi, ul], -2).flatten(-3, -2)


def _points_free(p: torch.Tensor, bx: _Boxes, width: float, height: float, tol: float) -> torch.Tensor:
    """``[B, N, 2]`` points -> ``[B, N]``: inside the closed field and in no (shrunk) open box."""
    x, y = p[..., 0], p[..., 1]
    in_field = (x >= -tol) & (x <= width + tol) & (y >= -tol) & (y <= height + tol)
    rel = (p.unsqueeze(-2) - bx.c.unsqueeze(-3)).abs()  # [B, N, K, 2]
    inside = (rel < bx.hs.unsqueeze(-3)).all(-1).any(-1)
    return in_field & ~inside


def _segments_blocked(p: torch.Tensor, q: torch.Tensor, bx: _Boxes, rows: torch.Tensor | None = None) -> torch.Tensor:
    """Whether segments enter the open interior of any box (exact separating-axis test).

    A closed segment and an open box are disjoint iff their projections on the x axis, the y axis or
    the segment's normal ``n`` are disjoint (the box's being open intervals): on ``n`` the segment is the
    point ``n . m`` (``m`` its midpoint) and the box the interval ``n . c +- |n| . hs``.

    Args:
        p, q: ``[B, S, 2]`` segment ends.
        bx: the test boxes ``bx.c, bx.hs, bx.tlo, bx.thi``, ``[B, K, 2]`` (a batch of 1 broadcasts).
        rows: optional ``[B]`` indices into ``bx``'s batch (the box set of each row of ``p``).

    Returns:
        ``[B, S]`` bool.
    """
    c, hs, tlo, thi = bx.c, bx.hs, bx.tlo, bx.thi
    if rows is not None:
        c, hs, tlo, thi = (v.index_select(0, rows) for v in (c, hs, tlo, thi))
    m = 0.5 * (p + q)
    d = q - p
    n = torch.stack([-d[..., 1], d[..., 0]], -1)
    proj = torch.matmul(n, c.transpose(-1, -2)) - (n * m).sum(-1, keepdim=True)  # [B, S, K]
    rad = torch.matmul(n.abs(), hs.transpose(-1, -2))
    hit = proj.abs_() < rad
    s_lo, s_hi = torch.minimum(p, q), torch.maximum(p, q)
    for a in (0, 1):
        hit &= tlo[..., a].unsqueeze(-2) < s_hi[..., a].unsqueeze(-1)
        hit &= thi[..., a].unsqueeze(-2) > s_lo[..., a].unsqueeze(-1)
    return hit.any(-1)


def _supporting(d: torch.Tensor, sign: torch.Tensor, tol: float) -> torch.Tensor:
    """Whether the line along ``d`` through a corner stays out of the corner's own box near it.

    At a lower-left or upper-right corner (``sign = 1``) that is ``dx * dy <= 0``, at the other two
    (``sign = -1``) ``dx * dy >= 0``. Only such segments can be legs of a shortest path that bends there.
    """
    dx, dy = d[..., 0], d[..., 1]
    return sign * dx * dy <= tol * (dx.abs() + dy.abs())


@lru_cache(maxsize=64)
def _pair_index(k: int, device: str) -> tuple[torch.Tensor, ...]:
    """Corner pairs ``i < j`` split into the ones tested densely and the ones tested only if aligned.

    Corners ``ll, ur`` (sign 1) and ``lr, ul`` (sign -1) of different boxes can only be joined on a
    shortest path by an axis-parallel segment (both ends must be supporting, see :func:`_supporting`),
    so those pairs are tested only where they are aligned. All same-sign pairs and a box's own edges
    are tested.

    Returns:
        ``iu, ju`` (dense pairs), ``flat`` (their ``i * m + j`` then ``j * m + i`` positions in an
        ``[m, m]`` matrix), ``iu2, ju2`` (the mixed pairs).
    """
    m = 4 * k
    iu, ju = torch.triu_indices(m, m, 1)
    mixed = ((iu % 2) != (ju % 2)) & ((iu // 4) != (ju // 4))
    i1, j1 = iu[~mixed], ju[~mixed]
    flat = torch.cat([i1 * m + j1, j1 * m + i1])
    dev = torch.device(device)
    return tuple(v.to(dev) for v in (i1, j1, flat, iu[mixed], ju[mixed]))


class _CornerGraph(NamedTuple):
    corners: torch.Tensor  # [Bo, M, 2]
    ok: torch.Tensor  # [Bo, M] corner usable
    sign: torch.Tensor  # [M] 1 at ll / ur corners, -1 at lr / ul
    w: torch.Tensor  # [Bo, M, M] corner-to-corner edge lengths, inf where there is no edge


def _corner_graph(bx: _Boxes, width: float, height: float, tol: float) -> _CornerGraph:
    """The corners of ``Bo`` obstacle sets and which pairs see each other."""
    bo, k = bx.lo.shape[0], bx.lo.shape[1]
    m = 4 * k
    dev, dt = bx.c.device, bx.c.dtype
    corners = _corners(bx.lo, bx.hi)  # [Bo, M, 2]
    ok = bx.active.repeat_interleave(4, dim=-1) & _points_free(corners, bx, width, height, tol)
    sign = torch.tensor([1.0, -1.0, 1.0, -1.0], dtype=dt, device=dev).repeat(k)
    w = torch.full((bo, m, m), math.inf, dtype=dt, device=dev)
    if m == 0:
        return _CornerGraph(corners, ok, sign, w)
    inf = torch.tensor(math.inf, dtype=dt, device=dev)
    iu, ju, flat, iu2, ju2 = _pair_index(k, str(dev))
    p, q = corners.index_select(1, iu), corners.index_select(1, ju)
    vis = ~_segments_blocked(p, q, bx) & ok.index_select(1, iu) & ok.index_select(1, ju)
    wp = torch.where(vis, (q - p).norm(dim=-1), inf)
    w.view(bo, m * m).index_copy_(1, flat, torch.cat([wp, wp], 1))
    # mixed-sign pairs of different boxes: only the aligned ones, gathered
    p2, q2 = corners.index_select(1, iu2), corners.index_select(1, ju2)
    d = q2 - p2
    need = ok.index_select(1, iu2) & ok.index_select(1, ju2)
    need &= _supporting(d, sign.index_select(0, iu2), tol) & _supporting(d, sign.index_select(0, ju2), tol)
    ib, js = need.nonzero(as_tuple=True)
    if ib.numel():
        i, j = iu2[js], ju2[js]
        pp, qq = p2[ib, js].unsqueeze(1), q2[ib, js].unsqueeze(1)
        hit = _segments_blocked(pp, qq, bx, ib if bo > 1 else None).squeeze(1)
        wv = torch.where(hit, inf, (qq - pp).squeeze(1).norm(dim=-1))
        w[ib, i, j] = wv
        w[ib, j, i] = wv
    return _CornerGraph(corners, ok, sign, w)


class _EndEdges(NamedTuple):
    w_sc: torch.Tensor  # [B, M] start-to-corner edge lengths
    h0: torch.Tensor  # [B, M] cost from a corner straight to the goal, inf where it does not see the target
    direct: torch.Tensor  # [B] cost from the start straight to the goal
    valid: torch.Tensor  # [B] start and target free


def _end_edges(
    start: torch.Tensor,
    target: torch.Tensor,
    bx: _Boxes,
    cg: _CornerGraph,
    width: float,
    height: float,
    goal_radius: float,
    tol: float,
) -> _EndEdges:
    """Edges from the start and to the target for ``B`` robots (``bx``, ``cg``: batch ``B`` or 1)."""
    b = start.shape[0]
    m = cg.corners.shape[1]
    inf = torch.tensor(math.inf, dtype=start.dtype, device=start.device)
    valid = _points_free(torch.stack([start, target], 1), bx, width, height, tol).all(-1)
    c_e = cg.corners.expand(b, -1, -1)
    s_, t_ = start.unsqueeze(1), target.unsqueeze(1)
    p = torch.cat([s_.expand(b, m, 2), c_e, s_], 1)  # start -> corners, corners -> target, start -> target
    q = torch.cat([c_e, t_.expand(b, m, 2), t_], 1)
    vis = ~_segments_blocked(p, q, bx) & valid.unsqueeze(-1)
    length = (q - p).norm(dim=-1)
    l_sc, l_ct, l_st = length.split([m, m, 1], 1)
    v_sc, v_ct, v_st = vis.split([m, m, 1], 1)
    ok = cg.ok.expand(b, -1)
    w_sc = torch.where(v_sc & ok, l_sc, inf)
    h0 = torch.where(v_ct & ok, (l_ct - goal_radius).clamp(min=0), inf)
    l_st, v_st = l_st.squeeze(1), v_st.squeeze(1)
    direct = torch.where(v_st, (l_st - goal_radius).clamp(min=0), inf)
    direct = torch.where(valid & (l_st <= goal_radius), torch.zeros_like(direct), direct)
    return _EndEdges(w_sc, h0, direct, valid)


def _solve_chunk(
    start: torch.Tensor,
    target: torch.Tensor,
    bx: _Boxes,
    cg: _CornerGraph,
    width: float,
    height: float,
    goal_radius: float,
    tol: float,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Length, next waypoint and ok for a chunk of robots: Bellman-Ford on distance-to-goal."""
    b = start.shape[0]
    ee = _end_edges(start, target, bx, cg, width, height, goal_radius, tol)
    m = cg.corners.shape[1]
    if m:
        h = ee.h0  # h[b, i]: shortest distance from corner i to the goal, relaxed until it settles
        rounds = 0
        for rounds in range(1, m + 1):  # noqa: B007 (rounds is logged)
            h_new = torch.minimum(h, (cg.w + h.unsqueeze(-2)).amin(-1))
            if torch.equal(h_new, h):
                break
            h = h_new
        log.debug("plan_batch: %d robots, %d corners, Bellman-Ford settled after %d rounds", b, m, rounds)
        # a corner the robot already stands on (within round-off of float32 positions) is no first hop:
        # it would be the next waypoint for ever; the start sees what that corner sees
        first = torch.where(ee.w_sc > _SAME_POINT, ee.w_sc, torch.full_like(ee.w_sc, math.inf))
        via, arg = (first + h).min(-1)
        via = torch.minimum(via, (ee.w_sc + h).amin(-1))
        nxt = cg.corners.expand(b, -1, -1).gather(1, arg.view(b, 1, 1).expand(b, 1, 2)).squeeze(1)
    else:
        via = torch.full_like(ee.direct, math.inf)
        nxt = target
    length = torch.minimum(ee.direct, via)
    ok = torch.isfinite(length) & ee.valid
    length = torch.where(ok, length, torch.full_like(length, math.inf))
    nxt = torch.where((ee.direct <= via).unsqueeze(-1), target, nxt)
    nxt = torch.where(ok.unsqueeze(-1), nxt, start)
    return length, nxt, ok


def _check_common(width: float, height: float, radius: float, clearance: float, goal_radius: float) -> float:
    for name, v in (("width", width), ("height", height)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a positive number, got {v!r}")
    for name, v in (("radius", radius), ("clearance", clearance), ("goal_radius", goal_radius)):
        if not (math.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be a non-negative number, got {v!r}")
    return float(radius) + float(clearance)


def plan_batch(
    start: torch.Tensor,
    target: torch.Tensor,
    obstacles: torch.Tensor,
    width: float,
    height: float,
    radius: float = 0.0,
    clearance: float = 0.0,
    goal_radius: float = 0.0,
    dtype: torch.dtype = torch.float64,
) -> BatchPlan:
    """Shortest collision-free path length and first waypoint for ``B`` robots at once (no Python loop).

    Args:
        start: ``[B, 2]`` start points.
        target: ``[B, 2]`` target points.
        obstacles: ``[B, K, 4]`` obstacles ``(x, y, w, h)`` per robot, or ``[K, 4]`` shared by all.
            Rows with ``w <= 0`` or ``h <= 0`` are padding and ignored.
        width, height: the field ``[0, width] x [0, height]``.
        radius, clearance: every obstacle grows by ``radius + clearance`` on each side.
        goal_radius: plan to the disk of this radius around the target (see the module docstring).
        dtype: compute dtype; float64 (default) is exact to round-off, float32 is faster and agrees
            within ~1e-3 field units on a 600-unit field.

    Returns:
        :class:`BatchPlan` with ``length [B]`` (``inf`` where no path, or where the start or the target
        is outside the field or strictly inside a grown obstacle), ``next_waypoint [B, 2]`` and ``ok [B]``.
    """
    grow = _check_common(width, height, radius, clearance, goal_radius)
    start = torch.as_tensor(start).to(dtype)
    device = start.device
    target = torch.as_tensor(target).to(device=device, dtype=dtype)
    obstacles = torch.as_tensor(obstacles).to(device=device, dtype=dtype)
    if start.ndim != 2 or start.shape[-1] != 2 or target.shape != start.shape:
        shapes = f"{list(start.shape)}, {list(target.shape)}"
        raise ValueError(f"start and target must both be [B, 2], got {shapes}")
    b = start.shape[0]
    if obstacles.ndim == 2 or (obstacles.ndim == 1 and obstacles.numel() == 0):
        obstacles = obstacles.reshape(-1, 4).unsqueeze(0)
    elif obstacles.ndim == 3 and obstacles.shape[0] == b and b > 1 and obstacles.stride(0) == 0:
        obstacles = obstacles[:1]  # expanded from one set: share the corner graph
    if obstacles.ndim != 3 or obstacles.shape[0] not in (1, b) or obstacles.shape[-1] != 4:
        raise ValueError(f"obstacles must be [B, K, 4] or [K, 4] with B = {b}, got {list(obstacles.shape)}")
    tol = _tolerance(dtype, width, height)
    w, h, gr = float(width), float(height), float(goal_radius)
    bx = _boxes(obstacles, grow, tol)
    shared = obstacles.shape[0] == 1
    if b == 0:
        z = start.new_zeros(0)
        return BatchPlan(z, start.new_zeros(0, 2), torch.zeros(0, dtype=torch.bool, device=device))
    cg = _corner_graph(bx, w, h, tol) if shared else None
    # per chunk of robots, the [chunk, segments, K] temporaries stay cache-sized on a CPU
    m = 4 * obstacles.shape[1]
    per_robot = max(1, (m * m // 2 + 2 * m + 1) * max(obstacles.shape[1], 1))
    chunk = max(1, _MAX_TESTS["cuda" if start.is_cuda else "cpu"] // per_robot)
    out = []
    for i in range(0, b, chunk):
        sl = slice(i, i + chunk)
        if cg is not None:
            bx_i, cg_i = bx, cg
        else:
            bx_i = _Boxes(*(v[sl] for v in bx))
            cg_i = _corner_graph(bx_i, w, h, tol)
        out.append(_solve_chunk(start[sl], target[sl], bx_i, cg_i, w, h, gr, tol))
    if len(out) == 1:
        return BatchPlan(*out[0])
    length, nxt, ok = (torch.cat(v) for v in zip(*out, strict=True))
    return BatchPlan(length, nxt, ok)


def shortest_path(
    start: Sequence[float] | torch.Tensor,
    target: Sequence[float] | torch.Tensor,
    obstacles: Sequence[Sequence[float]] | torch.Tensor,
    width: float,
    height: float,
    radius: float = 0.0,
    clearance: float = 0.0,
    goal_radius: float = 0.0,
) -> PlanResult:
    """The shortest collision-free path of one robot (float64, Dijkstra over the visibility graph).

    Args:
        start, target: ``(x, y)``.
        obstacles: ``[K, 4]`` tensor or sequence of ``(x, y, w, h)``; rows with ``w <= 0`` or ``h <= 0``
            are ignored.
        width, height: the field ``[0, width] x [0, height]``.
        radius, clearance: every obstacle grows by ``radius + clearance`` on each side.
        goal_radius: plan to the disk of this radius around the target (see the module docstring).

    Returns:
        :class:`PlanResult`; ``ok=False`` and ``length=inf`` if the start or target is outside the field
        or strictly inside a grown obstacle, or no path exists.
    """
    grow = _check_common(width, height, radius, clearance, goal_radius)
    dt = torch.float64
    s = torch.as_tensor(start, dtype=dt).reshape(1, 2).cpu()
    t = torch.as_tensor(target, dtype=dt).reshape(1, 2).cpu()
    obs = torch.as_tensor(obstacles, dtype=dt).reshape(1, -1, 4).cpu()
    tol = _tolerance(dt, width, height)
    w, h = float(width), float(height)
    bx = _boxes(obs, grow, tol)
    cg = _corner_graph(bx, w, h, tol)
    ee = _end_edges(s, t, bx, cg, w, h, float(goal_radius), tol)
    fail = PlanResult(math.inf, [], False)
    if not bool(ee.valid[0]):
        return fail
    corners = cg.corners[0].tolist()
    w_cc = cg.w[0].tolist()
    w_sc = ee.w_sc[0].tolist()
    h0 = ee.h0[0].tolist()
    m = len(corners)
    # nodes: 0..m-1 corners, m start, m + 1 goal
    start_n, goal_n = m, m + 1
    dist = [math.inf] * (m + 2)
    prev = [-1] * (m + 2)
    done = [False] * (m + 2)
    dist[start_n] = 0.0
    heap: list[tuple[float, int]] = [(0.0, start_n)]
    while heap:
        du, u = heapq.heappop(heap)
        if done[u]:
            continue
        done[u] = True
        if u == goal_n:
            break
        if u == start_n:
            out = [(w_sc[j], j) for j in range(m)]
            out.append((float(ee.direct[0]), goal_n))
        else:
            out = [(w_cc[u][j], j) for j in range(m)]
            out.append((h0[u], goal_n))
        for w, v in out:
            if w < math.inf and not done[v] and du + w < dist[v]:
                dist[v] = du + w
                prev[v] = u
                heapq.heappush(heap, (dist[v], v))
    if not math.isfinite(dist[goal_n]):
        return fail
    pts = {start_n: (float(s[0, 0]), float(s[0, 1])), goal_n: (float(t[0, 0]), float(t[0, 1]))}
    chain = []
    v = goal_n
    while v != -1:
        chain.append(v)
        v = prev[v]
    waypoints = [pts[v] if v in pts else (corners[v][0], corners[v][1]) for v in reversed(chain)]
    return PlanResult(float(dist[goal_n]), waypoints, True)


def blocked_reason(
    point: Sequence[float] | torch.Tensor,
    obstacles: Sequence[Sequence[float]] | torch.Tensor,
    width: float,
    height: float,
    radius: float = 0.0,
    clearance: float = 0.0,
) -> str | None:
    """Why a point cannot be a start or target, or None if it is free (on a boundary counts as free).

    Args:
        point: ``(x, y)``; obstacles: ``[K, 4]``; the rest as in :func:`shortest_path`.

    Returns:
        A sentence naming the field or the first obstacle (0-based index) that holds the point, or None.
    """
    grow = _check_common(width, height, radius, clearance, 0.0)
    dt = torch.float64
    p = torch.as_tensor(point, dtype=dt).reshape(2).cpu()
    x, y = float(p[0]), float(p[1])
    if not (math.isfinite(x) and math.isfinite(y)):
        return f"point ({x:g}, {y:g}) is not finite"
    tol = _tolerance(dt, width, height)
    if not (-tol <= x <= width + tol and -tol <= y <= height + tol):
        return f"point ({x:g}, {y:g}) is outside the field [0, {width:g}] x [0, {height:g}]"
    obs = torch.as_tensor(obstacles, dtype=dt).reshape(1, -1, 4).cpu()
    bx = _boxes(obs, grow, tol)
    inside = ((p - bx.c[0]).abs() < bx.hs[0]).all(-1)
    if bool(inside.any()):
        k = int(inside.nonzero()[0, 0])
        grown = f" grown by {grow:g}" if grow else ""
        if k >= obs.shape[1]:
            return f"point ({x:g}, {y:g}) is on an edge shared by two touching obstacles{grown}"
        ob = [f"{float(v):g}" for v in obs[0, k]]
        return f"point ({x:g}, {y:g}) is inside obstacle {k} [{', '.join(ob)}]{grown}"
    return None
