"""Visibility among grown axis-aligned rectangles: the geometry under :mod:`rsac_rl.planning.visgraph`.

Obstacles ``(x, y, w, h)`` are grown by ``radius + clearance`` (:func:`grow_boxes`); a segment is visible
when it enters no grown obstacle's open interior (an exact, batched separating-axis test). The corners of
the grown obstacles and the pairs of them that see each other form :class:`CornerGraph`
(:func:`corner_graph`); :func:`end_edges` adds the start and the target of every robot.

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
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import NamedTuple

import torch

__all__ = [
    "Boxes",
    "CornerGraph",
    "EndEdges",
    "corner_graph",
    "end_edges",
    "grow_boxes",
    "tolerance",
]

#: Relative round-off tolerance per compute dtype (times ``max(width, height, 1)``).
_REL_TOL = {torch.float64: 1e-9, torch.float32: 2e-6}


def tolerance(dtype: torch.dtype, width: float, height: float) -> float:
    """The round-off tolerance of ``dtype`` on a ``width x height`` field (see the module docstring)."""
    return _REL_TOL.get(dtype, 1e-9) * max(float(width), float(height), 1.0)


class Boxes(NamedTuple):
    """Grown obstacles ``[Bo, K]`` and the shrunk test boxes (obstacles then seams) the visibility test uses."""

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


def grow_boxes(obstacles: torch.Tensor, grow: float, tol: float) -> Boxes:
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
    return Boxes(lo, hi, active, c, hs, c - hs, c + hs)


def _corners(lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    """``[B, K, 2]`` boxes -> ``[B, 4K, 2]`` corners, box ``k`` at ``4k .. 4k + 3`` (ll, lr, ur, ul)."""
    lr = torch.stack([hi[..., 0], lo[..., 1]], -1)
    ul = torch.stack([lo[..., 0], hi[..., 1]], -1)
    return torch.stack([lo, lr, hi, ul], -2).flatten(-3, -2)


def _points_free(p: torch.Tensor, bx: Boxes, width: float, height: float, tol: float) -> torch.Tensor:
    """``[B, N, 2]`` points -> ``[B, N]``: inside the closed field and in no (shrunk) open box."""
    x, y = p[..., 0], p[..., 1]
    in_field = (x >= -tol) & (x <= width + tol) & (y >= -tol) & (y <= height + tol)
    rel = (p.unsqueeze(-2) - bx.c.unsqueeze(-3)).abs()  # [B, N, K, 2]
    inside = (rel < bx.hs.unsqueeze(-3)).all(-1).any(-1)
    return in_field & ~inside


def _segments_blocked(p: torch.Tensor, q: torch.Tensor, bx: Boxes, rows: torch.Tensor | None = None) -> torch.Tensor:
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


class CornerGraph(NamedTuple):
    """The ``M = 4 K`` grown corners of ``Bo`` obstacle sets and their visibility edges."""

    corners: torch.Tensor  # [Bo, M, 2]
    ok: torch.Tensor  # [Bo, M] corner usable
    sign: torch.Tensor  # [M] 1 at ll / ur corners, -1 at lr / ul
    w: torch.Tensor  # [Bo, M, M] corner-to-corner edge lengths, inf where there is no edge


def corner_graph(bx: Boxes, width: float, height: float, tol: float) -> CornerGraph:
    """The corners of ``Bo`` obstacle sets and which pairs see each other."""
    bo, k = bx.lo.shape[0], bx.lo.shape[1]
    m = 4 * k
    dev, dt = bx.c.device, bx.c.dtype
    corners = _corners(bx.lo, bx.hi)  # [Bo, M, 2]
    ok = bx.active.repeat_interleave(4, dim=-1) & _points_free(corners, bx, width, height, tol)
    sign = torch.tensor([1.0, -1.0, 1.0, -1.0], dtype=dt, device=dev).repeat(k)
    w = torch.full((bo, m, m), math.inf, dtype=dt, device=dev)
    if m == 0:
        return CornerGraph(corners, ok, sign, w)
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
    return CornerGraph(corners, ok, sign, w)


class EndEdges(NamedTuple):
    """The edges from the start and to the goal of ``B`` robots."""

    w_sc: torch.Tensor  # [B, M] start-to-corner edge lengths
    h0: torch.Tensor  # [B, M] cost from a corner straight to the goal, inf where it does not see the target
    direct: torch.Tensor  # [B] cost from the start straight to the goal
    valid: torch.Tensor  # [B] start and target free


def end_edges(
    start: torch.Tensor,
    target: torch.Tensor,
    bx: Boxes,
    cg: CornerGraph,
    width: float,
    height: float,
    goal_radius: float,
    tol: float,
) -> EndEdges:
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
    return EndEdges(w_sc, h0, direct, valid)
