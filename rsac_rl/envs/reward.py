"""The reward of one step (the paper's §3.3) and its magnitudes ``env.reward.*``.

``progress * (d_prev - d) / step_length`` plus ``closer`` when the robot got closer to the target than at
the previous step, otherwise ``farther``, plus ``step`` every step; ``collision`` replaces it on a
collision; ``goal`` (reaching the goal disk) and ``out_of_field`` (trying to leave the field) are added.
The flags come from :func:`rsac_rl.envs.physics.physics_step`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields

import torch

__all__ = ["RewardConfig", "step_reward"]


@dataclass(frozen=True)
class RewardConfig:
    """Reward magnitudes (``env.reward.*``); :func:`step_reward` combines them (module docstring)."""

    progress: float = 1.0
    closer: float = 0.0
    farther: float = -0.1
    step: float = 0.0
    collision: float = -10.0
    out_of_field: float = -1.0
    goal: float = 10.0

    @classmethod
    def from_any(cls, value: RewardConfig | Mapping[str, float] | None) -> RewardConfig:
        """``value`` as a :class:`RewardConfig` (None: the defaults); unknown keys or non-finite values raise."""
        if value is None:
            return cls()
        if isinstance(value, RewardConfig):
            return value
        known = {f.name for f in fields(cls)}
        unknown = set(value) - known
        if unknown:
            raise ValueError(f"env.reward: unknown key(s) {sorted(unknown)}; allowed: {sorted(known)}")
        out = cls(**{k: float(v) for k, v in value.items()})
        for k, v in asdict(out).items():
            if not math.isfinite(v):
                raise ValueError(f"env.reward.{k} must be finite, got {v}")
        return out


def step_reward(
    rc: RewardConfig,
    d_prev: torch.Tensor,
    dist: torch.Tensor,
    success: torch.Tensor,
    collision: torch.Tensor,
    left: torch.Tensor,
    step_length: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The reward of one step (see the module docstring).

    Args:
        rc: reward magnitudes; d_prev, dist: ``[N]`` distances to the target before and after the step;
        success, collision, left: ``[N]`` bool flags from :func:`~rsac_rl.envs.physics.physics_step`.

    Returns:
        reward ``[N]`` and out_now ``[N]`` bool (left the field this step without ending the episode).
    """
    closer = dist < d_prev
    reward = rc.progress * (d_prev - dist) / step_length + rc.step
    reward = reward + torch.where(closer, rc.closer, rc.farther)
    out_now = left & ~success & ~collision
    reward = reward + torch.where(out_now, rc.out_of_field, 0.0) + torch.where(success, rc.goal, 0.0)
    reward = torch.where(collision, torch.full_like(reward, rc.collision), reward)
    return reward, out_now
