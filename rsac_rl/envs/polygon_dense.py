"""The compiled (CPU) forms of the polygon step's heavy parts: dense, branch-free tensor math on fixed-size
lists, laid out so that Inductor fuses each part into one vectorised loop.

* **The static boundary** is culled by a uniform grid over the field: each cell lists (padded to one fixed
  length) the outside pieces that a step starting in the cell can reach and the boundary edges within lidar
  range of the cell; a robot gathers its cell's lists (:func:`grid_cells`), so its dense work is one cell's
  lists, not the whole boundary. The lists are conservative: a piece or edge left out is farther than the
  eager near-pair forms' own cut-off (:mod:`rsac_rl.envs.polygon_near`) from every point of the cell.
* **Obstacles** move (each robot's copies are its own, anywhere in their offset boxes), so every robot
  tests all of them, but on flat, unpadded lists: the obstacles' edges ``[Eo]`` and convex pieces ``[Po]``
  each with its owner (no ``Pk`` padding of one-piece obstacles).
* **The lidar** keeps the rays as the innermost (vector) axis, read from contiguous ``ux, uy`` (not the
  stride-2 columns of ``rays``), with one reduction over edges per robot.

Each pair's numbers are those of :mod:`rsac_rl.envs.polygon_physics`'s dense forms (same formulas,
elementwise), so the compiled step equals the eager one up to the compiler's own rounding.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import shapely
import torch

from rsac_rl.envs.physics import _Geometry
from rsac_rl.envs.polygon_geometry import PolyGeometry, PolyTables

__all__ = [
    "DenseTables",
    "dense_lidar",
    "dense_obstacle_hit",
    "dense_out_entry",
    "dense_tables",
    "grid_cells",
    "out_reach",
]

#: Cells per side of the longer field side (at most; a cell is never under 1 field unit).
GRID_CELLS = 64
#: Every cell's lists also hold for points up to this far outside the cell (float round-off of the cell
#: index, a robot held just outside the boundary's bounding box).
_PAD = 1.0


class DenseTables(NamedTuple):
    """Constant tensors of the compiled polygon step (``R`` rays, ``G = nx * ny`` grid cells).

    Grid: cell ``(ix, iy)`` = ``floor((x - x0) * inv_cell)`` (clamped to ``[0, nx)``), flat index
    ``iy * nx + ix``. Per cell: ``out_planes`` ``[3, G, Lo, Q]`` (nx, ny, c) the outside pieces a step from the
    cell can reach (padded with empty pieces); ``wall_ax, wall_ay, wall_ex, wall_ey`` ``[G, Lw]`` and
    ``wall_inv`` ``[G, Lw, R]`` the boundary edges within lidar range (padded with NaN: never hit).
    Obstacles: ``edge_ax .. edge_ey`` ``[Eo]``, ``edge_owner`` ``[Eo]`` int64 and ``edge_inv`` ``[Eo, R]``;
    ``piece_planes`` ``[3, Po, Q]`` and ``piece_owner`` ``[Po]`` int64 (the polygons' real convex pieces).
    ``ux, uy`` ``[R]``: the rays' components, contiguous.
    """

    x0: float
    y0: float
    inv_cell: float
    nx: int
    ny: int
    out_planes: torch.Tensor
    wall_ax: torch.Tensor
    wall_ay: torch.Tensor
    wall_ex: torch.Tensor
    wall_ey: torch.Tensor
    wall_inv: torch.Tensor
    edge_ax: torch.Tensor
    edge_ay: torch.Tensor
    edge_ex: torch.Tensor
    edge_ey: torch.Tensor
    edge_owner: torch.Tensor
    edge_inv: torch.Tensor
    piece_planes: torch.Tensor
    piece_owner: torch.Tensor
    ux: torch.Tensor
    uy: torch.Tensor


def out_reach(g: _Geometry, pg: PolyGeometry) -> float:
    """The farthest Chebyshev gap (step start to an outside piece's box) at which the eager near-pair form
    (:func:`~rsac_rl.envs.polygon_near.near_piece_entry`) still tests a piece: ``|d|_inf + 1.5 grow + 1``
    with ``|d| <= step_length`` (plus round-off)."""
    return g.step_length * (1 + 1e-4) + 1.5 * pg.wall_growth + 1.0


def _cell_boxes(g: _Geometry) -> tuple[float, float, float, int, int, np.ndarray]:
    """The grid (x0, y0, cell, nx, ny) over the field's bounding box grown by ``_PAD`` and the cells' boxes
    ``[G, 4]`` (x0, y0, x1, y1), row-major in ``y``."""
    x0 = y0 = -_PAD
    w, h = g.width + 2 * _PAD, g.height + 2 * _PAD
    cell = max(max(w, h) / GRID_CELLS, 1.0)
    nx, ny = max(1, math.ceil(w / cell)), max(1, math.ceil(h / cell))
    iy, ix = np.meshgrid(np.arange(ny), np.arange(nx), indexing="ij")
    bx, by = x0 + ix.reshape(-1) * cell, y0 + iy.reshape(-1) * cell
    return x0, y0, cell, nx, ny, np.stack([bx, by, bx + cell, by + cell], -1)


def _cell_lists(near: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per cell the indices of its True columns of ``near`` ``[G, M]``, padded to the longest list (at
    least 1): ``idx`` ``[G, L]`` (padding: 0) and ``valid`` ``[G, L]`` bool."""
    length = max(int(near.sum(1).max(initial=0)), 1)
    idx, valid = np.zeros((near.shape[0], length), np.int64), np.zeros((near.shape[0], length), bool)
    for c, row in enumerate(near):
        cols = np.flatnonzero(row)
        idx[c, : len(cols)], valid[c, : len(cols)] = cols, True
    return idx, valid


def _grid_tables(t: PolyTables, g: _Geometry, pg: PolyGeometry, boxes: np.ndarray) -> list[np.ndarray]:
    """The grid's per-cell lists: ``out_planes`` ``[3, G, Lo, Q]``, then the four wall-edge components
    ``[G, Lw]`` and ``wall_inv`` ``[G, Lw, R]`` (float64)."""
    # outside pieces: the Chebyshev gap between the cell (grown by _PAD) and the piece's box
    ob = t.out_box.double().numpy()
    gap = np.maximum(
        np.maximum(ob[None, :, 0] - boxes[:, None, 2], boxes[:, None, 0] - ob[None, :, 2]),
        np.maximum(ob[None, :, 1] - boxes[:, None, 3], boxes[:, None, 1] - ob[None, :, 3]),
    )
    idx, valid = _cell_lists(gap < out_reach(g, pg) + _PAD)
    planes = t.out_planes.double().numpy()[:, idx]  # [3, G, Lo, Q]
    planes[:, ~valid] = 0.0
    planes[2, ~valid] = math.inf  # an empty piece: one plane (0, 0, -inf), the others always true
    planes[2, ~valid, 0] = -math.inf
    # boundary edges: the Euclidean distance between the cell (grown by _PAD) and the segment
    we = t.wall_edges.double().numpy()
    lines = shapely.linestrings(np.stack([we[:, :2], we[:, :2] + we[:, 2:]], 1))
    cells = shapely.box(*boxes.T)
    idx, valid = _cell_lists(shapely.distance(cells[:, None], lines[None, :]) <= g.lidar_range + 1.0 + _PAD)
    comps = [np.where(valid, we[idx, i], 0.0) for i in range(4)]
    inv = np.where(valid[..., None], t.wall_inv.double().numpy()[idx], math.nan)
    return [planes, *comps, inv]


def dense_tables(t: PolyTables, g: _Geometry, pg: PolyGeometry) -> DenseTables:
    """The compiled step's tables of a polygon field (tables ``t``, geometry ``g``, ``pg``), on ``t``'s device."""
    x0, y0, cell, nx, ny, boxes = _cell_boxes(g)
    grid = _grid_tables(t, g, pg, boxes)
    kp = pg.num_polygons
    obs = (t.edge_owner < kp).nonzero().squeeze(1)
    real = t.piece_box[:, 0].isfinite().nonzero().squeeze(1)  # the padding pieces have an infinite box
    pk = t.planes.shape[1] // max(kp, 1)
    dev = t.edges.device
    f32 = lambda a: torch.as_tensor(np.ascontiguousarray(a), dtype=torch.float32, device=dev)  # noqa: E731
    edges = t.edges.index_select(0, obs)
    return DenseTables(
        x0, y0, 1.0 / cell, nx, ny, *(f32(a) for a in grid),
        *(edges[:, i].contiguous() for i in range(4)), t.edge_owner.index_select(0, obs).contiguous(),
        t.edge_inv.index_select(0, obs).contiguous(), t.planes.index_select(1, real).contiguous(),
        torch.div(real, pk, rounding_mode="floor").contiguous(), t.rays[:, 0].contiguous(), t.rays[:, 1].contiguous(),
    )  # fmt: skip


def grid_cells(pos: torch.Tensor, d: DenseTables) -> torch.Tensor:
    """The grid cell ``[N]`` (int64) of points ``[N, 2]``."""
    ix = ((pos[:, 0] - d.x0) * d.inv_cell).floor().clamp(0, d.nx - 1).long()
    iy = ((pos[:, 1] - d.y0) * d.inv_cell).floor().clamp(0, d.ny - 1).long()
    return iy * d.nx + ix


def _convex_entry(px, py, dx, dy, planes: torch.Tensor, grow: float) -> torch.Tensor:  # noqa: ANN001
    """:func:`~rsac_rl.envs.polygon_physics.convex_entry` (same arguments, same numbers) with every
    ``[..., Q]`` intermediate read once: the entering and the leaving sides spell the plane products in two
    orders (two nodes, not merged), so that Inductor inlines them into the one loop of both reductions
    instead of writing ``[N, L, Q]`` buffers (``realize_reads_threshold`` 1)."""
    nx, ny, c = planes.unbind(0)
    eps = 1e-9  # polygon_physics._EPS
    # den < -eps: an entering plane (t = num / den); |den| <= eps: parallel (+0.0: num's sign decides)
    den_in = nx * dx + ny * dy
    t_in = ((c + grow) - (nx * px + ny * py)) / torch.where(den_in.abs() > eps, den_in, 0.0)
    enter = torch.where(dx * nx + dy * ny < -eps, t_in, -math.inf).amax(-1).clamp(min=0.0)
    den_out = dx * nx + dy * ny
    t_out = ((c + grow) - (px * nx + py * ny)) / torch.where(den_out.abs() > eps, den_out, 0.0)
    leave = torch.where(nx * dx + ny * dy < -eps, math.inf, t_out).amin(-1).clamp(max=1.0)
    return torch.where(enter < leave, enter, math.inf)


def dense_out_entry(p0: torch.Tensor, disp: torch.Tensor, d: DenseTables, grow: float) -> torch.Tensor:
    """First entry time ``[N]`` of steps ``p0 + t disp`` (``[N, 2]``) into the boundary's outside grown by
    ``grow``, on the pieces of each step's start cell (``inf``: none)."""
    planes = d.out_planes[:, grid_cells(p0, d)]  # [3, N, Lo, Q]
    ox, oy, odx, ody = (v[:, None, None] for v in (*p0.unbind(-1), *disp.unbind(-1)))
    return _convex_entry(ox, oy, odx, ody, planes, grow).amin(-1)


def dense_obstacle_hit(sx, sy, rx, ry, t: PolyTables, d: DenseTables, pg: PolyGeometry, grow: float) -> torch.Tensor:  # noqa: ANN001
    """First entry time ``[N]`` (over all obstacles) of segments ``s + u r`` (planes ``sx, sy, rx, ry``
    ``[N, K]``, in each obstacle's frame) into the obstacles grown by ``grow``; ``inf`` where none."""
    from rsac_rl.envs.polygon_physics import disk_entry

    kp, best = pg.num_polygons, sx.new_full((sx.shape[0],), math.inf)
    if kp:
        s_x, s_y, r_x, r_y = (v.index_select(1, d.piece_owner)[..., None] for v in (sx, sy, rx, ry))  # [N, Po, 1]
        best = _convex_entry(s_x, s_y, r_x, r_y, d.piece_planes, grow).amin(-1)
    if pg.num_circles:
        fx, fy = sx[:, kp:] - t.circles[:, 0], sy[:, kp:] - t.circles[:, 1]
        best = torch.minimum(best, disk_entry(fx, fy, rx[:, kp:], ry[:, kp:], t.circles[:, 2] + grow).amin(-1))
    return best


def _ray_hits(qx, qy, ex, ey, inv: torch.Tensor, d: DenseTables) -> torch.Tensor:  # noqa: ANN001
    """Nearest front-face hits ``[N, R]`` over edges whose starts relative to the robots are ``qx, qy``
    ``[N, L]``, directions ``ex, ey`` (broadcastable to ``[N, L]``), ``inv`` ``[(N,) L, R]``.

    The tests of :func:`~rsac_rl.envs.polygon_physics._edge_hits` with every ``[N, L, R]`` intermediate read
    once (so Inductor keeps them in registers): ``t >= 0`` is ``u x e``'s sign (``inv < 0`` or NaN) times
    ``q x e``'s, so ``q x e <= 0``; ``0 <= s <= 1`` is ``|s - 1/2| <= 1/2`` (the same but for ``s`` within
    2^-25 below 0, a ray through an edge's start vertex).
    """
    cqe = (qx * ey - qy * ex)[..., None]
    s_ok = ((qx[..., None] * d.uy - qy[..., None] * d.ux) * inv - 0.5).abs() <= 0.5
    return torch.where((cqe <= 0) & s_ok, cqe * inv, math.inf).amin(1)


def dense_lidar(
    pos: torch.Tensor, offsets: torch.Tensor | None, t: PolyTables, d: DenseTables, pg: PolyGeometry, rng: float
) -> torch.Tensor:
    """:func:`~rsac_rl.envs.polygon_physics.poly_lidar` (``[N, R]``) on the boundary edges of each robot's
    cell and all obstacle edges and circles. ``pos`` ``[N, 2]``; ``offsets`` ``[N, K, 2]`` (None: laid out)."""
    px, py = pos[:, :1], pos[:, 1:]
    cell = grid_cells(pos, d)
    wx, wy = d.wall_ax[cell] - px, d.wall_ay[cell] - py  # [N, Lw]
    best = _ray_hits(wx, wy, d.wall_ex[cell], d.wall_ey[cell], d.wall_inv[cell], d)
    if pg.num_polygons:
        qx, qy = d.edge_ax - px, d.edge_ay - py  # [N, Eo]
        if offsets is not None:  # (a - p) + o, as the near-pair form rounds it
            qx = qx + offsets[..., 0].index_select(1, d.edge_owner)
            qy = qy + offsets[..., 1].index_select(1, d.edge_owner)
        best = torch.minimum(best, _ray_hits(qx, qy, d.edge_ex, d.edge_ey, d.edge_inv, d))
    if pg.num_circles:
        c = t.circles[:, :2] + (0.0 if offsets is None else offsets[:, pg.num_polygons :])
        fx, fy = pos[:, None, 0] - c[..., 0], pos[:, None, 1] - c[..., 1]  # [N, C]
        ff = (fx * fx + fy * fy - t.circles[:, 2] ** 2)[..., None]
        b = fx[..., None] * d.ux + fy[..., None] * d.uy  # [N, C, R]
        tc = -b - (b * b - ff).sqrt()  # NaN where the ray misses: compares false
        best = torch.minimum(best, torch.where(tc >= 0, tc, math.inf).amin(1))
    return best.clamp(max=rng)
