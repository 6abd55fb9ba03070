"""Swept tests of candidate moves on a polygon field, with the env's own collision geometry.

A polygon :class:`~rsac_rl.envs.FieldEnv` steps its robots against convex pieces (``n . x < c + g``, bevelled)
and exact disks (:mod:`rsac_rl.envs.polygon_geometry`). :func:`moves_blocked` asks the same question the
env's step asks, for many candidate moves at once and with any growth: does the straight move from ``p``
enter an obstacle grown by ``grow``, with every obstacle where it is now (its ``offsets``)? With
``grow = robot_radius + obstacle_speed`` (+ a margin) a move that passes cannot hit an obstacle that moves
at most ``obstacle_speed`` during the step (in the obstacle's frame the robot sweeps ``p + t (d - v)``,
within ``t |v| <= speed`` of ``p + t d``; a grown piece contains the piece dilated by the growth).

The field's outside is not tested: the env stops a move that would leave the field before the boundary, on
the same line, so the move it makes is a part of the tested one.

This module only reads the env (``env._tables.poly``, ``env._cfg.poly``, ``env.layout.field``); the env's
``obstacles`` key holds each obstacle's bounding box, so its offset is ``obstacles[..., :2] - base[:, :2]``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import torch

from rsac_rl.envs.polygon_geometry import PolyGeometry, PolyTables
from rsac_rl.envs.polygon_physics import convex_entry, disk_entry
from rsac_rl.fields import Field

__all__ = ["PolyParts", "moves_blocked", "obstacle_offsets", "poly_parts"]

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


def _blocked_chunk(
    pos: torch.Tensor, moves: torch.Tensor, off: torch.Tensor, t: PolyTables, pg: PolyGeometry, grow: float
) -> torch.Tensor:
    """:func:`moves_blocked` on one chunk of rows (``[n, 2]``, ``[n, M, 2]``, ``[n, K, 2]`` -> ``[n, M]``)."""
    n, m = moves.shape[:2]
    kp = pg.num_polygons
    out = torch.zeros(n, m, dtype=torch.bool, device=pos.device)
    dx, dy = moves[..., 0, None], moves[..., 1, None]  # [n, M, 1]
    if kp:
        planes = t.planes.view(3, kp, -1, t.planes.shape[-1])  # [3, Kp, Pk, Q]
        sx = (pos[:, None, 0] - off[:, :kp, 0])[:, None]  # [n, 1, Kp]
        sy = (pos[:, None, 1] - off[:, :kp, 1])[:, None]
        e = convex_entry(*(v[..., None, None] for v in (sx, sy, dx, dy)), planes, grow)  # [n, M, Kp, Pk]
        out |= e.isfinite().flatten(2).any(-1)
    if pg.num_circles:
        c = t.circles[:, :2] + off[:, kp:]  # [n, C, 2]
        fx, fy = (pos[:, None, 0] - c[..., 0])[:, None], (pos[:, None, 1] - c[..., 1])[:, None]  # [n, 1, C]
        out |= disk_entry(fx, fy, dx, dy, t.circles[:, 2] + grow).isfinite().any(-1)
    return out


def moves_blocked(
    pos: torch.Tensor,
    moves: torch.Tensor,
    offsets: torch.Tensor | None,
    t: PolyTables,
    pg: PolyGeometry,
    grow: float,
) -> torch.Tensor:
    """Whether each move enters an obstacle grown by ``grow`` (the env's pieces and disks; touching is no hit).

    Args:
        pos: ``[N, 2]`` robot positions; moves: ``[N, M, 2]`` displacements (field units).
        offsets: ``[N, K, 2]`` the obstacles' translations now (None: as laid out).
        t, pg: the field's tables and facts (:func:`poly_parts`); grow: the growth (robot radius and more).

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
        _blocked_chunk(pos[i : i + step], moves[i : i + step], offsets[i : i + step], t, pg, float(grow))
        for i in range(0, n, step)
    ]
    return torch.cat(parts, 0) if parts else torch.zeros(0, m, dtype=torch.bool, device=pos.device)
