"""The quick evaluation behind ``best.pt``: a few deterministic episodes at the training target."""

from __future__ import annotations

import math
from typing import Any

import torch

from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.metrics import STUCK_WINDOW
from rsac_rl.evaluation.rollout import rollout

__all__ = ["quick_eval"]


def quick_eval(actor: Any, env_kw: dict[str, Any], target: Any, seed: int) -> dict[str, float]:
    """One deterministic episode at the training target (random targets: 16 episodes in one batch) of
    ``actor`` (a TorchRL actor, or any callable that writes ``action``, e.g. ``GreedyNet(...).act``).

    The rollout stops once every robot still running is stuck (:data:`STUCK_WINDOW` steps without progress,
    scored as a time-out), so one stuck robot costs ~100 steps instead of the whole ``max_steps``.

    Returns ``{"success": share of episodes that arrived, "path_length": their mean path (inf if none)}``.
    """
    n = 16 if isinstance(target, str) else 1
    env = FieldEnv(**{**env_kw, "num_envs": n, "seed": seed + 99})
    res = rollout(env, actor, deterministic=True, stop_stuck=STUCK_WINDOW)
    s = res["success"].float().mean()
    pl = res["path_length"][res["success"]].mean() if res["success"].any() else torch.tensor(math.inf)
    return {"success": float(s), "path_length": float(pl)}
