"""A lidar that turns with the robot: ``R`` rays at ``heading + 2 pi k / R`` per robot (steering robots).

The holonomic robot's rays point the same way for every robot, so their constants are tabled once
(:class:`~rsac_rl.envs.geometry.RayTable`, the polygon tables' ``edge_inv``); a steering robot's rays differ
per robot and step, so here the same tests run on per-robot directions ``[N, R, 2]`` in the dense form
(every ray against every box or edge). Readings mean what they mean for the holonomic lidar: the distance
to the first grown box, front-facing edge, circle or wall, capped at ``max_range``.
"""

from __future__ import annotations

import math

import torch

from rsac_rl.envs.geometry import AXIS_EPS
from rsac_rl.envs.polygon_geometry import PolyGeometry, PolyTables

__all__ = ["ego_directions", "ego_poly_lidar", "ego_rect_lidar"]


def ego_directions(heading: torch.Tensor, rays: int) -> torch.Tensor:
    """Unit vectors ``[N, R, 2]`` of ``R`` rays at ``heading + 2 pi k / R`` (``heading`` ``[N]``)."""
    ang = heading[:, None] + torch.arange(rays, dtype=heading.dtype, device=heading.device) * (2 * math.pi / rays)
    return torch.stack([ang.cos(), ang.sin()], -1)


def ego_rect_lidar(
    p: torch.Tensor, u: torch.Tensor, boxes: torch.Tensor, field: torch.Tensor, max_range: float
) -> torch.Tensor:
    """Readings ``[N, R]`` from ``p`` ``[N, 2]`` along ``u`` ``[N, R, 2]`` against grown boxes ``[N, K, 4]``
    and the walls of ``[0, W] x [0, H]`` (``field`` ``[2]``); the slab method as in
    :func:`~rsac_rl.envs.geometry.ray_cast_table`."""
    moving = u.abs() > AXIS_EPS
    safe = torch.where(moving, u, torch.ones_like(u))
    bound = torch.where(u > 0, field, torch.zeros_like(u))
    t_wall = torch.where(moving, (bound - p[:, None]) / safe, math.inf).amin(-1).clamp(min=0.0)  # [N, R]
    if boxes.shape[-2] == 0:
        return t_wall.clamp(max=max_range)
    inv = 1.0 / u  # +-inf on a zero component: slab times +-inf or NaN (never a hit), as in the table form
    lo = boxes[..., :2] - p[:, None]  # [N, K, 2]
    hi = lo + boxes[..., 2:]
    ix, iy = inv[:, None, :, 0], inv[:, None, :, 1]  # [N, 1, R]: the rays innermost (a compiled loop vectorises R)
    tx1, tx2 = lo[..., 0, None] * ix, hi[..., 0, None] * ix  # [N, K, R]
    ty1, ty2 = lo[..., 1, None] * iy, hi[..., 1, None] * iy
    t_lo = torch.maximum(torch.minimum(tx1, tx2), torch.minimum(ty1, ty2)).clamp(min=0.0)
    t_hi = torch.minimum(torch.maximum(tx1, tx2), torch.maximum(ty1, ty2))
    t_box = torch.where(t_lo < t_hi, t_lo, math.inf).amin(1)
    return torch.minimum(t_wall, t_box).clamp(max=max_range)


def _edge_hits(qx: torch.Tensor, qy: torch.Tensor, ex: torch.Tensor, ey: torch.Tensor, u: torch.Tensor) -> torch.Tensor:
    """First hits ``[N, R]`` on front-facing edges with starts ``q`` (relative to the robots) ``[N, E]`` and
    directions ``e`` (``[E]`` or ``[N, E]``) along ``u`` ``[N, R, 2]``."""
    ux, uy = u[..., 0][:, None], u[..., 1][:, None]  # [N, 1, R]
    ex, ey, qx, qy = ex[..., None], ey[..., None], qx[..., None], qy[..., None]  # [., E, 1]
    cross = ux * ey - uy * ex  # [N, E, R]: u x e < 0 for a front face
    front = cross < 0
    inv = 1.0 / torch.where(front, cross, -1.0)
    tt = (qx * ey - qy * ex) * inv
    s = (qx * uy - qy * ux) * inv
    return torch.where(front & (tt >= 0) & (s >= 0) & (s <= 1), tt, math.inf).amin(1)


def ego_poly_lidar(
    p: torch.Tensor,
    u: torch.Tensor,
    offsets: torch.Tensor | None,
    t: PolyTables,
    pg: PolyGeometry,
    max_range: float,
) -> torch.Tensor:
    """Readings ``[N, R]`` on a polygon field from ``p`` ``[N, 2]`` along ``u`` ``[N, R, 2]``, with the
    obstacles shifted by ``offsets`` ``[N, K, 2]`` (None: as laid out); what
    :func:`~rsac_rl.envs.polygon_physics.poly_lidar` reads, on per-robot rays."""
    ax, ay, ex, ey = t.edges.unbind(-1)  # [E]
    qx, qy = ax - p[:, :1], ay - p[:, 1:]  # [N, E]
    if offsets is not None:  # each edge moves with its owner (the boundary, owner K, does not)
        full = torch.cat([offsets, offsets.new_zeros(offsets.shape[0], 1, 2)], 1)  # [N, K + 1, 2]
        off = full[:, t.edge_owner]  # [N, E, 2]
        qx, qy = qx + off[..., 0], qy + off[..., 1]
    best = _edge_hits(qx, qy, ex, ey, u)
    if pg.num_circles:
        c = t.circles[:, :2] + (0.0 if offsets is None else offsets[:, pg.num_polygons :])  # [N, C, 2] or [C, 2]
        f = p[:, None] - c  # [N, C, 2]
        ff = (f.square().sum(-1) - t.circles[:, 2] ** 2)[..., None]  # [N, C, 1]
        b = (f[:, :, None] * u[:, None]).sum(-1)  # [N, C, R]
        tc = -b - (b * b - ff).sqrt()
        best = torch.minimum(best, torch.where(tc >= 0, tc, math.inf).amin(1))
    return best.clamp(max=max_range)
