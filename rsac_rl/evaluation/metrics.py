"""Path metrics of evaluated episodes: the exact optimum, the optimality ratio and SPL.

``optimal_path_length`` is the exact shortest path from the episode's start to within ``goal_radius`` of
its target (the *goal disk*, the same finish line the robot has; the path to the target point is typically
``goal_radius`` longer, e.g. 712.92 against 707.92 for (500, 500)) among the obstacles as they were at the
start, averaged over every episode with a path; ``optimal_path_length_success`` averages it over the
successful episodes, the ones ``mean_path_length`` and ``optimality_ratio`` average over.
``optimality_ratio`` is the mean over successful episodes of path length / optimal length (never below 1 in
static fields); ``spl`` is Success weighted by Path Length (Anderson et al. 2018: mean of
``S * l / max(p, l)`` over reachable episodes). Every key of a row is defined in :data:`METRIC_DEFINITIONS`
(``eval.json``'s ``definitions``).
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase

from rsac_rl.envs import FieldEnv
from rsac_rl.planning.visgraph import plan_batch

__all__ = [
    "METRIC_DEFINITIONS",
    "STUCK_PROGRESS",
    "STUCK_WINDOW",
    "no_progress",
    "optimal_lengths",
    "polygon_optimal_lengths",
    "stuck",
    "summarize",
]

#: A time-out is *stuck* when the robot got less than ``STUCK_PROGRESS`` units closer to its target over
#: its last ``STUCK_WINDOW`` steps (pressed against a wall or an obstacle, or circling): the failure mode
#: issue 14 asks to reduce, told apart from a robot that was still making its way when time ran out.
STUCK_WINDOW = 100
STUCK_PROGRESS = 5.0

#: What each key of a metric row (``eval.json`` -> ``targets`` -> key) means; ``eval.json`` carries it as
#: ``definitions``. An episode ends in exactly one of success, collision and time-out.
METRIC_DEFINITIONS: dict[str, str] = {
    "episodes": "evaluated episodes (each robot's first episode)",
    "success_rate": "share of episodes that ended in the goal disk (within goal_radius of the target)",
    "collision_rate": "share of episodes that ended in a collision with an obstacle",
    "timeout_rate": "share of episodes that ended at the step limit (neither success nor collision); "
    "success_rate + collision_rate + timeout_rate = 1",
    "stuck_rate": f"share of episodes that timed out with less than {STUCK_PROGRESS:g} units of progress "
    f"towards the target over their last {STUCK_WINDOW} steps (part of timeout_rate)",
    "touched_boundary_rate": "share of episodes in which the robot tried to leave the field at least once; "
    "not an ending: the robot is held at the boundary and the episode goes on, so it stands beside any outcome",
    "out_of_field_rate": "the same number as touched_boundary_rate (its older name)",
    "mean_steps": "mean steps of the successful episodes (null: none succeeded)",
    "mean_path_length": "mean path length of the successful episodes (null: none succeeded)",
    "optimal_path_length": "mean exact shortest path from the start to the goal disk (within goal_radius of "
    "the target, where an episode succeeds; not to the target point, about goal_radius further) among the "
    "obstacles at the start, over every episode with a path",
    "optimal_path_length_success": "optimal_path_length averaged over the successful episodes with a path, "
    "the episodes mean_path_length and optimality_ratio average over (null: none succeeded)",
    "optimality_ratio": "mean over the successful episodes with a path of path length / optimal path length "
    "(to the goal disk; >= 1 in static fields)",
    "spl": "Success weighted by Path Length (Anderson et al. 2018): mean over the episodes with a path of "
    "S * l / max(p, l), l the optimal path length to the goal disk, p the path length",
    "unreachable": "episodes whose start has no path to the goal disk (left out of the optimum, ratio and spl)",
    "mean_reward_sum": "mean undiscounted return of the episodes",
    "target": "the target [x, y], or 'random' (random start and target per episode)",
}


def optimal_lengths(res: TensorDictBase, env: FieldEnv) -> torch.Tensor:
    """Exact shortest path length ``[N]`` from each episode's start to its goal disk (inf: no path).

    ``res``: episode results ``[N]`` (``start``, ``target`` ``[N, 2]``, ``obstacles_start`` ``[N, K, 4]``);
    ``env`` supplies ``width``, ``height``, ``robot_radius`` and ``goal_radius``. On a polygon field the
    optimum is :func:`rsac_rl.planning.polygon_planner.shortest_path`'s (:func:`polygon_optimal_lengths`).
    """
    from rsac_rl.safety.polygon_moves import poly_parts

    parts = poly_parts(env)
    if parts is not None:
        return polygon_optimal_lengths(res, parts, env.robot_radius, env.goal_radius)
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


def polygon_optimal_lengths(res: TensorDictBase, parts: Any, robot_radius: float, goal_radius: float) -> torch.Tensor:
    """The exact optimum ``[N]`` on a polygon field: the shortest path of a disk robot (no clearance) from
    each ``start`` ``[N, 2]`` to the goal disk of its ``target`` ``[N, 2]``, among the obstacles where
    ``obstacles_start`` ``[N, K, 4]`` (bounding boxes) puts them; one plan per distinct episode."""
    import numpy as np

    from rsac_rl.planning.field_variants import translated_field
    from rsac_rl.planning.polygon_planner import shortest_path
    from rsac_rl.safety.polygon_moves import obstacle_offsets

    s, t = res["start"].double().cpu().numpy(), res["target"].double().cpu().numpy()
    off = obstacle_offsets(res["obstacles_start"].double(), parts.tables).cpu().numpy()
    seen: dict[bytes, float] = {}
    out = np.empty(len(s))
    for i in range(len(s)):
        key = s[i].tobytes() + t[i].tobytes() + off[i].tobytes()
        if key not in seen:
            field = translated_field(parts.field, off[i])
            seen[key] = shortest_path(field, s[i], t[i], radius=robot_radius, goal_radius=goal_radius).length
        out[i] = seen[key]
    return torch.as_tensor(out, dtype=torch.float32)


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
    their optimal lengths to the goal disk ``[N]`` (:func:`optimal_lengths`); the keys are defined in
    :data:`METRIC_DEFINITIONS`. The endings (success, collision, time-out) come first, then what is not an
    ending (touching the boundary), then the path metrics."""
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
    boundary = round(float(res["out_of_field"].float().mean()), 4)
    return {
        "episodes": n,
        "success_rate": round(float(s.float().mean()), 4),
        "collision_rate": round(float(res["collision"].float().mean()), 4),
        "timeout_rate": round(float(res["timeout"].float().mean()), 4),
        "stuck_rate": round(float(stuck(res).float().mean()), 4),
        "touched_boundary_rate": boundary,
        "out_of_field_rate": boundary,
        "mean_steps": mean(torch.where(s, res["steps"].float(), nan)),
        "mean_path_length": mean(torch.where(s, p, nan)),
        "optimal_path_length": mean(torch.where(reachable, l, nan)),
        "optimal_path_length_success": mean(torch.where(s & reachable, l, nan)),
        "optimality_ratio": mean(ratio),
        "spl": round(float(spl_terms[reachable].mean()), 4) if reachable.any() else None,
        "unreachable": int((~reachable).sum()),
        "mean_reward_sum": round(float(res["reward_sum"].mean()), 4),
    }
