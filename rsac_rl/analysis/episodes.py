"""Episodes of a policy: outcomes, filters, per-episode tables, observation slices and exact optima.

Functions here take *episode results* (TensorDict ``[N]``, :func:`rsac_rl.evaluation.rollout.rollout`'s
format, also a dict of tensors as in ``rollouts.pt``) or a *recording* (TensorDict ``[N, T]``,
:func:`rsac_rl.evaluation.rollout.record_episodes`), which :func:`as_episodes` turns into episode results.
:data:`OUTCOMES`, :data:`OUTCOME_COLORS` and :func:`outcome_of` (one episode's outcome) live in
:mod:`rsac_rl.evaluation.outcomes`, where the evaluator's path figures read them, and are re-exported here.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase

from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.metrics import optimal_lengths
from rsac_rl.evaluation.outcomes import OUTCOME_COLORS, OUTCOMES, outcome_of
from rsac_rl.evaluation.rollout import to_rollout, trajectory
from rsac_rl.planning.visgraph import shortest_path

__all__ = [
    "EXTRA_FILTERS",
    "OUTCOMES",
    "OUTCOME_COLORS",
    "action_headings",
    "as_episodes",
    "episode_table",
    "filter_episodes",
    "lidar_of",
    "observation_parts",
    "optimal_path",
    "outcome_counts",
    "outcome_legend",
    "outcome_line",
    "outcome_of",
    "outcomes",
    "target_distance",
]

#: Filters :func:`filter_episodes` accepts besides :data:`OUTCOMES`.
EXTRA_FILTERS: tuple[str, ...] = ("failure", "out_of_field")
#: How a caption names each outcome.
OUTCOME_WORDS: dict[str, str] = {"success": "reached the target", "collision": "collided", "timeout": "timed out"}


def outcome_legend() -> str:
    """The path colours of :data:`OUTCOME_COLORS` in words, for captions: ``"blue: reached the target, red:
    collided, orange: timed out"`` (written from the colours, so a caption cannot disagree with them)."""
    return ", ".join(f"{OUTCOME_COLORS[o].removeprefix('tab:')}: {OUTCOME_WORDS[o]}" for o in OUTCOMES)


def as_episodes(res: TensorDictBase | Mapping[str, Any]) -> TensorDictBase:
    """Episode results ``[N]`` from a rollout TensorDict, a dict of tensors, or a recording ``[N, T]``."""
    if isinstance(res, TensorDictBase):
        return to_rollout(res) if res.batch_dims == 2 else res
    n = int(torch.as_tensor(res["steps"]).shape[0])
    return TensorDict({k: torch.as_tensor(v) for k, v in res.items()}, batch_size=[n])


# ------------------------------------------------------------------------------------------ outcomes, tables
def outcomes(res: TensorDictBase | Mapping[str, Any]) -> list[str]:
    """The outcome (one of :data:`OUTCOMES`) of each episode of ``res`` (episode results ``[N]`` or a
    recording ``[N, T]``)."""
    ep = as_episodes(res)
    s, c = ep["success"].reshape(-1), ep["collision"].reshape(-1)
    return ["success" if a else "collision" if b else "timeout" for a, b in zip(s.tolist(), c.tolist(), strict=True)]


def outcome_counts(res: TensorDictBase | Mapping[str, Any]) -> dict[str, int]:
    """``{outcome: episodes}`` over :data:`OUTCOMES` (zeros included)."""
    found = outcomes(res)
    return {o: found.count(o) for o in OUTCOMES}


def outcome_line(res: TensorDictBase | Mapping[str, Any]) -> str:
    """``"6 episodes: success 3, timeout 3"`` (outcomes with no episode left out)."""
    counts = outcome_counts(res)
    n = sum(counts.values())
    parts = ", ".join(f"{k} {v}" for k, v in counts.items() if v)
    return f"{n} episode{'s' if n != 1 else ''}" + (f": {parts}" if parts else "")


def _outcome_mask(ep: TensorDictBase, outcome: str) -> torch.Tensor:
    s, c = ep["success"].reshape(-1), ep["collision"].reshape(-1)
    masks = {
        "success": s,
        "collision": c & ~s,
        "timeout": ~s & ~c,
        "failure": ~s,
        "out_of_field": ep["out_of_field"].reshape(-1),
    }
    if outcome not in masks:
        raise ValueError(f"outcome must be one of {(*OUTCOMES, *EXTRA_FILTERS)}, got {outcome!r}")
    return masks[outcome]


def filter_episodes(res: TensorDictBase | Mapping[str, Any], outcome: str | Sequence[str]) -> TensorDictBase:
    """The episodes of ``res`` with the given outcome(s), in their order, plus ``index`` ``[M]`` (their
    row in ``res``).

    Args:
        res: episode results ``[N]`` (rollout format) or a recording ``[N, T]`` (rows are kept whole).
        outcome: one of :data:`OUTCOMES`, ``"failure"`` (not success) or ``"out_of_field"`` (tried to leave
            the field at least once), or a sequence of them (their union).

    Returns:
        The selected rows ``[M]`` (or ``[M, T]``), a copy; ``index`` counts rows of the unfiltered data even
        when ``res`` was filtered before.
    """
    names = [outcome] if isinstance(outcome, str) else list(outcome)
    if isinstance(res, TensorDictBase):
        data = res
    else:
        data = as_episodes(res)
    ep = as_episodes(data)
    mask = torch.zeros(ep.batch_size[0], dtype=torch.bool)
    for name in names:
        mask |= _outcome_mask(ep, name)
    idx = mask.nonzero().squeeze(-1)
    out = data[idx].clone()
    if "index" in data.keys():  # filtering a filtered result keeps the original rows' numbers
        rows = data.get("index")
        orig = (rows if rows.dim() == 1 else rows[:, 0])[idx]
    else:
        orig = idx
    index = orig if data.batch_dims == 1 else orig[:, None].expand(-1, data.batch_size[1])
    out.set("index", index.clone())
    return out


def episode_table(
    res: TensorDictBase | Mapping[str, Any], env: FieldEnv | None = None, label: str | None = None
) -> list[dict[str, Any]]:
    """One row per episode: ``policy`` (only when ``label`` is given: its value, for tables that stack
    several policies), ``episode`` (row index, or the ``index`` entry of a filtered result),
    ``outcome``, ``steps``, ``path_length``, ``optimal_path_length`` (exact shortest path to the goal disk
    among the start obstacles: ``res["optimal_path_length"]`` as in ``rollouts.pt``, else computed when
    ``env`` is given, else None), ``optimality_ratio`` (successful episodes), ``reward_sum``,
    ``out_of_field``, ``start``, ``target`` (lists of two floats)."""
    ep = as_episodes(res)
    idx = ep["index"].tolist() if "index" in ep.keys() else list(range(ep.batch_size[0]))
    if "optimal_path_length" in ep.keys():
        opt = ep["optimal_path_length"].tolist()
    elif env is not None and idx:
        opt = optimal_lengths(ep, env).tolist()
    else:
        opt = [None] * len(idx)
    rows = []
    for i, (name, o) in enumerate(zip(outcomes(ep), opt, strict=True)):
        length = float(ep["path_length"][i])
        ok = o is not None and math.isfinite(o) and o > 0
        rows.append(
            {
                **({"policy": label} if label is not None else {}),
                "episode": int(idx[i]),
                "outcome": name,
                "steps": int(ep["steps"][i]),
                "path_length": round(length, 2),
                "optimal_path_length": round(float(o), 2) if ok else None,
                "optimality_ratio": round(length / float(o), 3) if ok and name == "success" else None,
                "reward_sum": round(float(ep["reward_sum"][i]), 2),
                "out_of_field": bool(ep["out_of_field"][i]),
                "start": [round(float(v), 1) for v in ep["start"][i]],
                "target": [round(float(v), 1) for v in ep["target"][i]],
            }
        )
    return rows


# ------------------------------------------------------------------------------------ observation slices
def observation_parts(obs: torch.Tensor, lidar_rays: int) -> dict[str, torch.Tensor]:
    """Split observations ``[..., 5 + 2R]`` (``R = lidar_rays``) into FieldEnv's parts, as normalised there.

    Returns ``position`` ``[..., 2]`` (scaled to ``[-1, 1]``), ``target_vector`` ``[..., 2]`` and
    ``distance`` ``[...]`` (divided by the field's longer side), ``lidar`` ``[..., R]`` (divided by
    ``lidar_range``) and ``lidar_delta`` ``[..., R]`` (change since the previous step / ``2 * step_length``).

    Raises:
        ValueError: the last dim is not ``5 + 2 * lidar_rays``.
    """
    R = int(lidar_rays)
    if obs.shape[-1] != 5 + 2 * R:
        raise ValueError(f"observation size {obs.shape[-1]} does not fit lidar_rays={R} (expected {5 + 2 * R})")
    return {
        "position": obs[..., 0:2],
        "target_vector": obs[..., 2:4],
        "distance": obs[..., 4],
        "lidar": obs[..., 5 : 5 + R],
        "lidar_delta": obs[..., 5 + R : 5 + 2 * R],
    }


def lidar_of(obs: torch.Tensor, lidar_rays: int, lidar_range: float | None = None) -> torch.Tensor:
    """The lidar ranges ``[..., R]`` in observations ``[..., 5 + 2R]``: ray ``k`` points at angle
    ``2 pi k / R`` (counter-clockwise from +x). Normalised as in the observation (1 = nothing within range),
    or in field units when ``lidar_range`` is given."""
    lidar = observation_parts(obs, lidar_rays)["lidar"]
    return lidar if lidar_range is None else lidar * float(lidar_range)


def target_distance(rec: TensorDictBase) -> torch.Tensor:
    """Distance to the target ``[N, T + 1]`` in field units, before step 0 and after every step."""
    return (rec.get("target")[:, :1] - trajectory(rec, "position")).norm(dim=-1)


def action_headings(rec: TensorDictBase, num_headings: int | None = None) -> torch.Tensor:
    """Heading (radians, counter-clockwise from +x, in ``(-pi, pi]``) of every recorded action ``[N, T]``:
    ``atan2`` of a continuous action, ``2 pi k / num_headings`` of discrete heading ``k``."""
    a = rec.get("action")
    if a.is_floating_point() and a.shape[-1] == 2 and a.dim() == rec.batch_dims + 1:
        return torch.atan2(a[..., 1], a[..., 0])
    if num_headings is None:
        raise ValueError("discrete actions need num_headings")
    ang = a.long().double() * (2 * math.pi / int(num_headings))
    return torch.atan2(ang.sin(), ang.cos()).float()


def optimal_path(res: TensorDictBase | Mapping[str, Any], index: int, env: Any, clearance: float = 0.0) -> Any:
    """The exact shortest path of episode ``index``: from its start to the goal disk around its target among
    its obstacles at the start. ``env`` supplies ``width``, ``height``, ``robot_radius`` and ``goal_radius``.

    Rectangle worlds: :func:`rsac_rl.planning.visgraph.shortest_path`'s ``PlanResult`` (``length``,
    ``waypoints``, ``ok``); a polygon field (:func:`~rsac_rl.evaluation.field_drawing.env_field`):
    :func:`rsac_rl.planning.polygon_planner.shortest_path`'s ``Plan`` (``length``, ``path`` ``[P, 2]``, ``ok``).
    """
    from rsac_rl.evaluation.field_drawing import env_field, field_at

    ep = as_episodes(res)
    field = env_field(env)
    if field is not None:
        from rsac_rl.planning.polygon_planner import shortest_path as polygon_path

        return polygon_path(
            field_at(field, ep["obstacles_start"][index]),
            ep["start"][index].double().numpy(),
            ep["target"][index].double().numpy(),
            radius=env.robot_radius,
            clearance=clearance,
            goal_radius=env.goal_radius,
        )
    return shortest_path(
        ep["start"][index].tolist(),
        ep["target"][index].tolist(),
        ep["obstacles_start"][index],
        env.width,
        env.height,
        radius=env.robot_radius,
        clearance=clearance,
        goal_radius=env.goal_radius,
    )
