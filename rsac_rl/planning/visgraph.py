"""Exact shortest collision-free paths among axis-aligned rectangles (the expert's planner).

The robot is a point moving in the field ``[0, width] x [0, height]``; every obstacle ``(x, y, w, h)``
(lower-left corner and size) is grown by ``radius + clearance`` on every side. Touching an edge or a
corner of a grown obstacle is allowed, entering its open interior is not. A shortest path among convex
polygons bends only at their corners, so it is a shortest path in the *visibility graph* whose nodes are
the grown corners (minus those outside the field or strictly inside another grown obstacle) plus the
start and the target, and whose edges join every pair of nodes that see each other.

Two searches share one visibility test (:mod:`rsac_rl.planning.visibility`, which also describes
the candidate segments, the round-off tolerance and touching obstacles):

* :func:`shortest_path` (one robot, the whole path): Dijkstra with a heap over that graph.
* :func:`plan_batch` (``B`` robots, each with its own obstacles): fully vectorised, no Python loop over
  robots (only over cache-sized chunks of them on a CPU). The visibility of the candidate segments
  against all ``K`` obstacles is one batched separating-axis test, then a batched Bellman-Ford
  relaxation of the distance-to-goal over the ``M = 4 K`` corners runs until nothing changes (at most
  ``M`` rounds). Only the length and the first waypoint come back, which is what an expert that
  re-plans every step needs. Obstacles given once (``[K, 4]``) share one corner graph.

Goal region: with ``goal_radius = R > 0`` the length is that of the shortest path to the disk of radius
``R`` around the target, ``min_u g(u) + max(|u - target| - R, 0)`` over the nodes ``u`` (start included)
that see the target, ``g`` being the shortest distance from the start. This is exact when no grown
obstacle reaches into the goal disk (the last leg of such a path points at the target) and an upper
bound otherwise. A start already inside the disk has length 0.

Obstacles with ``w <= 0`` or ``h <= 0`` (before growing) are ignored, so ragged obstacle sets can be
padded with zero rows.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import torch

from rsac_rl.planning.graph_search import dijkstra
from rsac_rl.planning.visibility import Boxes, CornerGraph, corner_graph, end_edges, grow_boxes, tolerance

log = logging.getLogger(__name__)

__all__ = [
    "BatchPlan",
    "PlanResult",
    "blocked_reason",
    "plan_batch",
    "shortest_path",
]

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


def _solve_chunk(
    start: torch.Tensor,
    target: torch.Tensor,
    bx: Boxes,
    cg: CornerGraph,
    width: float,
    height: float,
    goal_radius: float,
    tol: float,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Length, next waypoint and ok for a chunk of robots: Bellman-Ford on distance-to-goal."""
    b = start.shape[0]
    ee = end_edges(start, target, bx, cg, width, height, goal_radius, tol)
    m = cg.corners.shape[1]
    direct = ee.direct  # the start's view of the target, as far as the next waypoint goes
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
        inf = torch.full_like(ee.w_sc, math.inf)
        stand = ee.w_sc <= _SAME_POINT
        first = torch.where(stand, inf, ee.w_sc)
        if bool(stand.any()):
            on = torch.where(stand, ee.w_sc, inf)  # [b, M]: the corners stood on
            first = torch.minimum(first, (on.unsqueeze(-1) + cg.w).amin(-2))  # their neighbours
            direct = torch.minimum(direct, (on + ee.h0).amin(-1))  # their view of the target
        via, arg = (first + h).min(-1)
        via = torch.minimum(via, (ee.w_sc + h).amin(-1))
        nxt = cg.corners.expand(b, -1, -1).gather(1, arg.view(b, 1, 1).expand(b, 1, 2)).squeeze(1)
    else:
        via = torch.full_like(ee.direct, math.inf)
        nxt = target
    length = torch.minimum(ee.direct, via)
    ok = torch.isfinite(length) & ee.valid
    length = torch.where(ok, length, torch.full_like(length, math.inf))
    nxt = torch.where((direct <= via).unsqueeze(-1), target, nxt)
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
    elif obstacles.ndim == 3 and obstacles.shape[0] == b and b > 1 and _one_set(obstacles):
        obstacles = obstacles[:1]  # every robot in the same field: one corner graph for all
    if obstacles.ndim != 3 or obstacles.shape[0] not in (1, b) or obstacles.shape[-1] != 4:
        raise ValueError(f"obstacles must be [B, K, 4] or [K, 4] with B = {b}, got {list(obstacles.shape)}")
    tol = tolerance(dtype, width, height)
    w, h, gr = float(width), float(height), float(goal_radius)
    bx = grow_boxes(obstacles, grow, tol)
    shared = obstacles.shape[0] == 1
    if b == 0:
        z = start.new_zeros(0)
        return BatchPlan(z, start.new_zeros(0, 2), torch.zeros(0, dtype=torch.bool, device=device))
    cg = corner_graph(bx, w, h, tol) if shared else None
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
            bx_i = Boxes(*(v[sl] for v in bx))
            cg_i = corner_graph(bx_i, w, h, tol)
        out.append(_solve_chunk(start[sl], target[sl], bx_i, cg_i, w, h, gr, tol))
    if len(out) == 1:
        return BatchPlan(*out[0])
    length, nxt, ok = (torch.cat(v) for v in zip(*out, strict=True))
    return BatchPlan(length, nxt, ok)


def _one_set(obstacles: torch.Tensor) -> bool:
    """Whether ``[B, K, 4]`` obstacle rows are all one set (expanded from one, or equal copies: a static
    field's robots, gathered by a mask)."""
    return obstacles.stride(0) == 0 or bool((obstacles == obstacles[:1]).all())


def _dijkstra(
    w_cc: list[list[float]], w_sc: list[float], h0: list[float], direct: float
) -> tuple[list[float], list[int]]:
    """Dijkstra from the start over nodes ``0..m-1`` (corners), ``m`` (start) and ``m + 1`` (goal).

    Args:
        w_cc: ``[m][m]`` corner-to-corner, w_sc: ``[m]`` start-to-corner and h0: ``[m]`` corner-to-goal
            edge lengths (``inf``: no edge); direct: start-to-goal.

    Returns:
        ``dist`` ``[m + 2]`` (shortest distance from the start) and ``prev`` ``[m + 2]`` (predecessor, -1: none).
    """
    m = len(w_sc)

    def out_edges(u: int) -> list[tuple[float, int]]:
        if u == m:  # the start
            return [*((w_sc[j], j) for j in range(m)), (direct, m + 1)]
        return [*((w_cc[u][j], j) for j in range(m)), (h0[u], m + 1)]

    return dijkstra(m + 2, m, m + 1, out_edges)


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
    tol = tolerance(dt, width, height)
    w, h = float(width), float(height)
    bx = grow_boxes(obs, grow, tol)
    cg = corner_graph(bx, w, h, tol)
    ee = end_edges(s, t, bx, cg, w, h, float(goal_radius), tol)
    fail = PlanResult(math.inf, [], False)
    if not bool(ee.valid[0]):
        return fail
    corners = cg.corners[0].tolist()
    m = len(corners)
    start_n, goal_n = m, m + 1
    dist, prev = _dijkstra(cg.w[0].tolist(), ee.w_sc[0].tolist(), ee.h0[0].tolist(), float(ee.direct[0]))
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
    tol = tolerance(dt, width, height)
    if not (-tol <= x <= width + tol and -tol <= y <= height + tol):
        return f"point ({x:g}, {y:g}) is outside the field [0, {width:g}] x [0, {height:g}]"
    obs = torch.as_tensor(obstacles, dtype=dt).reshape(1, -1, 4).cpu()
    bx = grow_boxes(obs, grow, tol)
    inside = ((p - bx.c[0]).abs() < bx.hs[0]).all(-1)
    if bool(inside.any()):
        k = int(inside.nonzero()[0, 0])
        grown = f" grown by {grow:g}" if grow else ""
        if k >= obs.shape[1]:
            return f"point ({x:g}, {y:g}) is on an edge shared by two touching obstacles{grown}"
        ob = [f"{float(v):g}" for v in obs[0, k]]
        return f"point ({x:g}, {y:g}) is inside obstacle {k} [{', '.join(ob)}]{grown}"
    return None
