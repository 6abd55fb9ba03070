"""Eager CPU forms of the polygon step's heavy parts: only the (robot, obstacle / piece / edge) pairs near
enough to interact are computed, the others cannot hit (the rectangle step's ``_near_pairs`` idea).

The pairs are picked by the Chebyshev gap between a point and a bounding box, with a margin of one unit plus
the largest growth of a bevelled piece (``sqrt(2) * grow``), far above float round-off; each pair's numbers
are those of the dense form in :mod:`rsac_rl.envs.polygon_physics` (same formulas, elementwise), so the
readings agree with the compiled step's up to its own fusion's rounding.
"""

from __future__ import annotations

import math

import torch

from rsac_rl.envs.polygon_geometry import PolyGeometry, PolyTables

__all__ = ["near_lidar", "near_obstacle_hits", "near_piece_entry"]


def _gap(x: torch.Tensor, y: torch.Tensor, x0, y0, x1, y1) -> torch.Tensor:  # noqa: ANN001
    """Chebyshev distance from points to boxes (all broadcastable; <= 0 inside)."""
    return torch.maximum(torch.maximum(x0 - x, x - x1), torch.maximum(y0 - y, y - y1))


def near_piece_entry(
    p0: torch.Tensor, d: torch.Tensor, planes: torch.Tensor, box: torch.Tensor, grow: float
) -> torch.Tensor:
    """First entry time ``[N]`` of segments ``p0 + t d`` (``[N, 2]``) into static pieces ``[3, P, Q]`` (boxes
    ``[P, 4]`` x0, y0, x1, y1) grown by ``grow``; ``inf`` where none."""
    from rsac_rl.envs.polygon_physics import convex_entry

    n, p = p0.shape[0], planes.shape[1]
    reach = d.abs().amax(-1, keepdim=True) + (1.5 * grow + 1.0)  # [N, 1]
    gap = _gap(p0[:, :1], p0[:, 1:], *box.unbind(-1))  # [N, P]
    pair = (gap < reach).reshape(-1).nonzero().squeeze(1)
    rows, cols = pair // p, pair % p
    s, dd = p0.index_select(0, rows), d.index_select(0, rows)
    t = convex_entry(s[:, :1], s[:, 1:], dd[:, :1], dd[:, 1:], planes.index_select(1, cols), grow)
    return p0.new_full((n,), math.inf).scatter_reduce_(0, rows, t, "amin")


def near_obstacle_hits(sx, sy, rx, ry, t: PolyTables, pg: PolyGeometry, grow: float) -> torch.Tensor:  # noqa: ANN001
    """:func:`~rsac_rl.envs.polygon_physics._obstacle_hits` on the near pairs: entry times ``[N, K]`` of
    ``s + u r`` (planes ``[N, K]``, each obstacle's frame) into the obstacles grown by ``grow``."""
    from rsac_rl.envs.polygon_physics import convex_entry, disk_entry

    n, k, kp = sx.shape[0], sx.shape[1], pg.num_polygons
    x0, y0, w, h = t.base.unbind(-1)
    reach = torch.maximum(rx.abs(), ry.abs()) + (1.5 * grow + 1.0)
    near = _gap(sx, sy, x0, y0, x0 + w, y0 + h) < reach  # [N, K]
    out = sx.new_full((n * k,), math.inf)
    s_x, s_y, r_x, r_y = (v.reshape(-1) for v in (sx, sy, rx, ry))
    if kp:
        pair = near[:, :kp].reshape(-1).nonzero().squeeze(1)
        idx = (pair // kp) * k + pair % kp
        a, b, c, d = (v.index_select(0, idx)[:, None, None] for v in (s_x, s_y, r_x, r_y))  # [M, 1, 1]
        planes = t.planes.view(3, kp, -1, t.planes.shape[-1]).index_select(1, pair % kp)  # [3, M, Pk, Q]
        out.index_put_((idx,), convex_entry(a, b, c, d, planes, grow).amin(-1))
    if pg.num_circles:
        nc = k - kp
        pair = near[:, kp:].reshape(-1).nonzero().squeeze(1)
        idx = (pair // nc) * k + kp + pair % nc
        circ = t.circles.index_select(0, pair % nc)
        a, b, c, d = (v.index_select(0, idx) for v in (s_x, s_y, r_x, r_y))
        out.index_put_((idx,), disk_entry(a - circ[:, 0], b - circ[:, 1], c, d, circ[:, 2] + grow))
    return out.view(n, k)


def near_lidar(
    pos: torch.Tensor, offsets: torch.Tensor | None, t: PolyTables, pg: PolyGeometry, rng: float
) -> torch.Tensor:
    """:func:`~rsac_rl.envs.polygon_physics.poly_lidar` on the (robot, edge) and (robot, circle) pairs
    whose bounding boxes are within ``rng`` (+1) of the robot: ``[N, R]``."""
    n, e = pos.shape[0], t.edges.shape[0]
    ax, ay, ex, ey = t.edges.unbind(-1)
    qx, qy = ax - pos[:, :1], ay - pos[:, 1:]  # [N, E], relative to the robot
    if offsets is not None:  # per axis on contiguous [N, K + 1] planes (the boundary's owner K: no offset)
        full = torch.cat([offsets, offsets.new_zeros(n, 1, 2)], 1).permute(2, 0, 1).contiguous()
        qx, qy = qx + full[0].index_select(1, t.edge_owner), qy + full[1].index_select(1, t.edge_owner)
    zero = qx.new_zeros(())
    gap = _gap(zero, zero, torch.minimum(qx, qx + ex), torch.minimum(qy, qy + ey), torch.maximum(qx, qx + ex),
               torch.maximum(qy, qy + ey))  # fmt: skip
    pair = (gap < rng + 1.0).reshape(-1).nonzero().squeeze(1)
    rows, cols = pair // e, pair % e
    px, py = qx.reshape(-1).index_select(0, pair)[:, None], qy.reshape(-1).index_select(0, pair)[:, None]
    ux, uy = t.rays[:, 0], t.rays[:, 1]
    inv = t.edge_inv.index_select(0, cols)  # [M, R]
    cqe = px * ey.index_select(0, cols)[:, None] - py * ex.index_select(0, cols)[:, None]
    tt, s = cqe * inv, (px * uy - py * ux) * inv
    tt = torch.where((tt >= 0) & (s >= 0) & (s <= 1), tt, math.inf)
    best = pos.new_full((n, t.rays.shape[0]), math.inf)
    best.scatter_reduce_(0, rows[:, None].expand_as(tt), tt, "amin")
    if pg.num_circles:
        c = t.circles[:, :2] + (0.0 if offsets is None else offsets[:, pg.num_polygons :])
        fx, fy = pos[:, None, 0] - c[..., 0], pos[:, None, 1] - c[..., 1]  # [N, C]
        near = (torch.maximum(fx.abs(), fy.abs()) - t.circles[:, 2] < rng + 1.0).reshape(-1).nonzero().squeeze(1)
        nc = t.circles.shape[0]
        fx, fy = fx.reshape(-1).index_select(0, near)[:, None], fy.reshape(-1).index_select(0, near)[:, None]
        ff = fx * fx + fy * fy - (t.circles[:, 2] ** 2).index_select(0, near % nc)[:, None]
        b = fx * ux + fy * uy  # [M, R]
        tc = -b - (b * b - ff).sqrt()
        tc = torch.where(tc >= 0, tc, math.inf)
        best.scatter_reduce_(0, (near // nc)[:, None].expand_as(tc), tc, "amin")
    return best.clamp_(max=rng)
