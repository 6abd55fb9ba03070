"""The pure tensor step of a polygon field (:func:`poly_physics_step`): the rules of
:mod:`rsac_rl.envs.physics` on convex pieces, edges and circles (:mod:`rsac_rl.envs.polygon_geometry`).

Differences from the rectangle step, all forced by the geometry:

* **Leaving the field**: the step is tested against the boundary's outside (convex pieces grown by the robot
  radius when the field keeps the body inside); a step that would cross it stops ``back_off`` before the
  crossing (held at the boundary), ``left`` is set and the episode goes on. So a step never cuts through a
  non-convex corner, and a robot never slides along a wall (the rectangle step's coordinate clip does).
* **Obstacles** are convex pieces (a round robot's: grown by its radius, bevelled at the corners) and exact
  disks; moving ones are rigid bodies translated by their offsets, clipped to their allowed offset box. A
  move is cancelled when the robot or the target lies in the obstacle's bounding box swept by the move and
  grown by the robot radius (for a rectangle the rectangle step's rule; otherwise a cheap superset of it),
  so every collision is the robot's doing.
* **Lidar** reads the true surfaces (edges and circles; the robot radius is not subtracted; in rectangle
  fields it reads the boxes grown by the radius).

Every function here is branch-free tensor math on ``N`` robots (compiles in one graph); eager on the CPU the
heavy parts run on the near pairs only (:mod:`rsac_rl.envs.polygon_near`, the same numbers), and given the
compiled step's tables (``dense``) on grid-culled and unpadded lists (:mod:`rsac_rl.envs.polygon_dense`,
the same numbers).
"""

from __future__ import annotations

import math

import torch

from rsac_rl.envs.geometry import segment_goal_time
from rsac_rl.envs.physics import _Geometry
from rsac_rl.envs.polygon_dense import DenseTables, dense_lidar, dense_obstacle_hit, dense_out_entry
from rsac_rl.envs.polygon_geometry import PolyGeometry, PolyTables
from rsac_rl.envs.polygon_near import near_lidar, near_obstacle_hits, near_piece_entry

__all__ = ["convex_entry", "disk_entry", "inside_pieces", "poly_lidar", "poly_physics_step"]

#: Displacements below this are no motion (as :data:`rsac_rl.envs.geometry.AXIS_EPS`).
_EPS = 1e-9
#: The margin (beyond the robot radius) within which a moving obstacle may not sweep the robot or target.
_BLOCK = 1e-3


def _eager_cpu(x: torch.Tensor) -> bool:
    """Whether the near-pair forms (:mod:`rsac_rl.envs.polygon_near`) apply: eager on the CPU, where they are
    exact and several times cheaper (compiled or on a GPU, one dense fused loop with no sync is better)."""
    return x.device.type == "cpu" and not torch.compiler.is_compiling()


def convex_entry(px, py, dx, dy, planes: torch.Tensor, grow: float) -> torch.Tensor:  # noqa: ANN001
    """First time ``t`` in ``[0, 1]`` at which ``p + t d`` is in the open interior of convex pieces grown by
    ``grow`` (Cyrus-Beck; touching is no hit), ``inf`` where never.

    Args:
        px, py, dx, dy: ``[..., 1]`` segment planes (broadcast against the pieces' planes).
        planes: ``[3, ..., Q]`` (nx, ny, c) half-planes ``n . x < c + grow``.

    Returns:
        ``[...]`` entry times.
    """
    nx, ny, c = planes.unbind(0)
    num = (c + grow) - (nx * px + ny * py)
    den = nx * dx + ny * dy
    # a parallel plane gets den = +0.0 exactly (so num / den is +-inf by num's sign: "inside for all t" or
    # "never"); a where, not den * mask + 0.0, as the compiler folds "+ 0.0" away and keeps -0.0
    den = torch.where(den.abs() > _EPS, den, 0.0)
    t = num / den
    enter = torch.where(den < 0, t, -math.inf).amax(-1).clamp(min=0.0)
    leave = torch.where(den < 0, math.inf, t).amin(-1).clamp(max=1.0)  # NaN (on a face, parallel): no hit
    return torch.where(enter < leave, enter, math.inf)


def inside_pieces(x: torch.Tensor, y: torch.Tensor, planes: torch.Tensor, grow: float) -> torch.Tensor:
    """Whether points ``[..., 1]`` lie in the open interior of pieces ``[3, ..., Q]`` grown by ``grow``: ``[...]``."""
    nx, ny, c = planes.unbind(0)
    return (nx * x + ny * y < c + grow).all(-1)


def disk_entry(fx, fy, dx, dy, radius: torch.Tensor) -> torch.Tensor:  # noqa: ANN001
    """First time ``t`` in ``[0, 1]`` at which ``f + t d`` (relative to a disk's centre) is inside the open
    disk of ``radius`` (all broadcastable); ``inf`` where never (touching is no hit)."""
    a = dx * dx + dy * dy
    b = fx * dx + fy * dy
    cc = fx * fx + fy * fy - radius * radius
    disc = b * b - a * cc
    sq = disc.clamp(min=0.0).sqrt()
    safe = torch.where(a > 0, a, 1.0)
    t1, t2 = (-b - sq) / safe, (-b + sq) / safe
    hit = (cc < 0) | ((a > 0) & (disc > 0) & (t1 < 1) & (t2 > 0))
    return torch.where(hit, torch.where(cc < 0, 0.0, t1.clamp(min=0.0)), math.inf)


def _obstacle_hits(sx, sy, rx, ry, t: PolyTables, pg: PolyGeometry, grow: float) -> torch.Tensor:  # noqa: ANN001
    """Entry times ``[N, K]`` of segments ``s + u r`` (planes ``sx, sy, rx, ry`` ``[N, K]``, in each
    obstacle's frame) into the obstacles grown by ``grow`` (polygons: their pieces; circles: disks)."""
    if _eager_cpu(sx):
        return near_obstacle_hits(sx, sy, rx, ry, t, pg, grow)
    n, kp = sx.shape[0], pg.num_polygons
    parts = []
    if kp:
        planes = t.planes.view(3, kp, -1, t.planes.shape[-1])  # [3, Kp, Pk, Q]
        s_x, s_y, r_x, r_y = (v[:, :kp, None, None] for v in (sx, sy, rx, ry))  # [N, Kp, 1, 1]
        parts.append(convex_entry(s_x, s_y, r_x, r_y, planes, grow).amin(-1))  # [N, Kp]
    if pg.num_circles:
        fx, fy = sx[:, kp:] - t.circles[:, 0], sy[:, kp:] - t.circles[:, 1]
        parts.append(disk_entry(fx, fy, rx[:, kp:], ry[:, kp:], t.circles[:, 2] + grow))
    return parts[0] if len(parts) == 1 else torch.cat(parts, 1) if parts else sx.new_zeros(n, 0)


def _first_hit(sx, sy, rx, ry, t: PolyTables, pg: PolyGeometry, grow: float, dense: DenseTables | None) -> torch.Tensor:  # noqa: ANN001
    """The first entry time ``[N]`` over all obstacles (:func:`_obstacle_hits`' arguments; ``dense``: the
    compiled step's tables, :func:`rsac_rl.envs.polygon_dense.dense_obstacle_hit`)."""
    if dense is not None and not _eager_cpu(sx):
        return dense_obstacle_hit(sx, sy, rx, ry, t, dense, pg, grow)
    return _obstacle_hits(sx, sy, rx, ry, t, pg, grow).amin(-1)


def _move(
    p0: torch.Tensor, target: torch.Tensor, xywh: torch.Tensor, theta: torch.Tensor, t: PolyTables, g: _Geometry
) -> torch.Tensor:
    """The obstacles' moves ``[N, K, 2]`` this step: ``obstacle_speed`` along ``theta`` ``[N, K]``, clipped to
    the offset boxes, cancelled where the robot ``p0`` or the ``target`` ``[N, 2]`` lies in the obstacle's
    bounding box (``xywh`` ``[N, K, 4]``) swept by the move and grown by ``sqrt(2) robot_radius`` + 1 mm
    (a superset of the exact sweep, cheap: a convex piece grown with bevelled corners reaches up to
    ``sqrt(2) robot_radius`` past its box, so a box grown by the radius alone let a piece's corner sweep over
    a robot standing beside it)."""
    ang = theta * (2 * math.pi)
    offsets = xywh[..., :2] - t.base[:, :2]
    want = offsets + torch.stack([ang.cos(), ang.sin()], -1) * g.obstacle_speed
    v = torch.minimum(torch.maximum(want, t.lo), t.hi) - offsets
    m = math.sqrt(2.0) * g.robot_radius + _BLOCK
    x0, y0, w, h = xywh.unbind(-1)
    vx, vy = v.unbind(-1)
    box = (x0 + vx.clamp(max=0.0) - m, y0 + vy.clamp(max=0.0) - m, x0 + w + vx.clamp(min=0.0) + m)
    box += (y0 + h + vy.clamp(min=0.0) + m,)
    covers = torch.zeros_like(vx, dtype=torch.bool)
    for q in (p0, target):
        qx, qy = q[:, :1], q[:, 1:]
        covers |= (qx > box[0]) & (qy > box[1]) & (qx < box[2]) & (qy < box[3])
    return torch.where(covers[..., None], 0.0, v)


def _edge_hits(edges, px, py, inv: torch.Tensor, rays: torch.Tensor, off=None) -> torch.Tensor:  # noqa: ANN001
    """Ray hits ``[..., E, R]`` (``inf``: none) on edges ``(ax, ay, ex, ey)`` ``[..., E]`` translated by
    ``off`` (``(ox, oy)`` broadcastable, or None) from points ``px, py`` (broadcastable to ``[..., 1]``), with
    ``inv`` ``[..., E, R]`` (``1 / (u x e)``, NaN: back face)."""
    ax, ay, ex, ey = edges
    qx, qy = ax - px, ay - py
    if off is not None:  # (a - p) + o, as the near-pair form rounds it
        qx, qy = qx + off[0], qy + off[1]
    cqe = (qx * ey - qy * ex)[..., None]
    cqu = qx[..., None] * rays[:, 1] - qy[..., None] * rays[:, 0]
    tt, s = cqe * inv, cqu * inv
    return torch.where((tt >= 0) & (s >= 0) & (s <= 1), tt, math.inf)


def poly_lidar(
    pos: torch.Tensor,
    offsets: torch.Tensor | None,
    t: PolyTables,
    pg: PolyGeometry,
    rng: float,
    dense: DenseTables | None = None,
) -> torch.Tensor:
    """Lidar ``[N, R]``: distance along each ray to the first front-facing edge or circle, capped at ``rng``.

    Args:
        pos: ``[N, 2]``; offsets: ``[N, K, 2]`` obstacle offsets (None: at their laid-out places).
        dense: the compiled step's tables (None: every edge, densely).
    """
    if _eager_cpu(pos):
        return near_lidar(pos, offsets, t, pg, rng)
    if dense is not None:
        return dense_lidar(pos, offsets, t, dense, pg, rng)
    px, py = pos[:, :1], pos[:, 1:]
    best = _edge_hits(t.wall_edges.unbind(-1), px, py, t.wall_inv, t.rays).amin(1)  # [N, R]
    if pg.num_polygons:  # per obstacle [N, Kp, Emax], its offset broadcast over its edges
        kp = pg.num_polygons
        off = None if offsets is None else (offsets[:, :kp, :1], offsets[:, :kp, 1:])  # [N, Kp, 1]
        hits = _edge_hits(t.obs_edges.unbind(-1), px[..., None], py[..., None], t.obs_inv, t.rays, off)
        best = torch.minimum(best, hits.flatten(1, 2).amin(1))  # one reduction (two: a slow compiled loop)
    if pg.num_circles:
        ux, uy = t.rays[:, 0], t.rays[:, 1]  # [R]
        c = t.circles[:, :2] + (0.0 if offsets is None else offsets[:, pg.num_polygons :])
        fx, fy = pos[:, None, 0] - c[..., 0], pos[:, None, 1] - c[..., 1]  # [N, C]
        ff = (fx * fx + fy * fy - t.circles[:, 2] ** 2)[..., None]
        b = fx[..., None] * ux + fy[..., None] * uy  # [N, C, R]
        tc = -b - (b * b - ff).sqrt()  # NaN where the ray misses: compares false
        best = torch.minimum(best, torch.where(tc >= 0, tc, math.inf).amin(1))
    return best.clamp(max=rng)


def poly_physics_step(
    p0: torch.Tensor,
    disp: torch.Tensor,
    xywh: torch.Tensor,
    target: torch.Tensor,
    theta: torch.Tensor | None,
    t: PolyTables,
    g: _Geometry,
    pg: PolyGeometry,
    dense: DenseTables | None = None,
) -> tuple[torch.Tensor, ...]:
    """:func:`rsac_rl.envs.physics.physics_step` for a polygon field (same arguments and returns, with the
    field's tables ``t`` and facts ``pg``; ``xywh`` ``[N, K, 4]`` are the obstacles' bounding boxes; ``dense``:
    the compiled step's tables, :func:`rsac_rl.envs.polygon_dense.dense_tables`, None: every piece densely)."""
    if _eager_cpu(p0):
        t_out = near_piece_entry(p0, disp, t.out_planes, t.out_box, pg.wall_growth)
    elif dense is not None:
        t_out = dense_out_entry(p0, disp, dense, pg.wall_growth)
    else:
        ox, oy, odx, ody = (v[:, None, None] for v in (*p0.unbind(-1), *disp.unbind(-1)))
        t_out = convex_entry(ox, oy, odx, ody, t.out_planes, pg.wall_growth).amin(-1)  # [N]
    left = t_out.isfinite()
    back = pg.back_off / disp.norm(dim=-1).clamp(min=_EPS)
    d = disp * torch.where(left, (t_out - back).clamp(min=0.0), 1.0)[:, None]
    n, K = xywh.shape[:2]
    offsets = None
    px, py, dx, dy = (v[:, None].expand(n, K) for v in (*p0.unbind(-1), *d.unbind(-1)))
    if K and theta is not None:
        v = _move(p0, target, xywh, theta, t, g)
        offsets = xywh[..., :2] - t.base[:, :2]
        t_hit = _first_hit(px - offsets[..., 0], py - offsets[..., 1], dx - v[..., 0], dy - v[..., 1], t, pg,
                           g.robot_radius, dense)  # fmt: skip
        offsets = offsets + v
        xywh = torch.cat([xywh[..., :2] + v, xywh[..., 2:]], -1)
    elif K:
        t_hit = _first_hit(px, py, dx, dy, t, pg, g.robot_radius, dense)
    else:
        t_hit = torch.full_like(t_out, math.inf)
    t_goal = segment_goal_time(p0, d, target, g.goal_radius)
    success = t_goal.isfinite() & (t_goal <= t_hit)
    collision = t_hit.isfinite() & ~success
    tt = torch.where(success, t_goal, torch.where(collision, 0.0, 1.0))
    new_pos = p0 + d * tt[:, None]
    step_len = (new_pos - p0).norm(dim=-1)
    dist = (target - new_pos).norm(dim=-1)
    if t.rays.shape[0]:
        lidar = poly_lidar(new_pos, offsets, t, pg, g.lidar_range, dense)
    else:
        lidar = new_pos.new_zeros(new_pos.shape[0], 0)
    return new_pos, xywh, step_len, success, collision, left, dist, lidar


def free_points(points: torch.Tensor, t: PolyTables, pg: PolyGeometry, grow: float) -> torch.Tensor:
    """Whether points ``[M, 2]`` are free: outside every obstacle grown by ``grow`` and outside the boundary's
    outside grown by ``wall_growth`` (the laid-out obstacles): ``[M]`` bool."""
    x, y = points[:, 0, None, None], points[:, 1, None, None]
    bad = inside_pieces(x, y, t.out_planes, pg.wall_growth).any(-1)
    if pg.num_polygons:
        bad |= inside_pieces(x, y, t.planes, grow).any(-1)
    if pg.num_circles:
        f = points[:, None] - t.circles[:, :2]
        bad |= (f.square().sum(-1) < (t.circles[:, 2] + grow) ** 2).any(-1)
    return ~bad
