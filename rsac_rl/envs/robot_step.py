"""The step of a steering robot or a noisy one: :func:`~rsac_rl.envs.step.env_step` with kinematics, noise
and latency (``env.robot``, ``env.noise``); the holonomic noiseless step never comes here.

1. Actuation (:func:`rsac_rl.envs.noise.actuate`): the action executed is the one given ``latency_steps``
   ago, plus action noise.
2. Motion: holonomic, the paper's displacement; steering (:mod:`rsac_rl.envs.kinematics`), the speed and
   turn after their limits and the exact arc, its ``m`` chords tested at once
   (:func:`rsac_rl.envs.arc_physics.arc_physics`: the goal stops the robot in the disk; a collision or a
   move out of the field cancels the step). The heading follows the arc to where the robot stopped.
3. Sensing: the lidar at the end pose (turning with the robot: :mod:`rsac_rl.envs.ego_lidar`), then the
   noise of :func:`rsac_rl.envs.noise.sense` on what the policy observes (the physics and the reward use
   the true state).

Extra state (:func:`rsac_rl.envs.step.state_keys`): ``heading`` ``[N, 1]`` and ``velocity`` ``[N, 2]``
(speed, turn rate or steering angle) for steering robots; ``noise_scale`` ``[N, 6]``, ``action_queue``
``[N, L, 2]`` and ``seen_lidar`` ``[N, R]`` (the last observed readings) with noise.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch

from rsac_rl.envs.arc_physics import arc_physics
from rsac_rl.envs.ego_lidar import ego_directions, ego_poly_lidar, ego_rect_lidar
from rsac_rl.envs.geometry import inflate
from rsac_rl.envs.kinematics import Kinematics, arc_points, commands
from rsac_rl.envs.noise import actuate, sense
from rsac_rl.envs.physics import _Geometry, observation

if TYPE_CHECKING:
    from rsac_rl.envs.step import StepConfig, StepTables

__all__ = ["ego_observation", "robot_lidar", "robot_motion", "robot_observation"]


def ego_observation(
    pos: torch.Tensor,
    heading: torch.Tensor,
    target: torch.Tensor,
    velocity: torch.Tensor,
    lidar: torch.Tensor,
    prev_lidar: torch.Tensor,
    field: torch.Tensor,
    g: _Geometry,
    kin: Kinematics,
) -> torch.Tensor:
    """A steering robot's observation ``[N, 9 + 2R]``: position scaled to ``[-1, 1]`` (2), ``cos, sin`` of
    the heading (2), the vector to the target in the robot's frame (x ahead, y to the left) and its length,
    over the field's longer side (3), speed over the top speed and turn over its limit (2), lidar ranges over
    ``lidar_range`` (R, ray k at ``heading + 2 pi k / R``) and their change over ``2 * step_length`` (R)."""
    c, s = heading.cos(), heading.sin()
    rel = (target - pos) / max(g.width, g.height)
    ahead = rel[:, 0] * c + rel[:, 1] * s
    left = rel[:, 1] * c - rel[:, 0] * s
    speed = velocity[:, :1] / kin.speed_max
    turn = velocity[:, 1:] / kin.turn_max
    parts = [
        pos / field * 2 - 1,
        torch.stack([c, s, ahead, left], -1),
        rel.norm(dim=-1, keepdim=True),
        speed,
        turn,
        lidar / g.lidar_range,
        ((lidar - prev_lidar) / (2 * g.step_length)).clamp(-1, 1),
    ]
    return torch.cat(parts, dim=-1)


def robot_lidar(
    pos: torch.Tensor, heading: torch.Tensor | None, xywh: torch.Tensor, tables: StepTables, cfg: StepConfig
) -> torch.Tensor:
    """True lidar ``[N, R]`` at ``pos`` (``heading`` ``[N]``: turning rays; None: the holonomic table)."""
    from rsac_rl.envs.geometry import ray_cast_table
    from rsac_rl.envs.polygon_physics import poly_lidar

    g, r = cfg.geometry, tables.rays.inv.shape[0]
    if r == 0:
        return pos.new_zeros(pos.shape[0], 0)
    poly = cfg.poly is not None and tables.poly is not None
    offsets = None
    if poly and cfg.moving and xywh.shape[1]:
        offsets = xywh[..., :2] - tables.poly.base[:, :2]  # type: ignore[union-attr]
    if heading is None:
        if poly:
            return poly_lidar(pos, offsets, tables.poly, cfg.poly, g.lidar_range, tables.dense)  # type: ignore[arg-type]
        return ray_cast_table(pos, tables.rays, inflate(xywh, g.robot_radius), g.lidar_range)
    u = ego_directions(heading, r)
    if poly:
        return ego_poly_lidar(pos, u, offsets, tables.poly, cfg.poly, g.lidar_range)  # type: ignore[arg-type]
    return ego_rect_lidar(pos, u, inflate(xywh, g.robot_radius), tables.field, g.lidar_range)


def robot_motion(
    state: dict[str, torch.Tensor],
    action: torch.Tensor,
    theta: torch.Tensor | None,
    tables: StepTables,
    cfg: StepConfig,
) -> tuple[torch.Tensor, ...]:
    """Motion and physics of a steering robot for executed ``action`` ``[N, 2]``
    (:func:`~rsac_rl.envs.arc_physics.arc_physics` on the arc's chords): returns ``physics``'s tuple (lidar
    excluded), then the new heading ``[N]`` and velocity ``[N, 2]``."""
    kin, g = cfg.kin, cfg.geometry
    assert kin is not None
    p0, h0 = state["position"], state["heading"][:, 0]
    vel, turn = commands(action, state["velocity"], kin)
    m = kin.substeps
    fr = torch.arange(0, m + 1, dtype=torch.float32, device=p0.device) / m
    pts, _ = arc_points(p0, h0, vel[:, 0], turn, fr)
    poly = None
    if cfg.poly is not None and tables.poly is not None:
        poly = (tables.poly, cfg.poly, tables.dense)
    out = arc_physics(pts, state["obstacles"], state["target"], theta, tables.field, g, poly)
    pos, xywh, travelled, success, collision, left, dist = out
    heading = torch.remainder(h0 + turn * travelled + math.pi, 2 * math.pi) - math.pi
    vel = torch.where((collision | left)[:, None], 0.0, vel)  # a robot that hit something or a wall has stopped
    length = vel[:, 0].abs() * travelled  # the arc's length
    return pos, xywh, length, success, collision, left, dist, heading, vel


def robot_observation(
    new: dict[str, torch.Tensor],
    prev_seen: torch.Tensor,
    noise_z: torch.Tensor | None,
    tables: StepTables,
    cfg: StepConfig,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The observation ``[N, D]`` of the state ``new`` and the lidar the robot saw ``[N, R]`` (with noise
    when ``cfg.noise``; ``prev_seen``: the readings it saw a step before)."""
    g, kin = cfg.geometry, cfg.kin
    lidar, pos = new["lidar"], new["position"]
    heading = None if kin is None else new["heading"][:, 0]
    if cfg.noise is not None and noise_z is not None:
        lidar, pos, heading = sense(lidar, pos, heading, noise_z, new["noise_scale"], cfg.noise, g.lidar_range)
    if kin is None:
        return observation(pos, new["target"], lidar, prev_seen, tables.field, g), lidar
    assert heading is not None
    return ego_observation(pos, heading, new["target"], new["velocity"], lidar, prev_seen, tables.field, g, kin), lidar


def robot_actuation(
    state: dict[str, torch.Tensor], action: torch.Tensor, noise_z: torch.Tensor | None, cfg: StepConfig
) -> tuple[torch.Tensor, torch.Tensor | None]:
    """The executed action ``[N, 2]`` (latency, action noise) and the new action queue (None without noise)."""
    if cfg.noise is None or noise_z is None:
        return action.to(torch.float32), None
    r = state["lidar"].shape[1]
    return actuate(action, state["action_queue"], noise_z[:, 2 * r + 3 : 2 * r + 5], state["noise_scale"], cfg.noise)
