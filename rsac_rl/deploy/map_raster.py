"""The map view of a map-conditioned policy (``env.map_observation.kind=raster``) in numpy, for a robot
without torch: the same values as :class:`rsac_rl.envs.map_view.MapView` (tested equal within 1e-5).

``rsac-export checkpoint=... map=FIELD`` writes the field's raster beside the policy (``<out>.map.npz``:
``occupied`` ``[H, W]``, ``cell_size``, ``width``, ``height``); :class:`~rsac_rl.deploy.runtime.OnnxPolicy`
reads it with ``map=`` and appends the view to every observation it builds.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["FieldMap", "load_map", "map_view"]


@dataclass(frozen=True)
class FieldMap:
    """A field's occupancy raster (``occupied`` ``[H, W]`` in ``[0, 1]``, cell ``(i, j)`` centred at
    ``((j + 0.5) * cell_size, (i + 0.5) * cell_size)``) and the field's size."""

    occupied: np.ndarray
    cell_size: float
    width: float
    height: float


def load_map(path: str | Path) -> FieldMap:
    """The ``.map.npz`` that ``rsac-export ... map=FIELD`` writes."""
    with np.load(path) as z:
        return FieldMap(z["occupied"].astype(np.float32), float(z["cell_size"]), float(z["width"]), float(z["height"]))


def map_view(obs: np.ndarray, field_map: FieldMap, cells: int, steering: bool) -> np.ndarray:
    """The occupancy view ``[N, cells * cells]`` at each observation's pose (``obs`` ``[N, D]``: position in
    ``[-1, 1]`` at columns 0-1, ``cos, sin`` of the heading at 2-3 for a steering robot): bilinear between
    cell centres, everything beyond the raster occupied (``grid_sample(align_corners=False)`` with zero
    padding of the free fraction)."""
    obs = np.atleast_2d(np.asarray(obs, dtype=np.float32))
    size = np.float32(field_map.cell_size)
    offs = (np.arange(cells, dtype=np.float32) + np.float32(0.5 - cells / 2)) * size
    oy, ox = np.meshgrid(offs, offs, indexing="ij")
    off = np.stack([ox.ravel(), oy.ravel()], -1)[None]  # [1, C*C, 2]
    if steering:
        c, s = obs[:, 2:3], obs[:, 3:4]
        off = np.stack([c * off[..., 0] - s * off[..., 1], s * off[..., 0] + c * off[..., 1]], -1)
    pos = (obs[:, :2] + 1) / 2 * np.array([field_map.width, field_map.height], dtype=np.float32)
    pts = pos[:, None, :] + off
    free = 1.0 - field_map.occupied
    h, w = free.shape
    u, v = pts[..., 0] / size - 0.5, pts[..., 1] / size - 0.5  # continuous column, row
    x0, y0 = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
    fx, fy = u - x0, v - y0
    total = np.zeros(u.shape, dtype=np.float32)
    for dx, dy, wgt in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        xi, yi = x0 + dx, y0 + dy
        inside = (xi >= 0) & (xi < w) & (yi >= 0) & (yi < h)
        total += np.where(inside, free[yi.clip(0, h - 1), xi.clip(0, w - 1)], 0.0) * wgt
    return (1.0 - total).astype(np.float32)
