"""The pure tensor step of :class:`~rsac_rl.envs.field_env.FieldEnv` for ``N`` robots at once: motion,
swept collisions, goal test, lidar and obstacle motion (no env state, so it can run under ``torch.compile``).

Dynamics of one step, for every robot:

1. In dynamic mode every obstacle proposes a move of ``obstacle_speed`` in a fresh random direction,
   clipped so it stays inside the field. A move whose swept area would cover the robot (at its position
   before the step) or the target is cancelled for that obstacle, so every collision is the robot's doing.
2. The robot's displacement is ``action * step_length`` clipped to norm ``step_length`` (continuous) or a
   full step along heading ``2*pi*k/num_headings`` (discrete). The end point is clipped to the field:
   a robot that tries to leave the field is held at the boundary, gets ``reward.out_of_field`` and the
   episode goes on (``out_of_field`` is set for the episode).
3. The travelled segment is tested against every obstacle inflated by ``robot_radius``, in each moving
   obstacle's frame (relative displacement), so no step tunnels through a corner. Touching an edge is
   allowed; entering an interior is a collision: the episode ends and the robot stays where the step
   started (that point is never inside an obstacle, even one that keeps moving).
4. If the segment comes within ``goal_radius`` of the target before any collision, the robot stops at the
   first point of the goal disk, the episode ends with success and ``reward.goal`` is added.
5. ``max_steps`` truncates the episode (counted by the env).

The reward of a step is :func:`rsac_rl.envs.reward.step_reward`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from rsac_rl.envs.geometry import RayTable, entry_time, entry_time_xy, inflate, ray_cast_table, segment_goal_time

__all__ = ["check_action", "displacement", "observation", "physics_step"]


@dataclass(frozen=True)
class _Geometry:
    """The constants of :func:`physics_step` (hashable, so a compiled step specialises on them)."""

    width: float
    height: float
    step_length: float
    goal_radius: float
    robot_radius: float
    obstacle_speed: float
    lidar_range: float


def _move_obstacles(
    p0: torch.Tensor,
    d: torch.Tensor,
    xywh: torch.Tensor,
    boxes: torch.Tensor,
    target: torch.Tensor,
    theta: torch.Tensor,
    field: torch.Tensor,
    g: _Geometry,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Move the obstacles one step and test the robot's segment in each obstacle's frame.

    Args:
        p0: ``[N, 2]`` positions; d: ``[N, 2]`` displacements (already clipped to the field); xywh:
        ``[N, K, 4]`` obstacles and boxes their inflated copies; target: ``[N, 2]``; theta: ``[N, K]``
        uniform [0, 1) direction draws.

    Returns:
        t_hit ``[N]`` (first entry time of the segment, ``inf``: none), the moved xywh ``[N, K, 4]`` and
        their inflated boxes ``[N, K, 4]``.
    """
    # on flat x and y planes [N * K] (the same arithmetic per element as on [N, K, 2] tensors, in fewer ops;
    # flat, so a compiled kernel vectorises over all N * K pairs instead of K = 8 at a time)
    n, k = theta.shape
    ang = theta.reshape(-1) * (2 * math.pi)
    x, y, w, h = xywh.reshape(n * k, 4).unbind(-1)
    vx = torch.minimum((x + ang.cos() * g.obstacle_speed).clamp(min=0.0), field[0] - w) - x
    vy = torch.minimum((y + ang.sin() * g.obstacle_speed).clamp(min=0.0), field[1] - h) - y
    # cancel moves whose swept area covers the robot or the target: in the obstacle's frame the
    # point moves by -v, so this is the same swept test the robot's own step gets
    r = g.robot_radius + 1e-3
    grown = (x - r, y - r, w + 2 * r, h + 2 * r)
    px, py, tx, ty = (c.repeat_interleave(k) for c in (*p0.unbind(-1), *target.unbind(-1)))  # [N * K]
    blocked = entry_time_xy(px, py, -vx, -vy, *grown).isfinite()
    blocked |= entry_time_xy(tx, ty, -vx, -vy, *grown).isfinite()
    vx, vy = torch.where(blocked, 0.0, vx), torch.where(blocked, 0.0, vy)
    dx, dy = (c.repeat_interleave(k) for c in d.unbind(-1))
    t_hit = entry_time_xy(px, py, dx - vx, dy - vy, *boxes.reshape(n * k, 4).unbind(-1)).reshape(n, k).amin(-1)
    xywh = torch.stack([x + vx, y + vy, w, h], -1).reshape(n, k, 4)
    return t_hit, xywh, inflate(xywh, g.robot_radius)


def check_action(action: torch.Tensor, n: int, num_headings: int | None) -> None:
    """Validate actions before :func:`displacement` (outside any compiled code; one host sync).

    Args:
        action: ``[N, 2]`` float (continuous, ``num_headings`` None) or ``[N]`` heading indices.

    Raises:
        ValueError: NaN or inf actions, or a heading index outside ``[0, num_headings)``.
    """
    if num_headings is None or action.is_floating_point():
        if not bool(torch.isfinite(action).all()):
            raise ValueError("action contains NaN or inf")
    if num_headings is not None:
        a = action.reshape(n).long()
        lo, hi = torch.aminmax(a)
        if lo < 0 or hi >= num_headings:
            raise ValueError(f"action must be a heading index in [0, {num_headings}), got {a.tolist()}")


def displacement(action: torch.Tensor, n: int, step_length: float, headings: torch.Tensor | None) -> torch.Tensor:
    """The robots' wanted displacements ``[N, 2]`` (rule 2 of the module docstring); no validation
    (:func:`check_action` does it).

    Args:
        action: ``[N, 2]`` float in ``[-1, 1]`` (continuous, ``headings`` None) or ``[N]`` heading indices.
        n: the number of robots ``N``; headings: ``[H, 2]`` unit vectors of the discrete actions.
    """
    if headings is None:
        d = action.to(torch.float32).reshape(n, 2) * step_length
        norm = d.norm(dim=-1, keepdim=True)
        return d * (step_length / norm.clamp(min=step_length))
    return headings[action.reshape(n).long()] * step_length


def physics_step(
    p0: torch.Tensor,
    disp: torch.Tensor,
    xywh: torch.Tensor,
    target: torch.Tensor,
    theta: torch.Tensor | None,
    rays: RayTable,
    field: torch.Tensor,
    g: _Geometry,
) -> tuple[torch.Tensor, ...]:
    """One step of motion, swept collision, goal test and lidar for ``N`` robots (pure tensor math).

    Args:
        p0: ``[N, 2]`` positions; disp: ``[N, 2]`` wanted displacements (norm <= step_length);
        xywh: ``[N, K, 4]`` obstacles; target: ``[N, 2]``; theta: ``[N, K]`` uniform [0, 1) draws for the
        obstacles' move directions (None: static); rays: the lidar's ``R`` rays; field: ``[2]`` (width, height).

    Returns:
        new_pos ``[N, 2]``, new_xywh ``[N, K, 4]``, step_len ``[N]``, success ``[N]``, collision ``[N]``,
        left (tried to leave the field) ``[N]``, dist (to target) ``[N]``, lidar ``[N, R]``.
    """
    p1 = torch.minimum(torch.clamp(p0 + disp, min=0.0), field)
    left = (p1 != p0 + disp).any(-1)
    d = p1 - p0
    K = xywh.shape[-2]
    boxes = inflate(xywh, g.robot_radius)
    if theta is not None and K:
        t_hit, xywh, boxes = _move_obstacles(p0, d, xywh, boxes, target, theta, field, g)
    elif K:
        t_hit = entry_time(p0.unsqueeze(1), d.unsqueeze(1), boxes).amin(-1)
    else:
        t_hit = torch.full(p0.shape[:-1], float("inf"), dtype=p0.dtype, device=p0.device)
    t_goal = segment_goal_time(p0, d, target, g.goal_radius)
    success = t_goal.isfinite() & (t_goal <= t_hit)
    collision = t_hit.isfinite() & ~success
    t = torch.where(success, t_goal, torch.where(collision, torch.zeros_like(t_hit), torch.ones_like(t_hit)))
    new_pos = p0 + d * t.unsqueeze(-1)
    step_len = (new_pos - p0).norm(dim=-1)
    dist = (target - new_pos).norm(dim=-1)
    if rays.inv.shape[0]:
        lidar = ray_cast_table(new_pos, rays, boxes, g.lidar_range)
    else:
        lidar = new_pos.new_zeros(new_pos.shape[0], 0)
    return new_pos, xywh, step_len, success, collision, left, dist, lidar


def observation(
    pos: torch.Tensor,
    target: torch.Tensor,
    lidar: torch.Tensor,
    prev_lidar: torch.Tensor,
    field: torch.Tensor,
    g: _Geometry,
) -> torch.Tensor:
    """The policy's observation ``[N, 5 + 2R]`` (layout in :class:`~rsac_rl.envs.field_env.FieldEnv`).

    Args:
        pos, target: ``[N, 2]``; lidar, prev_lidar: ``[N, R]`` ranges now and before the step;
        field: ``[2]`` (width, height).
    """
    rel = (target - pos) / max(g.width, g.height)
    parts = [
        pos / field * 2 - 1,
        rel,
        rel.norm(dim=-1, keepdim=True),
        lidar / g.lidar_range,
        ((lidar - prev_lidar) / (2 * g.step_length)).clamp(-1, 1),
    ]
    return torch.cat(parts, dim=-1)


def _clean_unit(angles: torch.Tensor) -> torch.Tensor:
    """``[cos, sin]`` of ``angles`` (float64 in), with round-off below 1e-12 set to exactly 0, as float32."""
    u = torch.stack([angles.cos(), angles.sin()], -1)
    u = torch.where(u.abs() < 1e-12, torch.zeros_like(u), u)
    return u.to(torch.float32)
