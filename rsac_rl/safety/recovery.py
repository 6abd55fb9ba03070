"""Stuck recovery: a robot that makes no progress towards its target for a while acts on sampled actions
(or on a fallback planner's) for a few steps, then goes back to its policy's deterministic action.

A deterministic lidar-only policy in a static field can fall into a limit cycle in front of a wall or in a
pocket (``stuck_rate`` in eval.json); nothing in a static field breaks it. Sampling from the policy's own
action distribution there (the SAC actor's tanh-Gaussian, or the heading distribution) perturbs the cycle,
while every other step keeps the deterministic action, so paths that never get stuck are unchanged. Wear
it inside the shield (``SafetyShield(StuckRecovery(actor))``) so the sampled actions are checked too.

Only policies that sample (the SAC family's actors) change their action under ``ExplorationType.RANDOM``; a
greedy Q-value actor or the expert acts the same, so recovery by sampling does nothing for them (its counters
still count).

With a ``fallback`` policy (``eval.recovery_by=expert``: the exact planner, which needs the field's map, as the
shield does) the stuck robot acts on the fallback's action instead, the "simplex" pattern of runtime
assurance: a verified controller takes over while a monitor (here: no progress) says the learned one failed.

Shape contract: reads ``position`` ``[N, 2]``, ``target`` ``[N, 2]`` and, when present, ``steps`` ``[N, 1]``
(0 marks a new episode), ``success`` / ``collision`` ``[N, 1]`` (robots whose episode ended are left alone);
writes the wrapped policy's ``action`` (rows in recovery re-drawn) and
``recovering`` ``[N, 1]`` bool.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from rsac_rl.safety.shield import in_episode

__all__ = ["StuckRecovery"]


class StuckRecovery(TensorDictModuleBase):
    """Wraps ``policy``: a robot whose distance to the target fell by less than ``min_progress`` over the last
    ``window`` decisions acts on sampled actions (or, with ``fallback``, on ``fallback``'s actions; it is bound
    to the same env) for ``escape_steps`` decisions. :meth:`bind_env` resets the per-robot history and the
    counters (``recoveries``: escapes started, ``recovery_steps``)."""

    def __init__(
        self,
        policy: Any,
        window: int = 40,
        min_progress: float = 5.0,
        escape_steps: int = 20,
        fallback: Any | None = None,
    ) -> None:
        super().__init__()
        if window < 2 or escape_steps < 1 or min_progress <= 0:
            raise ValueError(f"need window >= 2, escape_steps >= 1, min_progress > 0; got {window}, "
                             f"{escape_steps}, {min_progress}")  # fmt: skip
        self.policy = policy
        self.fallback = fallback
        self.window, self.min_progress, self.escape_steps = int(window), float(min_progress), int(escape_steps)
        self.in_keys = [*getattr(policy, "in_keys", ["observation"]), "position", "target"]
        self.out_keys = [*getattr(policy, "out_keys", ["action"]), "recovering"]
        self._hist: torch.Tensor | None = None
        self.max_steps: int | None = None

    def bind_env(self, env: Any) -> None:
        """Forget every robot's history (a new batch of episodes); reset the counters."""
        self._hist = None
        self.max_steps = getattr(env, "max_steps", None)
        self.recoveries = self.recovery_steps = 0
        for module in (self.policy, self.fallback):
            if hasattr(module, "bind_env"):
                module.bind_env(env)

    def summary(self) -> dict[str, int]:
        """What the recovery did since :meth:`bind_env` (merged into ``eval.json``'s rows)."""
        out = {"recoveries": self.recoveries, "recovery_steps": self.recovery_steps}
        return out | (self.policy.summary() if hasattr(self.policy, "summary") else {})

    def _stuck(self, tensordict: TensorDictBase) -> torch.Tensor:
        """Update the distance history ``[N, window]`` and the escape counters; ``[N]`` rows in recovery."""
        dist = (tensordict.get("position") - tensordict.get("target")).norm(dim=-1)
        n = dist.shape[0]
        if self._hist is None or self._hist.shape[0] != n:
            self._hist = torch.full((n, self.window), float("nan"), device=dist.device)
            self._left = torch.zeros(n, dtype=torch.long, device=dist.device)
        if "steps" in tensordict.keys():  # a new episode: forget that robot's history
            new = tensordict.get("steps").reshape(-1) == 0
            self._hist[new] = float("nan")
            self._left[new] = 0
        self._hist = torch.cat([self._hist[:, 1:], dist[:, None]], 1)
        oldest = self._hist[:, 0]
        live = in_episode(tensordict, self.max_steps)  # the evaluator keeps stepping robots whose episode ended
        start = live & ~torch.isnan(oldest) & (oldest - dist < self.min_progress) & (self._left == 0)
        self._left[start] = self.escape_steps
        self._hist[start] = float("nan")  # judge the escape on fresh progress
        self.recoveries += int(start.sum())
        self._left[~live] = 0
        active = self._left > 0
        self._left[active] -= 1
        self.recovery_steps += int(active.sum())
        return active

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict = self.policy(tensordict)
        active = self._stuck(tensordict)
        if active.any():
            idx = active.nonzero().squeeze(-1)
            sub = tensordict[idx].clone()
            if self.fallback is not None:
                sub = self.fallback(sub)
            else:
                with set_exploration_type(ExplorationType.RANDOM):
                    sub = self.policy(sub)
            action = tensordict.get("action").clone()
            action[idx] = sub.get("action")
            tensordict.set("action", action)
        tensordict.set("recovering", active.unsqueeze(-1))
        return tensordict
