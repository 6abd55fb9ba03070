"""Path metrics of evaluated episodes: the exact optimum, the optimality ratio and SPL.

``optimal_path_length`` is the exact shortest path from the episode's start to within ``goal_radius`` of
its target among the obstacles as they were at the start (the same finish line the robot has);
``optimality_ratio`` is the mean over successful episodes of path length / optimal length (never below 1 in
static fields); ``spl`` is Success weighted by Path Length (Anderson et al. 2018: mean of
``S * l / max(p, l)`` over reachable episodes).
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase

from rsac_rl.envs import FieldEnv
from rsac_rl.planning.visgraph import plan_batch

__all__ = ["STUCK_PROGRESS", "STUCK_WINDOW", "no_progress", "optimal_lengths", "stuck", "summarize"]

#: A time-out is *stuck* when the robot got less than ``STUCK_PROGRESS`` units closer to its target over
#: its last ``STUCK_WINDOW`` steps (pressed against a wall or an obstacle, or circling): the failure mode
#: issue 14 asks to reduce, told apart from a robot that was still making its way when time ran out.
STUCK_WINDOW = 100
STUCK_PROGRESS = 5.0


def optimal_lengths(res: TensorDictBase, env: FieldEnv) -> torch.Tensor:
    """Exact shortest path length ``[N]`` from each episode's start to its goal disk (inf: no path).

    ``res``: episode results ``[N]`` (``start``, ``target`` ``[N, 2]``, ``obstacles_start`` ``[N, K, 4]``);
    ``env`` supplies ``width``, ``height``, ``robot_radius`` and ``goal_radius``.
    """
    plan = plan_batch(
        res["start"].double(),
        res["target"].double(),
        res["obstacles_start"].double(),
        env.width,
        env.height,
        radius=env.robot_radius,
        goal_radius=env.goal_radius,
    )
    return plan.length.float()


def no_progress(before: torch.Tensor, now: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``[N]`` bool: robots that got less than :data:`STUCK_PROGRESS` closer to ``target`` from positions
    ``before`` to ``now`` (all ``[N, 2]``)."""
    return (before - target).norm(dim=-1) - (now - target).norm(dim=-1) < STUCK_PROGRESS


def stuck(res: TensorDictBase) -> torch.Tensor:
    """``[N]`` bool: timed-out episodes whose robot made no progress (see :data:`STUCK_WINDOW`)."""
    pos, tgt = res["positions"], res["target"]
    k = min(STUCK_WINDOW, pos.shape[1] - 1)
    return res["timeout"] & no_progress(pos[:, -1 - k], pos[:, -1], tgt)


def summarize(res: TensorDictBase, optimal: torch.Tensor) -> dict[str, Any]:
    """The metric row of one target (``eval.json`` → ``targets`` → key) from episode results ``[N]`` and
    their optimal lengths ``[N]`` (:func:`optimal_lengths`)."""
    n = res.batch_size[0]
    s = res["success"]
    reachable = torch.isfinite(optimal)
    p, l = res["path_length"], optimal
    ratio = torch.where(s & reachable, p / l.clamp(min=1e-9), torch.full_like(p, float("nan")))
    spl_terms = torch.where(s & reachable, l / torch.maximum(p, l).clamp(min=1e-9), torch.zeros_like(p))

    def mean(x: torch.Tensor) -> float | None:
        x = x[~torch.isnan(x)]
        return None if x.numel() == 0 else round(float(x.mean()), 4)

    nan = torch.tensor(float("nan"))
    return {
        "episodes": n,
        "success_rate": round(float(s.float().mean()), 4),
        "collision_rate": round(float(res["collision"].float().mean()), 4),
        "out_of_field_rate": round(float(res["out_of_field"].float().mean()), 4),
        "timeout_rate": round(float(res["timeout"].float().mean()), 4),
        "stuck_rate": round(float(stuck(res).float().mean()), 4),
        "mean_steps": mean(torch.where(s, res["steps"].float(), nan)),
        "mean_path_length": mean(torch.where(s, p, nan)),
        "optimal_path_length": mean(torch.where(reachable, l, nan)),
        "optimality_ratio": mean(ratio),
        "spl": round(float(spl_terms[reachable].mean()), 4) if reachable.any() else None,
        "unreachable": int((~reachable).sum()),
        "mean_reward_sum": round(float(res["reward_sum"].mean()), 4),
    }
