"""The physics of a steering robot's step: its arc's ``m`` chords tested at once, on rectangles or polygons.

Rules (the holonomic step's, :mod:`rsac_rl.envs.physics`, for an arc):

1. Moving obstacles propose their move of the step as for the holonomic robot (the same rule cancels a move
   whose sweep covers the robot's start or the target), and move with constant velocity ``v`` over the step.
2. In an obstacle's frame chord ``j`` (of ``m``) starts at ``p_j - v j / m`` and moves by ``d_j - v / m``:
   every chord is tested against every grown obstacle in one batched call (entry times ``[m, N]``), with
   the boundary (leaving the field) and the goal disk on the chords themselves.
3. The first chord with an event decides: the goal first (at or before any hit on that chord): the robot
   stops in the goal disk, success; an obstacle: a collision, the robot stays where the step started (that
   point no obstacle sweeps, rule 1); the boundary: the step is cancelled (the robot stays, ``left`` set,
   the episode goes on: a steering robot turns or backs away from a wall). No event: the arc's end.

Returns what :func:`~rsac_rl.envs.physics.physics_step` returns (lidar excluded) and the fraction of the step
travelled ``[N]``.
"""

from __future__ import annotations

import math

import torch

from rsac_rl.envs.geometry import entry_time_xy, entry_xy, segment_goal_time
from rsac_rl.envs.physics import _Geometry
from rsac_rl.envs.polygon_dense import DenseTables, dense_out_entry
from rsac_rl.envs.polygon_geometry import PolyGeometry, PolyTables
from rsac_rl.envs.polygon_near import near_piece_entry
from rsac_rl.envs.polygon_physics import _eager_cpu, _first_hit, _move, convex_entry

__all__ = ["arc_physics"]

_BLOCK = 1e-3  # the holonomic step's margin: an obstacle may not sweep the robot's start or the target


def _rect_moves(
    p0: torch.Tensor, target: torch.Tensor, planes: torch.Tensor, theta: torch.Tensor, field: torch.Tensor, g: _Geometry
) -> tuple[torch.Tensor, torch.Tensor]:
    """The rectangles' moves ``(vx, vy)`` ``[N, K]`` (rule 1: clipped to the field, cancelled over the start or
    target), from their ``x, y, w, h`` planes ``[4, N, K]`` (contiguous: a compiled loop vectorises them)."""
    ang = theta * (2 * math.pi)
    x, y, w, h = planes
    vx = torch.minimum((x + ang.cos() * g.obstacle_speed).clamp(min=0.0), field[0] - w) - x
    vy = torch.minimum((y + ang.sin() * g.obstacle_speed).clamp(min=0.0), field[1] - h) - y
    r = g.robot_radius + _BLOCK
    grown = (x - r, y - r, w + 2 * r, h + 2 * r)
    blocked = torch.zeros_like(vx, dtype=torch.bool)
    for q in (p0, target):
        blocked |= entry_xy(q[:, :1], q[:, 1:], -vx, -vy, *grown)[1]
    return torch.where(blocked, 0.0, vx), torch.where(blocked, 0.0, vy)


def _rect_hits(
    starts: torch.Tensor,
    d: torch.Tensor,
    planes: torch.Tensor,
    v: tuple[torch.Tensor, torch.Tensor] | None,
    g: _Geometry,
) -> torch.Tensor:
    """First entry times ``[m, N]`` of the chords (``starts``, ``d`` ``[m, N, 2]``) into the grown rectangles
    (planes ``[4, N, K]``) moving by ``v`` over the step (None: static), on contiguous ``[m, N, K]`` planes."""
    m = starts.shape[0]
    frac = torch.arange(m, dtype=starts.dtype, device=starts.device)[:, None, None] / m  # [m, 1, 1]
    x, y, w, h = planes
    r = g.robot_radius
    bx, by, bw, bh = x - r, y - r, w + 2 * r, h + 2 * r
    sx, sy = starts[..., 0, None], starts[..., 1, None]  # [m, N, 1]
    dx, dy = d[..., 0, None], d[..., 1, None]
    if v is not None:
        vx, vy = v
        sx, sy = sx - vx * frac, sy - vy * frac  # [m, N, K]
        dx, dy = dx - vx / m, dy - vy / m
    return entry_time_xy(sx, sy, dx, dy, bx, by, bw, bh).amin(-1)


def _rect_out(s: torch.Tensor, d: torch.Tensor, field: torch.Tensor) -> torch.Tensor:
    """When segments ``s + t d`` (``[..., 2]``) leave ``[0, W] x [0, H]``: ``[...]`` (``inf``: they do not)."""
    safe = torch.where(d == 0, 1.0, d)
    t = torch.where(d > 0, (field - s) / safe, torch.where(d < 0, -s / safe, math.inf)).amin(-1)
    return torch.where(t < 1.0, t.clamp(min=0.0), math.inf)


def _poly_out(
    s: torch.Tensor, d: torch.Tensor, t: PolyTables, pg: PolyGeometry, dense: DenseTables | None
) -> torch.Tensor:
    """When segments ``s + t d`` ``[M, 2]`` enter the boundary's outside (as the polygon step tests it)."""
    if _eager_cpu(s):
        return near_piece_entry(s, d, t.out_planes, t.out_box, pg.wall_growth)
    if dense is not None:
        return dense_out_entry(s, d, dense, pg.wall_growth)
    ox, oy, odx, ody = (v[:, None, None] for v in (*s.unbind(-1), *d.unbind(-1)))
    return convex_entry(ox, oy, odx, ody, t.out_planes, pg.wall_growth).amin(-1)


def arc_physics(
    pts: torch.Tensor,
    xywh: torch.Tensor,
    target: torch.Tensor,
    theta: torch.Tensor | None,
    field: torch.Tensor,
    g: _Geometry,
    poly: tuple[PolyTables, PolyGeometry, DenseTables | None] | None,
) -> tuple[torch.Tensor, ...]:
    """One step along chords through ``pts`` ``[m + 1, N, 2]`` (``pts[0]``: the positions; module docstring).

    Args:
        xywh: ``[N, K, 4]`` obstacles (a polygon field's: bounding boxes); target ``[N, 2]``; theta ``[N, K]``
            direction draws (None: static); field ``[2]``; poly: a polygon field's tables (None: rectangles).

    Returns:
        new_pos ``[N, 2]``, new_xywh, step fraction travelled ``[N]``, success, collision, left ``[N]`` bool,
        dist ``[N]``.
    """
    m, n = pts.shape[0] - 1, pts.shape[1]
    k = xywh.shape[1]
    p0, starts, d = pts[0], pts[:-1], pts[1:] - pts[:-1]  # [m, N, 2]
    frac = torch.arange(m, dtype=pts.dtype, device=pts.device)[:, None, None, None] / m  # [m, 1, 1, 1]
    v = None
    if not k:
        t_obs = torch.full((m, n), math.inf, dtype=pts.dtype, device=pts.device)
    elif poly is None:
        planes = xywh.permute(2, 0, 1).contiguous()  # [4, N, K]
        v = _rect_moves(p0, target, planes, theta, field, g) if theta is not None else None
        t_obs = _rect_hits(starts, d, planes, v, g)
    else:
        t, pg, dense = poly
        frac = torch.arange(m, dtype=pts.dtype, device=pts.device)[:, None, None, None] / m  # [m, 1, 1, 1]
        pv = _move(p0, target, xywh, theta, t, g) if theta is not None else None
        rel_s = starts[:, :, None] - (0.0 if pv is None else pv * frac)  # [m, N, K, 2]
        rel_d = d[:, :, None] - (0.0 if pv is None else pv / m)
        off = xywh[..., :2] - t.base[:, :2]  # [N, K, 2]: where each obstacle is, relative to its laid-out place
        sx, sy = (rel_s - off).expand(m, n, k, 2).reshape(m * n, k, 2).unbind(-1)
        dx, dy = rel_d.expand(m, n, k, 2).reshape(m * n, k, 2).unbind(-1)
        t_obs = _first_hit(sx, sy, dx, dy, t, pg, g.robot_radius, dense).reshape(m, n)
        v = None if pv is None else pv.unbind(-1)
    if poly is None:
        t_out = _rect_out(starts, d, field)
    else:
        t_out = _poly_out(starts.reshape(m * n, 2), d.reshape(m * n, 2), *poly).reshape(m, n)
    t_goal = segment_goal_time(starts, d, target, g.goal_radius)  # [m, N]
    goal = t_goal.isfinite() & (t_goal <= t_obs) & (t_goal <= t_out)
    event = goal | t_obs.isfinite() | t_out.isfinite()
    seen, picks = torch.zeros_like(event[0]), []
    for j in range(m):  # the first chord with an event (an unrolled running "or": no argmax, no gather)
        picks.append(event[j] & ~seen)
        seen = seen | event[j]
    pick, any_event = torch.stack(picks), seen  # [m, N], [N]
    first = (pick * torch.arange(m, dtype=pts.dtype, device=pts.device)[:, None]).sum(0)  # [N] (0: none)
    success = (pick & goal).any(0)
    hit = (pick & t_obs.isfinite() & (t_obs <= t_out)).any(0) & ~success
    left = any_event & ~success & ~hit
    tg = torch.where(pick, t_goal, 0.0).sum(0)  # the goal's time on the first event's chord
    at_goal = (torch.where(pick[..., None], starts + d * tg[None, :, None].clamp(max=1.0), 0.0)).sum(0)
    new_pos = torch.where(success[:, None], at_goal, torch.where((hit | left)[:, None], p0, pts[-1]))
    travelled = torch.where(success, (first + tg) / m, torch.where(hit | left, 0.0, 1.0))
    new_xywh = xywh if v is None else torch.cat([xywh[..., :2] + torch.stack(v, -1), xywh[..., 2:]], -1)
    dist = (target - new_pos).norm(dim=-1)
    return new_pos, new_xywh, travelled, success, hit, left, dist
