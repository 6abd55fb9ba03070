"""Batched geometry on axis-aligned rectangles: swept segment tests, containment and ray casting.

Every function works on any leading batch shape. Rectangles are ``(x, y, w, h)`` (lower-left corner and
size). *Interior* means the open rectangle: touching an edge or a corner is not a collision.
"""

from __future__ import annotations

from typing import NamedTuple

import torch

#: Displacement components smaller than this are treated as exactly zero (cos(pi/2) is 6e-17, not 0).
AXIS_EPS = 1e-9
_INF = torch.tensor(float("inf"))
#: Eager ray casts over at least this many (robot, obstacle) pairs cast only the near pairs.
_NEAR_MIN = 256


def segment_entry_time(p0: torch.Tensor, d: torch.Tensor, boxes: torch.Tensor, tol: float = 0.0) -> torch.Tensor:
    """First time ``t`` in ``[0, 1]`` at which ``p0 + t * d`` is inside the open interior of a box.

    Args:
        p0: ``[..., 2]`` segment starts.
        d: ``[..., 2]`` displacements (segment ends are ``p0 + d``).
        boxes: ``[..., K, 4]`` rectangles ``(x, y, w, h)``.
        tol: the segment must stay inside for more than ``tol`` field units to count (0: any positive
            length); the planner uses a small ``tol`` so float round-off at touched corners is no hit.

    Returns:
        ``[..., K]`` entry times, ``inf`` where the segment never enters the interior (a segment that
        only touches an edge or a corner, or runs along an edge, does not enter it).
    """
    return entry_time(p0.unsqueeze(-2), d.unsqueeze(-2), boxes, tol)


def entry_time(p: torch.Tensor, d: torch.Tensor, boxes: torch.Tensor, tol: float = 0.0) -> torch.Tensor:
    """:func:`segment_entry_time` with one segment per box: ``p, d`` ``[..., K, 2]`` (broadcastable),
    ``boxes`` ``[..., K, 4]``; returns ``[..., K]``. Used for the swept test in a moving obstacle's frame,
    where each obstacle sees its own relative displacement."""
    if tol == 0:  # the same arithmetic on x and y planes: fewer, smaller ops (eager) and wider vectors (compiled)
        return _entry_time_planar(p, d, boxes)
    lo = boxes[..., :2]
    hi = lo + boxes[..., 2:]
    moving = d.abs() > AXIS_EPS
    safe = torch.where(moving, d, torch.ones_like(d))
    t1 = (lo - p) / safe
    t2 = (hi - p) / safe
    inside = (p > lo) & (p < hi)  # for a non-moving axis: inside the open slab for all t, or never
    inf = torch.full_like(t1, float("inf"))
    t_lo = torch.where(moving, torch.minimum(t1, t2), torch.where(inside, -inf, inf))
    t_hi = torch.where(moving, torch.maximum(t1, t2), torch.where(inside, inf, -inf))
    enter = t_lo.amax(-1).clamp(min=0.0)
    leave = t_hi.amin(-1).clamp(max=1.0)
    if tol > 0:
        hit = (leave - enter) * d.norm(dim=-1) > tol
    else:
        hit = enter < leave
    return torch.where(hit, enter, torch.full_like(enter, float("inf")))


def _slab(p: torch.Tensor, d: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Entry and exit times of ``p + t d`` through the open slab ``(lo, hi)`` on one axis (any shapes).

    Branch-free (no ``where``: on the CPU a ``where`` costs ~10x a ``minimum``): a component with
    ``|d| <= AXIS_EPS`` is set to zero, so ``(lo - p) / d`` is ``-inf`` and ``(hi - p) / d`` ``+inf`` for a
    ``p`` inside the open slab (the whole line is inside), both ``+inf`` or both ``-inf`` outside it, and NaN
    on a face. The last two give no hit in :func:`entry_time_xy` (an entry time of ``inf``, an exit before
    ``0``, or NaN, which compares false), which is what the masked form (``(inf, -inf)`` off the slab) gives:
    the entry times are the same, bit for bit.
    """
    d = d * (d.abs() > AXIS_EPS)
    t1 = (lo - p) / d
    t2 = (hi - p) / d
    return torch.minimum(t1, t2), torch.maximum(t1, t2)


def _entry_time_planar(p: torch.Tensor, d: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """:func:`entry_time` (``tol=0``) on separate x and y planes: the same arithmetic per element (bitwise
    the same results), but no size-2 innermost dimension, which a compiled CPU kernel would vectorise 2 lanes
    wide and which costs eager mode two reductions."""
    return entry_time_xy(*p.unbind(-1), *d.unbind(-1), *boxes.unbind(-1))


def entry_time_xy(*planes: torch.Tensor) -> torch.Tensor:
    """:func:`entry_time` (``tol=0``) from broadcastable planes ``px, py, dx, dy, x, y, w, h``."""
    enter, hit = entry_xy(*planes)
    return torch.where(hit, enter, float("inf"))


def entry_xy(*planes: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`entry_time_xy` before its last ``where``: ``(enter, hit)``, the entry time wherever ``hit``
    (bool) holds; callers that need only whether a segment enters take ``hit``."""
    px, py, dx, dy, bx, by, bw, bh = planes
    lo_x, hi_x = _slab(px, dx, bx, bx + bw)
    lo_y, hi_y = _slab(py, dy, by, by + bh)
    enter = torch.maximum(lo_x, lo_y).clamp(min=0.0)
    leave = torch.minimum(hi_x, hi_y).clamp(max=1.0)
    return enter, enter < leave


def points_in_boxes(p: torch.Tensor, boxes: torch.Tensor, margin: float = 0.0) -> torch.Tensor:
    """Whether points lie in the open interior of boxes grown by ``margin`` on every side.

    Args:
        p: ``[..., 2]``; boxes: ``[..., K, 4]``. Returns ``[..., K]`` bool.
    """
    q = p.unsqueeze(-2)
    lo = boxes[..., :2] - margin
    hi = boxes[..., :2] + boxes[..., 2:] + margin
    return ((q > lo) & (q < hi)).all(-1)


def box_planes(boxes: torch.Tensor) -> torch.Tensor:
    """``[N, K, 4]`` rectangles as one contiguous ``[4, N * K]`` tensor (unpacks to x, y, w, h planes: on the
    CPU an op on a contiguous plane costs ~1/5 of one on the stride-4 columns)."""
    return boxes.permute(2, 0, 1).reshape(4, -1).contiguous()


def inflate(boxes: torch.Tensor, r: float) -> torch.Tensor:
    """Grow ``[..., K, 4]`` rectangles by ``r`` on every side (Minkowski sum with a square of half-side r)."""
    if r == 0:
        return boxes
    return torch.cat([boxes[..., :2] - r, boxes[..., 2:] + 2 * r], dim=-1)


class RayTable(NamedTuple):
    """Constants of :func:`ray_cast_table` for ``R`` ray directions in a ``width x height`` field.

    ``inv`` ``[R, 2]`` (``1/u`` on moving axes, 0 elsewhere), ``moving`` ``[R, 2]`` bool, ``bound`` ``[R, 2]``
    (the wall each ray leaves through), ``inv_full`` ``[R, 2]`` (``1/u``, +-inf on a zero component; in
    ``inv_grouped`` its rows permuted by ``order``) and
    ``groups``: the rays by sign of ``(u_x, u_y)`` as ``(start, stop, near_x_is_lo, near_y_is_lo)`` slices
    of ``order`` (``[R]``, the ray permutation) with ``unorder`` its inverse.
    """

    inv: torch.Tensor
    moving: torch.Tensor
    bound: torch.Tensor
    inv_full: torch.Tensor
    inv_grouped: torch.Tensor
    order: torch.Tensor
    unorder: torch.Tensor
    groups: tuple[tuple[int, int, bool, bool], ...]
    identity: bool
    wall_planes: torch.Tensor  # ``[3, 2, R]``: ``bound``, ``inv`` and ``-0.0`` (moving axis) or ``inf``
    inv_planes: torch.Tensor | None = None  # ``inv_full`` transposed, ``[2, R]`` contiguous


def ray_table(directions: torch.Tensor, width: float, height: float) -> RayTable:
    """Precompute :class:`RayTable` for the unit vectors ``directions`` ``[R, 2]``."""
    u = directions
    moving = u.abs() > AXIS_EPS
    inv = torch.where(moving, 1.0 / torch.where(moving, u, torch.ones_like(u)), torch.zeros_like(u))
    field = torch.tensor([width, height], dtype=u.dtype, device=u.device)
    bound = torch.where(u > 0, field, torch.zeros_like(u))
    inv_full = 1.0 / u
    # a ray whose 1/u is >= 0 (+inf included) meets a box's low face first on that axis, else its high face
    pos = (inv_full >= 0).tolist()
    keys = [(True, True), (False, True), (False, False), (True, False)]
    order: list[int] = []
    groups = []
    for kx, ky in keys:
        members = [r for r, (px, py) in enumerate(pos) if px == kx and py == ky]
        if members:
            groups.append((len(order), len(order) + len(members), kx, ky))
            order += members
    order_t = torch.tensor(order, dtype=torch.long, device=u.device)
    unorder = torch.empty_like(order_t)
    unorder[order_t] = torch.arange(len(order), device=u.device)
    identity = order == list(range(len(order)))
    planes = inv_full.t().contiguous()
    off = torch.where(moving, -0.0, float("inf"))  # x + (-0.0) is x, bit for bit (x + 0.0 turns -0.0 into 0.0)
    walls = torch.stack([bound.t(), inv.t(), off.t()]).contiguous()
    grouped = inv_full[order_t]
    return RayTable(inv, moving, bound, inv_full, grouped, order_t, unorder, tuple(groups), identity, walls, planes)


def ray_cast(
    p: torch.Tensor,
    directions: torch.Tensor,
    boxes: torch.Tensor,
    width: float,
    height: float,
    max_range: float,
) -> torch.Tensor:
    """Distance along each ray to the first obstacle or wall, capped at ``max_range``.

    Args:
        p: ``[N, 2]`` ray origins (inside the field).
        directions: ``[R, 2]`` unit vectors.
        boxes: ``[N, K, 4]`` rectangles.
        width, height: the field; its walls stop every ray.
        max_range: readings are clipped to this.

    Returns:
        ``[N, R]`` distances in field units.
    """
    return ray_cast_table(p, ray_table(directions, width, height), boxes, max_range)


def ray_cast_table(p: torch.Tensor, table: RayTable, boxes: torch.Tensor, max_range: float) -> torch.Tensor:
    """:func:`ray_cast` with the ray constants precomputed by :func:`ray_table` (``p`` ``[N, 2]``, ``boxes``
    ``[N, K, 4]``; returns ``[N, R]``)."""
    near = p.device.type == "cpu" and not torch.compiler.is_compiling()  # (on a GPU nonzero() would sync)
    if near and boxes.shape[-2] and p.shape[0] * boxes.shape[-2] >= _NEAR_MIN:
        return _ray_cast_near(p, table, boxes, max_range)
    # walls: the ray leaves [0, W] x [0, H] at t = (bound - p) / u along each moving axis
    t_wall = torch.where(table.moving, (table.bound - p.unsqueeze(1)) * table.inv, _INF).amin(-1)
    t_wall = t_wall.clamp(min=0.0)  # [N, R]
    if boxes.shape[-2] == 0:
        return t_wall.clamp(max=max_range)
    # obstacles: slab method per axis on [N, R, K] tensors. An axis the ray does not move along has
    # 1/u = +-inf, so its slab times are +-inf (outside the slab: no hit) or NaN (exactly on a slab
    # boundary, i.e. grazing an edge: NaN compares false, so no hit)
    lo = boxes[..., :2] - p.unsqueeze(1)  # [N, K, 2]
    hi = lo + boxes[..., 2:]
    if torch.compiler.is_compiling() and table.inv_planes is not None:
        return torch.minimum(t_wall, _slab_hits_planar(lo, hi, table.inv_planes)).clamp(max=max_range)
    # few robots (eager) or compiled without the planar table: fewer, larger ops beat fewer elements
    return torch.minimum(t_wall, _slab_hits(lo, hi, table.inv_full)).clamp(max=max_range)


def _ray_cast_near(p: torch.Tensor, table: RayTable, boxes: torch.Tensor, max_range: float) -> torch.Tensor:
    """The eager :func:`ray_cast_table` for many (robot, obstacle) pairs: the same readings, bit for bit.

    A box whose Chebyshev distance from the origin exceeds ``max_range`` cannot be hit within range (a unit
    ray travels at least that far along one axis to reach it), so only the pairs nearer than
    ``max_range + 1`` (a margin far above float round-off) are ray-cast, on ``[R, M]`` planes with the pairs
    innermost; the first hit per robot and ray is a ``scatter_reduce`` into the walls' times. In the paper's
    field ~17 % of the pairs are near; with everything on contiguous planes this is ~4x the dense form.
    """
    n, k = boxes.shape[:2]
    pt = p.t().contiguous()  # [2, N]
    bound, w_inv, off = table.wall_planes[..., None]  # [2, R, 1] each
    t_wall = torch.minimum((bound[0] - pt[0]) * w_inv[0] + off[0], (bound[1] - pt[1]) * w_inv[1] + off[1])
    t_wall = t_wall.clamp_(min=0.0)  # [R, N]: + inf on an axis the ray does not move along
    qx, qy = pt[0].repeat_interleave(k), pt[1].repeat_interleave(k)  # [N * K]
    bx, by, bw, bh = box_planes(boxes)
    lo_x, lo_y = bx - qx, by - qy
    hi_x, hi_y = lo_x + bw, lo_y + bh
    gap = torch.maximum(torch.maximum(lo_x, -hi_x), torch.maximum(lo_y, -hi_y))
    pair = (gap < max_range + 1.0).nonzero().squeeze(1)  # [M] indices into N * K
    lo_x, lo_y, hi_x, hi_y = torch.stack([lo_x, lo_y, hi_x, hi_y]).index_select(1, pair)  # [M] each
    parts = []
    for start, stop, x_lo, y_lo in table.groups:  # the slab method per sign group, as in _slab_hits
        inv = table.inv_grouped[start:stop]
        ix, iy = inv[:, 0, None], inv[:, 1, None]  # [r, 1]
        near_x, far_x = (lo_x, hi_x) if x_lo else (hi_x, lo_x)
        near_y, far_y = (lo_y, hi_y) if y_lo else (hi_y, lo_y)
        t_lo = torch.maximum(near_x * ix, near_y * iy).clamp_(min=0.0)  # [r, M]
        t_hi = torch.minimum(far_x * ix, far_y * iy)
        parts.append(torch.where(t_lo < t_hi, t_lo, _INF))
    t_box = parts[0] if len(parts) == 1 else torch.cat(parts, 0)  # [R, M], rays in table.order
    if not table.identity:
        t_box = t_box[table.unorder]
    out = t_wall.t().contiguous()  # [N, R]
    rows = (pair // k)[:, None].expand(-1, out.shape[1])
    return out.scatter_reduce_(0, rows, t_box.t().contiguous(), "amin").clamp_(max=max_range)


def _slab_hits(lo: torch.Tensor, hi: torch.Tensor, inv: torch.Tensor) -> torch.Tensor:
    """First box hit ``[N, R]`` along rays ``1/u = inv`` ``[R, 2]`` from faces ``lo, hi`` ``[N, K, 2]``
    (relative to the origins), by per-axis min/max of the slab times on ``[N, R, K]`` (same values as the
    near-pair form of :func:`ray_cast_table`)."""
    lo, hi = lo.unsqueeze(1), hi.unsqueeze(1)  # [N, 1, K, 2]
    ix, iy = inv[None, :, None, 0], inv[None, :, None, 1]  # [1, R, 1]
    tx1, tx2 = lo[..., 0] * ix, hi[..., 0] * ix  # [N, R, K]
    ty1, ty2 = lo[..., 1] * iy, hi[..., 1] * iy
    t_lo = torch.maximum(torch.minimum(tx1, tx2), torch.minimum(ty1, ty2)).clamp(min=0.0)
    t_hi = torch.minimum(torch.maximum(tx1, tx2), torch.maximum(ty1, ty2))
    return torch.where(t_lo < t_hi, t_lo, _INF).amin(-1)


def _slab_hits_planar(lo: torch.Tensor, hi: torch.Tensor, inv: torch.Tensor) -> torch.Tensor:
    """:func:`_slab_hits` on ``[N, K, R]`` tensors with the rays innermost (``inv`` ``[2, R]``): what the
    compiled step runs, as a compiled CPU kernel vectorises the innermost dimension (``R`` rays, not ``K``)."""
    ix, iy = inv[0], inv[1]  # [R]
    tx1, tx2 = lo[..., 0, None] * ix, hi[..., 0, None] * ix  # [N, K, R]
    ty1, ty2 = lo[..., 1, None] * iy, hi[..., 1, None] * iy
    t_lo = torch.maximum(torch.minimum(tx1, tx2), torch.minimum(ty1, ty2)).clamp(min=0.0)
    t_hi = torch.minimum(torch.maximum(tx1, tx2), torch.maximum(ty1, ty2))
    return torch.where(t_lo < t_hi, t_lo, float("inf")).amin(1)


def segment_goal_time(p0: torch.Tensor, d: torch.Tensor, target: torch.Tensor, radius: float) -> torch.Tensor:
    """First ``t`` in ``[0, 1]`` with ``|p0 + t d - target| <= radius``; ``inf`` if the segment misses.

    Args: p0, d, target ``[..., 2]``. Returns ``[...]``.
    """
    f = p0 - target
    a = (d * d).sum(-1)
    b = 2 * (f * d).sum(-1)
    c = (f * f).sum(-1) - radius * radius
    inf = torch.full_like(c, float("inf"))
    disc = b * b - 4 * a * c
    safe_a = torch.where(a > 0, a, torch.ones_like(a))
    t = (-b - disc.clamp(min=0).sqrt()) / (2 * safe_a)
    t = torch.where(c <= 0, torch.zeros_like(t), t)  # already inside the goal disk
    ok = (c <= 0) | ((a > 0) & (disc >= 0) & (t >= 0) & (t <= 1))
    return torch.where(ok, t.clamp(0.0, 1.0), inf)
