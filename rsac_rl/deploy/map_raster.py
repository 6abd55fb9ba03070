"""The map view of a map-conditioned policy (``env.map_observation.kind=raster|rays``) in numpy, for a robot
without torch: the same values as :class:`rsac_rl.envs.map_view.MapView` (tested equal within 1e-5); the
view's points (:func:`view_offsets`, :func:`ray_directions`) and :data:`TRACE_STEPS` are shared with it.

``rsac-export checkpoint=... map=FIELD`` writes the field's rasters beside the policy (``<out>.map.npz``:
``occupied`` and ``clearance`` ``[H, W]``, ``cell_size``, ``width``, ``height``);
:class:`~rsac_rl.deploy.runtime.OnnxPolicy` reads it with ``map=`` and appends the view to every observation.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

__all__ = [
    "TRACE_STEPS",
    "FieldMap",
    "bilinear",
    "load_map",
    "map_view",
    "ray_directions",
    "trace_steps",
    "view_offsets",
]

#: Sphere-tracing steps of a map ray (``kind=rays``): each advances by the clearance where the ray has got to.
TRACE_STEPS = 12


def trace_steps(spec: dict) -> int:
    """The sphere-tracing steps of a rays ``spec`` (``env.map_observation.trace_steps``; specs exported before
    that key existed traced :data:`TRACE_STEPS`)."""
    return int(spec.get("trace_steps", TRACE_STEPS))


@dataclass(frozen=True, eq=False)
class FieldMap:
    """A field's rasters and size, what the env's view and the runtime's read.

    ``occupied`` ``[H, W]`` float32 in ``[0, 1]`` (cell ``(i, j)`` centred at ``((j + 0.5) * cell_size,
    (i + 0.5) * cell_size)``, origin at (0, 0)); ``clearance`` ``[H, W]`` (field units, signed: in an open cell
    the distance from its centre to the nearest blocked cell's centre (at least half occupied, or beyond the
    raster) less half a cell, in a blocked cell minus the distance to the nearest open one less half a cell;
    bilinear, it crosses 0 on the boundary between them); ``width``, ``height``: the field's size.
    """

    occupied: np.ndarray
    clearance: np.ndarray
    cell_size: float
    width: float
    height: float

    @cached_property
    def padded_free(self) -> np.ndarray:
        """``1 - occupied`` with :data:`_PAD` zero cells around it: what the raster view interpolates."""
        return np.pad((1.0 - self.occupied).astype(np.float32), _PAD)

    @cached_property
    def padded_clearance(self) -> np.ndarray:
        """``clearance`` with :data:`_PAD` zero cells around it: what the map rays trace."""
        return np.pad(self.clearance.astype(np.float32), _PAD)

    def save(self, path: str | Path) -> Path:
        """Write it as ``.npz`` (what :func:`load_map` reads)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("wb") as f:
            np.savez(f, occupied=self.occupied, clearance=self.clearance, cell_size=self.cell_size,
                     width=self.width, height=self.height)  # fmt: skip
        return path


#: Zero cells around a raster for :func:`bilinear` (two: a point far outside reads two of them).
_PAD = 2


def load_map(path: str | Path) -> FieldMap:
    """The ``.map.npz`` that ``rsac-export ... map=FIELD`` writes (:meth:`FieldMap.save`)."""
    with np.load(path) as z:
        rasters = (z["occupied"].astype(np.float32), z["clearance"].astype(np.float32))
        return FieldMap(*rasters, float(z["cell_size"]), float(z["width"]), float(z["height"]))


def view_offsets(cells: int, cell_size: float) -> np.ndarray:
    """The raster view's points ``[C * C, 2]`` float32 in the robot's frame (x ahead or +x, y to the left or
    +y): the ``cells x cells`` grid ``cell_size`` apart, centred on the robot, row-major (rows along y)."""
    offs = (np.arange(cells, dtype=np.float32) + np.float32(0.5 - cells / 2)) * np.float32(cell_size)
    oy, ox = np.meshgrid(offs, offs, indexing="ij")
    return np.stack([ox.ravel(), oy.ravel()], -1)


def ray_directions(rays: int) -> np.ndarray:
    """The map rays' unit vectors ``[R, 2]`` float32 (ray ``k`` at ``2 pi k / R``)."""
    ang = np.arange(rays, dtype=np.float64) * (2 * np.pi / rays)
    return np.stack([np.cos(ang), np.sin(ang)], -1).astype(np.float32)


def map_view(obs: np.ndarray, field_map: FieldMap, spec: dict, steering: bool) -> np.ndarray:
    """The map view at each observation's pose (``obs`` ``[N, D]``: position in ``[-1, 1]`` at columns 0-1,
    ``cos, sin`` of the heading at 2-3 for a steering robot) for the exported ``map_observation`` ``spec``:
    ``raster`` ``[N, cells^2]`` occupancies, bilinear between cell centres, everything beyond the raster
    occupied (``grid_sample(align_corners=False)`` with zero padding of the free fraction); ``rays``
    ``[N, rays]`` clear ranges over ``reach``, by :func:`trace_steps` sphere-tracing steps on the clearance
    raster (each step advances by the clearance where the ray has got to; 0 beyond the raster)."""
    obs = np.atleast_2d(np.asarray(obs, dtype=np.float32))
    pos = (obs[:, :2] + 1) / 2 * np.array([field_map.width, field_map.height], dtype=np.float32)
    c, s = (obs[:, 2:3], obs[:, 3:4]) if steering else (np.float32(1), np.float32(0))
    if spec["kind"] == "raster":
        off = view_offsets(int(spec["cells"]), spec["cell_size"])[None]
        off = np.stack([c * off[..., 0] - s * off[..., 1], s * off[..., 0] + c * off[..., 1]], -1)
        return 1.0 - bilinear(field_map.padded_free, field_map.cell_size, pos[:, None, :] + off)
    u = ray_directions(int(spec["rays"]))[None]
    u = np.stack([c * u[..., 0] - s * u[..., 1], s * u[..., 0] + c * u[..., 1]], -1)  # [N or 1, R, 2]
    reach = np.float32(spec["reach"])
    t = np.zeros((obs.shape[0], u.shape[1]), dtype=np.float32)
    for _ in range(trace_steps(spec)):
        d = bilinear(field_map.padded_clearance, field_map.cell_size, pos[:, None, :] + t[..., None] * u)
        t = np.minimum(t + np.maximum(d, 0), reach)
    return (t / reach).astype(np.float32)


def bilinear(padded: np.ndarray, cell_size: float, pts: np.ndarray) -> np.ndarray:
    """A raster (cell ``(i, j)`` centred at ``((j + 0.5), (i + 0.5)) * cell_size``), given with :data:`_PAD`
    zero cells around it (``FieldMap.padded_*``), at the points ``[..., 2]``: bilinear between cell centres, 0
    beyond it (``grid_sample(align_corners=False)``, zero padding)."""
    hp, wp = padded.shape
    size = np.float32(cell_size)
    u, v = pts[..., 0] / size - np.float32(0.5), pts[..., 1] / size - np.float32(0.5)  # continuous column, row
    x0, y0 = np.floor(u), np.floor(v)
    fx, fy = u - x0, v - y0
    xi = np.clip(x0.astype(np.int64) + _PAD, 0, wp - 2)  # far outside: two padding (zero) columns
    yi = np.clip(y0.astype(np.int64) + _PAD, 0, hp - 2)
    flat = padded.ravel()
    i00 = yi * wp + xi
    top = flat[i00] * (1 - fx) + flat[i00 + 1] * fx
    bottom = flat[i00 + wp] * (1 - fx) + flat[i00 + wp + 1] * fx
    return (top * (1 - fy) + bottom * fy).astype(np.float32)
