"""The map the robot already has, as part of its observation (``env.map_observation``, issue #28).

An agricultural robot knows its field's boundary and static obstacles. Two views of that map, appended to the
observation ``[N, D]`` (aligned with the field for a holonomic robot, turning with a steering robot's heading
as its lidar does), both read from a raster of the field:

* ``env.map_observation.kind=raster``: ``C * C`` values, the occupancy of a ``C x C`` grid of points around the
  robot (``cell_size`` apart, centred on it);
* ``kind=rays``: ``rays`` values, how far each of ``rays`` directions is clear for the robot's body, over
  ``reach``: sphere tracing (``trace_steps`` steps, :data:`~rsac_rl.deploy.map_raster.TRACE_STEPS` by
  default, each advancing by the clearance where the ray has got to) on a clearance raster, the distance to
  the nearest cell at least half occupied (signed, ``scipy.ndimage.distance_transform_edt``); a ray grazing
  an obstacle may stop short, and a ray that leaves the raster goes up to half a cell beyond it. The raster
  is of the robot's centre (obstacles grown by its radius), so a gap narrower than the robot is closed: where
  the lidar sees between two trees of an orchard row, the map rays see the row.

The raster (:func:`field_raster`) holds per cell of side ``cell_size`` the fraction of ``samples x samples``
sub-points that the robot's centre may not occupy (outside the boundary or within ``robot_radius`` of an
obstacle: :meth:`rsac_rl.fields.Field.contains`); beyond the raster everything is occupied. A grid point reads
it by bilinear interpolation between cell centres (``torch.nn.functional.grid_sample``, zero padding of the
free fraction), so the view changes smoothly with the pose. The pose is the observation's own (its first two
values, and ``cos, sin`` of the heading for a steering robot): a pose error (``env.noise.pose_std``) moves
the view as it moves the rest of the observation, and a robot outside our stack builds the same view from its
own observation (:func:`rsac_rl.deploy.map_raster.map_view`, numpy, tested equal).

Moving obstacles are not in the map (the lidar sees them). Why our own ~100 lines: no library samples a
per-robot rotated window of a raster in a batched torch step; the sampling itself is torch's ``grid_sample``.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
import torch.nn.functional as F
from scipy.ndimage import distance_transform_edt

from rsac_rl.deploy.map_raster import TRACE_STEPS, FieldMap, ray_directions, trace_steps, view_offsets
from rsac_rl.fields import Field

if TYPE_CHECKING:
    from rsac_rl.envs.field_env import FieldEnv

__all__ = ["MAP_KINDS", "MapSpec", "MapView", "env_map_view", "field_raster"]

MAP_KINDS = ("none", "raster", "rays")

#: Rasters built, by (field, radius, cell size, samples): the same field in many envs is rasterised once.
_RASTERS: OrderedDict[tuple, FieldMap] = OrderedDict()
_RASTERS_KEPT = 256


@dataclass(frozen=True)
class MapSpec:
    """``env.map_observation``: ``kind`` none | raster | rays; ``cells`` ``C`` (raster: the view is ``C x C``);
    ``rays`` and ``reach`` (rays: how many, how far; None: twice the lidar's range); ``cell_size`` (field
    units; None: 2 step lengths for a raster view, half a step for rays); ``samples`` sub-points per cell side;
    ``trace_steps`` (rays: sphere-tracing steps; a ray far along a wall or through a gap needs more)."""

    kind: str = "none"
    cells: int = 16
    cell_size: float | None = None
    samples: int = 3
    rays: int = 32
    reach: float | None = None
    trace_steps: int = TRACE_STEPS

    def __post_init__(self) -> None:
        if self.kind not in MAP_KINDS:
            raise ValueError(f"env.map_observation.kind must be one of {MAP_KINDS}, got {self.kind!r}")
        if min(int(self.cells), int(self.samples), int(self.rays), int(self.trace_steps)) < 1:
            raise ValueError("env.map_observation.cells, .rays, .samples and .trace_steps must be >= 1")
        if self.reach is not None and not (math.isfinite(self.reach) and self.reach > 0):
            raise ValueError(f"env.map_observation.reach must be > 0 (or null), got {self.reach!r}")
        if self.cell_size is not None and not (math.isfinite(self.cell_size) and self.cell_size > 0):
            raise ValueError(f"env.map_observation.cell_size must be > 0 (or null), got {self.cell_size!r}")

    @classmethod
    def from_any(cls, value: MapSpec | Mapping[str, Any] | None) -> MapSpec:
        """From a spec, a config mapping or None (off)."""
        if isinstance(value, MapSpec):
            return value
        return cls(**dict(value or {}))

    @property
    def active(self) -> bool:
        """Whether the observation carries the map."""
        return self.kind != "none"

    @property
    def dim(self) -> int:
        """Values the map adds to the observation (0 when off)."""
        return {"none": 0, "raster": int(self.cells) ** 2, "rays": int(self.rays)}[self.kind]

    def resolved(self, step_length: float, lidar_range: float) -> dict[str, Any]:
        """The view's constants with the defaults filled in (what an exported policy records)."""
        out: dict[str, Any] = {"kind": self.kind, "cells": int(self.cells)}
        default = 2.0 * step_length if self.kind == "raster" else 0.5 * step_length
        out["cell_size"] = float(self.cell_size if self.cell_size is not None else default)
        if self.kind == "rays":
            out["rays"] = int(self.rays)
            out["reach"] = float(self.reach if self.reach is not None else 2.0 * lidar_range)
            out["trace_steps"] = int(self.trace_steps)
        return out


def field_raster(field: Field, radius: float, cell_size: float, samples: int = 3) -> FieldMap:
    """The occupancy and clearance rasters of ``field`` for a robot of ``radius`` (cached; see the module
    docstring and :class:`~rsac_rl.deploy.map_raster.FieldMap`)."""
    key = (field, float(radius), float(cell_size), int(samples))
    hit = _RASTERS.get(key)
    if hit is None:
        w, h = math.ceil(field.width / cell_size), math.ceil(field.height / cell_size)
        sub = (np.arange(samples) + 0.5) / samples * cell_size
        xs = (np.arange(w)[:, None] * cell_size + sub).reshape(-1)
        ys = (np.arange(h)[:, None] * cell_size + sub).reshape(-1)
        gx, gy = np.meshgrid(xs, ys)  # [h * samples, w * samples]
        free = field.contains(np.stack([gx.ravel(), gy.ravel()], -1), radius).reshape(gx.shape)
        occ = 1.0 - free.reshape(h, samples, w, samples).mean(axis=(1, 3))
        open_ = np.pad(occ < 0.5, 1, constant_values=False)  # beyond the raster: blocked
        to_blocked = distance_transform_edt(open_, sampling=cell_size)[1:-1, 1:-1]
        to_open = distance_transform_edt(~open_, sampling=cell_size)[1:-1, 1:-1]
        clear = np.where(open_[1:-1, 1:-1], to_blocked - cell_size / 2, cell_size / 2 - to_open)
        rasters = (occ.astype(np.float32), clear.astype(np.float32))
        hit = _RASTERS[key] = FieldMap(*rasters, float(cell_size), float(field.width), float(field.height))
        if len(_RASTERS) > _RASTERS_KEPT:
            _RASTERS.popitem(last=False)
    _RASTERS.move_to_end(key)
    return hit


class MapView:
    """Appends the map view to observations (see the module docstring).

    Args:
        spec: the view's resolved constants (:meth:`MapSpec.resolved`); raster: the field's rasters and size
            (:func:`field_raster`); steering: the observation is egocentric (``cos, sin`` of the heading at
            columns 2-3) and the view turns with it.

    Shapes: :meth:`__call__` maps ``[N, D]`` to ``[N, D + V]``: ``raster`` ``V = C * C`` occupancies (row-major:
    ``C`` rows along the robot's left (``y``) axis from right to left, ``C`` columns from behind to ahead);
    ``rays`` ``V = rays`` clear ranges over ``reach`` (ray ``k`` at ``2 pi k / rays``, from the heading for a
    steering robot), by sphere tracing on the clearance raster.
    """

    def __init__(self, spec: dict[str, Any], raster: FieldMap, steering: bool) -> None:
        self.spec, self.raster, self.steering = spec, raster, steering
        self.field = torch.tensor([raster.width, raster.height], dtype=torch.float32)
        rays = spec["kind"] == "rays"
        pts = ray_directions(spec["rays"]) if rays else view_offsets(spec["cells"], spec["cell_size"])
        self._offsets = torch.from_numpy(pts)  # [P, 2] in the robot's frame: raster points or ray directions
        layer = raster.clearance if rays else 1.0 - raster.occupied  # zero padding: blocked beyond the raster
        self._layer = torch.from_numpy(np.ascontiguousarray(layer))[None, None]  # [1, 1, H, W]
        h, w = raster.occupied.shape
        self._extent = torch.tensor([w * raster.cell_size, h * raster.cell_size], dtype=torch.float32)

    def view(self, obs: torch.Tensor) -> torch.Tensor:
        """The map view ``[N, V]`` at each observation's pose."""
        pos = (obs[:, :2] + 1) / 2 * self.field.to(obs.device)
        off = self._offsets.to(obs.device)
        if self.steering:
            c, s = obs[:, 2:3], obs[:, 3:4]
            off = torch.stack([c * off[:, 0] - s * off[:, 1], s * off[:, 0] + c * off[:, 1]], -1)  # [N, P, 2]
        if self.spec["kind"] != "rays":
            return 1.0 - self._sample(pos[:, None, :] + off)
        reach = float(self.spec["reach"])
        t = torch.zeros(pos.shape[0], off.shape[-2], device=obs.device)
        for _ in range(trace_steps(self.spec)):  # sphere tracing: advance by the clearance where the ray has got to
            t = (t + self._sample(pos[:, None, :] + t[..., None] * off).clamp(min=0)).clamp(max=reach)
        return t / reach

    def _sample(self, pts: torch.Tensor) -> torch.Tensor:
        """The layer (free fraction or clearance) at ``pts`` ``[N, P, 2]``: bilinear, 0 beyond the raster."""
        grid = pts / self._extent.to(pts.device) * 2 - 1  # align_corners=False: -1 is the raster's edge
        out = F.grid_sample(self._layer.to(pts.device), grid[None], align_corners=False, padding_mode="zeros")
        return out[0, 0]

    def __call__(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.cat([obs, self.view(obs)], -1)


def env_map_view(env: FieldEnv) -> MapView | None:
    """The :class:`MapView` of a :class:`~rsac_rl.envs.FieldEnv` (its ``map_spec``, field, robot radius, step
    length and kinematics); None when ``env.map_observation`` is off.

    Raises:
        ValueError: the env has no fixed field (``env.layout=random`` rectangle fields: not supported).
    """
    spec = env.map_spec
    if not spec.active:
        return None
    layout = env.layout
    field = None if layout is None else layout.field
    if layout is not None and field is None:  # the paper map, a rectangle layout
        field = Field.rectangle(layout.width, layout.height, layout.obstacles, name=layout.name)
    if field is None:
        raise ValueError(
            "env.map_observation needs a fixed field or generated real fields (env.layout=FILE, paper, KIND:SEED "
            "or env.layout=random with a real-field generator); rectangle fields drawn per robot are not supported"
        )
    view = spec.resolved(env.step_length, env.lidar_range)
    raster = field_raster(field, env.robot_radius, view["cell_size"], int(spec.samples))
    return MapView(view, raster, env.robot.kind != "holonomic")
