"""Swept tests of candidate moves on a polygon field, with the env's own collision geometry.

A polygon :class:`~rsac_rl.envs.FieldEnv` steps its robots against convex pieces (``n . x < c + g``, bevelled)
and exact disks (:mod:`rsac_rl.envs.polygon_geometry`). :func:`moves_blocked` asks the question the env's
step asks, for many candidate moves at once: can the straight move ``p + t d`` (``t`` in ``[0, 1]``) enter
an obstacle, each obstacle starting where it is now (its ``offsets``) and moving at most ``speed`` during
the step? In the obstacle's frame the robot sweeps ``p + t (d - v)`` with ``|v| <= speed``, which enters
the piece grown by ``grow`` only if ``p + t d`` enters the piece grown by ``grow + speed * t``: a
Cyrus-Beck test whose planes move outwards at ``speed`` (disks: a quadratic in ``t``). Unlike a test against
the obstacles grown by ``grow + speed`` it lets a robot that an obstacle came close to step away from it (a
full step away outruns an obstacle slower than the robot).

:func:`chords_blocked` asks the same for moves that each have their own start and growth (the chords of a
steering robot's arcs, :mod:`rsac_rl.safety.arc_moves`).

The field's outside is not tested: the env stops a move that would leave the field before the boundary, on
the same line, so the move it makes is a part of the tested one.

This module only reads the env (``env._tables.poly``, ``env._cfg.poly``, ``env.layout.field``); the env's
``obstacles`` key holds each obstacle's bounding box, so its offset is ``obstacles[..., :2] - base[:, :2]``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import torch

from rsac_rl.envs.polygon_geometry import PolyGeometry, PolyTables
from rsac_rl.fields import Field

__all__ = ["PolyParts", "chords_blocked", "moves_blocked", "obstacle_offsets", "poly_parts"]

#: Plane denominators below this are parallel (as :func:`rsac_rl.envs.polygon_physics.convex_entry`).
_EPS = 1e-9
#: Elements of the widest temporary (robots x moves x pieces x planes) per chunk.
_CHUNK = 1 << 21


class PolyParts(NamedTuple):
    """What a polygon env steps with: its tables (on the env's device), static facts and field."""

    tables: PolyTables
    geometry: PolyGeometry
    field: Field


def poly_parts(env: Any) -> PolyParts | None:
    """The polygon parts of ``env`` (a :class:`~rsac_rl.envs.FieldEnv`); None where it takes the rectangle
    step (the paper map, random and rectangle layouts), so rectangle worlds keep their own code path."""
    cfg, tables = getattr(env, "_cfg", None), getattr(env, "_tables", None)
    pg = getattr(cfg, "poly", None)
    t = getattr(tables, "poly", None)
    if pg is None or t is None or env.layout is None or env.layout.field is None:
        return None
    return PolyParts(t, pg, env.layout.field)


def obstacle_offsets(obstacles: torch.Tensor, t: PolyTables) -> torch.Tensor:
    """Each obstacle's translation ``[..., K, 2]`` from the env's ``obstacles`` ``[..., K, 4]`` (bounding boxes)."""
    return obstacles[..., :2] - t.base[:, :2].to(obstacles.device, obstacles.dtype)


def _convex_hit(px, py, dx, dy, planes: torch.Tensor, grow: float | torch.Tensor, speed: float) -> torch.Tensor:  # noqa: ANN001
    """Whether ``p + t d`` (planes ``[..., 1]``) enters for some ``t`` in ``[0, 1]`` the open interior of convex
    pieces ``[3, ..., Q]`` whose planes sit at ``c + grow + speed * t``: ``[...]`` bool (Cyrus-Beck)."""
    nx, ny, c = planes.unbind(0)
    num = (c + grow) - (nx * px + ny * py)
    den = nx * dx + ny * dy - speed
    den = torch.where(den.abs() > _EPS, den, 0.0)  # parallel: +-inf by num's sign ("always in" / "never")
    t = num / den
    enter = torch.where(den < 0, t, -math.inf).amax(-1).clamp(min=0.0)
    leave = torch.where(den < 0, math.inf, t).amin(-1).clamp(max=1.0)
    return enter < leave


def _disk_hit(fx, fy, dx, dy, radius: torch.Tensor, speed: float) -> torch.Tensor:  # noqa: ANN001
    """Whether ``f + t d`` (relative to a disk's centre) enters for some ``t`` in ``[0, 1]`` the open disk of
    radius ``radius + speed * t`` (all broadcastable): ``|f + t d|^2 < (radius + speed t)^2``."""
    # q(t) = a t^2 + 2 b t + cc < 0 for some t in [0, 1]: at an end, or (a > 0) at the vertex t* = -b / a
    # inside, where q(t*) < 0 <=> b^2 - a cc > 0. No division: a move as long as the obstacles' speed has
    # a ~ 0, where the roots' quotient loses every digit (a fan move of 0.3 m among posts moving 0.3 m per step
    # was let through into a post)
    a = dx * dx + dy * dy - speed * speed
    b = fx * dx + fy * dy - radius * speed
    cc = fx * fx + fy * fy - radius * radius
    inside = (a > 0) & (b < 0) & (-b < a) & (b * b - a * cc > 0)
    return (cc < 0) | (a + 2 * b + cc < 0) | inside


def _blocked_chunk(
    pos: torch.Tensor, moves: torch.Tensor, off: torch.Tensor, t: PolyTables, pg: PolyGeometry, grow: float,
    speed: float,
) -> torch.Tensor:  # fmt: skip
    """:func:`moves_blocked` on one chunk of rows (``[n, 2]``, ``[n, M, 2]``, ``[n, K, 2]`` -> ``[n, M]``)."""
    n, m = moves.shape[:2]
    kp = pg.num_polygons
    out = torch.zeros(n, m, dtype=torch.bool, device=pos.device)
    dx, dy = moves[..., 0, None], moves[..., 1, None]  # [n, M, 1]
    if kp:
        planes = t.planes.view(3, kp, -1, t.planes.shape[-1])  # [3, Kp, Pk, Q]
        sx = (pos[:, None, 0] - off[:, :kp, 0])[:, None]  # [n, 1, Kp]
        sy = (pos[:, None, 1] - off[:, :kp, 1])[:, None]
        hit = _convex_hit(*(v[..., None, None] for v in (sx, sy, dx, dy)), planes, grow, speed)  # [n, M, Kp, Pk]
        out |= hit.flatten(2).any(-1)
    if pg.num_circles:
        c = t.circles[:, :2] + off[:, kp:]  # [n, C, 2]
        fx, fy = (pos[:, None, 0] - c[..., 0])[:, None], (pos[:, None, 1] - c[..., 1])[:, None]  # [n, 1, C]
        out |= _disk_hit(fx, fy, dx, dy, t.circles[:, 2] + grow, speed).any(-1)
    return out


def moves_blocked(
    pos: torch.Tensor,
    moves: torch.Tensor,
    offsets: torch.Tensor | None,
    t: PolyTables,
    pg: PolyGeometry,
    grow: float,
    speed: float = 0.0,
) -> torch.Tensor:
    """Whether each move can enter an obstacle grown by ``grow`` that moves at most ``speed`` during it (the
    env's pieces and disks; touching is no hit).

    Args:
        pos: ``[N, 2]`` robot positions; moves: ``[N, M, 2]`` displacements (field units).
        offsets: ``[N, K, 2]`` the obstacles' translations now (None: as laid out).
        t, pg: the field's tables and facts (:func:`poly_parts`); grow: the growth (robot radius and more);
        speed: how far an obstacle can move during the move (0: static).

    Returns:
        ``[N, M]`` bool. A zero move from a point within ``grow`` of an obstacle counts as blocked.
    """
    n, m = moves.shape[:2]
    k = pg.num_polygons + pg.num_circles
    if offsets is None:
        offsets = pos.new_zeros(n, k, 2)
    per_row = max(1, m * max(t.planes.shape[1], 1) * max(t.planes.shape[-1], 1) + m * max(pg.num_circles, 1))
    step = max(1, _CHUNK // per_row)
    parts = [
        _blocked_chunk(pos[i : i + step], moves[i : i + step], offsets[i : i + step], t, pg, float(grow), float(speed))
        for i in range(0, n, step)
    ]
    return torch.cat(parts, 0) if parts else torch.zeros(0, m, dtype=torch.bool, device=pos.device)


def _chords_chunk(
    start: torch.Tensor, moves: torch.Tensor, off: torch.Tensor, t: PolyTables, pg: PolyGeometry, grow: torch.Tensor,
    speed: float,
) -> torch.Tensor:  # fmt: skip
    """:func:`chords_blocked` on one chunk of rows (``[n, M, 2]``, ``[n, M, 2]``, ``[n, K, 2]``, ``[n, M]``)."""
    n, m = moves.shape[:2]
    kp = pg.num_polygons
    out = torch.zeros(n, m, dtype=torch.bool, device=start.device)
    dx, dy = moves[..., 0, None], moves[..., 1, None]  # [n, M, 1]
    if kp:
        planes = t.planes.view(3, kp, -1, t.planes.shape[-1])  # [3, Kp, Pk, Q]
        sx = start[..., 0, None] - off[:, None, :kp, 0]  # [n, M, Kp]
        sy = start[..., 1, None] - off[:, None, :kp, 1]
        g = grow[..., None, None, None]  # [n, M, 1, 1, 1]
        hit = _convex_hit(*(v[..., None, None] for v in (sx, sy, dx, dy)), planes, g, speed)  # [n, M, Kp, Pk]
        out |= hit.flatten(2).any(-1)
    if pg.num_circles:
        c = t.circles[:, :2] + off[:, kp:]  # [n, C, 2]
        fx = start[..., 0, None] - c[:, None, :, 0]  # [n, M, C]
        fy = start[..., 1, None] - c[:, None, :, 1]
        out |= _disk_hit(fx, fy, dx, dy, t.circles[:, 2] + grow[..., None], speed).any(-1)
    return out


def chords_blocked(
    start: torch.Tensor,
    moves: torch.Tensor,
    offsets: torch.Tensor,
    t: PolyTables,
    pg: PolyGeometry,
    grow: torch.Tensor,
    speed: float = 0.0,
) -> torch.Tensor:
    """:func:`moves_blocked` with a start point and a growth per move (the chords of arc plans).

    Args:
        start: ``[N, M, 2]`` each move's start; moves: ``[N, M, 2]`` displacements.
        offsets: ``[N, K, 2]`` the obstacles' translations now; grow: ``[N, M]`` each move's growth;
        speed: how far an obstacle can move during one move.

    Returns:
        ``[N, M]`` bool (a zero move from a point within its growth of an obstacle counts as blocked).
    """
    n, m = moves.shape[:2]
    per_row = max(1, m * max(t.planes.shape[1], 1) * max(t.planes.shape[-1], 1) + m * max(pg.num_circles, 1))
    step = max(1, _CHUNK // per_row)
    parts = [
        _chords_chunk(start[i : i + step], moves[i : i + step], offsets[i : i + step], t, pg, grow[i : i + step],
                      float(speed))
        for i in range(0, n, step)
    ]  # fmt: skip
    return torch.cat(parts, 0) if parts else torch.zeros(0, m, dtype=torch.bool, device=start.device)
