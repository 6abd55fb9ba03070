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
from typing import Any

import torch

from rsac_rl.envs.geometry import (
    RayTable,
    box_planes,
    entry_time_xy,
    entry_xy,
    inflate,
    ray_cast_table,
    segment_goal_time,
)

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
    # on flat, contiguous planes [N * K]: the same arithmetic per element as on [N, K, 2] tensors, in fewer
    # ops (on the CPU an op on a strided or broadcast [N, K] operand costs ~5x one on a contiguous plane, and
    # a compiled kernel vectorises over all N * K pairs instead of K = 8 at a time)
    n, k = theta.shape
    ang = theta.reshape(-1) * (2 * math.pi)
    x, y, w, h = box_planes(xywh)
    vx = torch.minimum((x + ang.cos() * g.obstacle_speed).clamp(min=0.0), field[0] - w) - x
    vy = torch.minimum((y + ang.sin() * g.obstacle_speed).clamp(min=0.0), field[1] - h) - y
    points = (c.repeat_interleave(k) for c in (*p0.unbind(-1), *target.unbind(-1), *d.unbind(-1)))
    planes = (*points, vx, vy, x, y, w, h, *(box_planes(boxes) if boxes is not xywh else (x, y, w, h)))
    if torch.compiler.is_compiling() or p0.device.type != "cpu":  # all pairs (one fused loop; no GPU sync)
        vx, vy, t_pair = _pair_step(*planes, robot_radius=g.robot_radius)
        t_hit = t_pair.reshape(n, k).amin(-1)
    else:  # eager on the CPU: only the pairs close enough to interact; the others move freely and are not hit
        pair = _near_pairs(*planes[:12], robot_radius=g.robot_radius, step_length=g.step_length)
        vx_p, vy_p, t_pair = _pair_step(*(c.index_select(0, pair) for c in planes), robot_radius=g.robot_radius)
        vx, vy = vx.index_put((pair,), vx_p), vy.index_put((pair,), vy_p)
        t_hit = p0.new_full((n,), float("inf")).scatter_reduce_(0, pair // k, t_pair, "amin")
    new = xywh.clone()
    new[..., 0].add_(vx.view(n, k))
    new[..., 1].add_(vy.view(n, k))
    return t_hit, new, inflate(new, g.robot_radius)


def _near_pairs(*planes: torch.Tensor, robot_radius: float, step_length: float) -> torch.Tensor:
    """Indices ``[M]`` of the (robot, obstacle) pairs whose obstacle can block its move or be hit, from the
    planes ``px, py, tx, ty, dx, dy, vx, vy, x, y, w, h``: a pair farther apart (Chebyshev distance, with
    a margin of one unit, far above float round-off) than the obstacle's and the robot's moves reach can
    neither touch (so :func:`_pair_step` gives it the free move and no hit, and skipping it is exact)."""
    px, py, tx, ty, _, _, vx, vy, x, y, w, h = planes
    r = robot_radius + 1.0
    reach = torch.maximum(vx.abs(), vy.abs())
    box = (x - r, y - r, x + w + r, y + h + r)
    near = (_gap(px, py, *box) < reach + step_length) | (_gap(tx, ty, *box) < reach)
    return near.nonzero().squeeze(1)


def _gap(px: torch.Tensor, py: torch.Tensor, *box: torch.Tensor) -> torch.Tensor:
    """Chebyshev distance from points to boxes ``(lo_x, lo_y, hi_x, hi_y)`` (all planes; <= 0 inside)."""
    lo_x, lo_y, hi_x, hi_y = box
    return torch.maximum(torch.maximum(lo_x - px, px - hi_x), torch.maximum(lo_y - py, py - hi_y))


def _pair_step(*planes: torch.Tensor, robot_radius: float) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One element per (robot, obstacle) pair, from the planes ``px, py, tx, ty, dx, dy, vx, vy`` (robot,
    target, robot's and obstacle's moves), ``x, y, w, h`` (the obstacle) and ``bx, by, bw, bh`` (inflated):
    the obstacle's move with those set to zero whose swept area covers the robot or the target (in the
    obstacle's frame the point moves by ``-v``: the swept test the robot's own step gets), and the entry
    time of the robot's segment in the obstacle's frame (``inf``: none). Returns ``(vx, vy, t)``."""
    px, py, tx, ty, dx, dy, vx, vy, x, y, w, h, bx, by, bw, bh = planes
    r = robot_radius + 1e-3
    grown = (x - r, y - r, w + 2 * r, h + 2 * r)
    blocked = entry_xy(px, py, -vx, -vy, *grown)[1] | entry_xy(tx, ty, -vx, -vy, *grown)[1]
    vx, vy = torch.where(blocked, 0.0, vx), torch.where(blocked, 0.0, vy)
    return vx, vy, entry_time_xy(px, py, dx - vx, dy - vy, bx, by, bw, bh)


def _static_hits(p0: torch.Tensor, d: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """First entry time ``[N]`` of the segments ``p0 + t d`` (``[N, 2]``) into any of the boxes
    ``[N, K, 4]`` (``inf``: none), on flat planes as in :func:`_move_obstacles`."""
    n, k = boxes.shape[:2]
    px, py, dx, dy = (c.repeat_interleave(k) for c in (*p0.unbind(-1), *d.unbind(-1)))
    return entry_time_xy(px, py, dx, dy, *box_planes(boxes)).reshape(n, k).amin(-1)


def check_num_envs(num_envs: Any) -> None:
    """Raise ValueError unless ``num_envs`` is an integer >= 1 (not a bool)."""
    if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
        raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")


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
        t_hit = _static_hits(p0, d, boxes)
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
