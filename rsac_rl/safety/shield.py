"""A safety shield any policy can wear: before a step, the proposed move is tested with the env's swept
collision geometry against every obstacle grown by how far it can move in that step; an unsafe move is
replaced by the safe candidate closest to it (action replacement, Krasowski et al. 2023).

Why it is safe: an obstacle moves at most ``obstacle_speed`` per step (any direction), so in its frame the
robot's segment ``p + t (d - v)`` enters the box ``B`` only if ``p + t d`` enters ``B`` grown by
``obstacle_speed`` on every side — the test here, also grown by ``robot_radius``. Candidates are a fan of
``headings`` directions at ``fractions`` of the step length and, for continuous actions, staying put, which
is always safe (obstacles never move onto a robot). Discrete actions have no "stay": when no heading is
safe the proposal is kept (counted in ``unresolved``).

Shape contract: the wrapped policy reads the env's TensorDict ``[N]`` and writes ``action`` (``[N, 2]`` in
``[-1, 1]`` or ``[N]`` heading indices); the shield also reads ``position`` ``[N, 2]`` and ``obstacles``
``[N, K, 4]``, rewrites ``action`` and writes ``shield_intervention`` ``[N, 1]`` bool.
"""

from __future__ import annotations

import math
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from rsac_rl.envs.geometry import entry_time, inflate
from rsac_rl.envs.physics import displacement

__all__ = ["SafetyShield"]


class SafetyShield(TensorDictModuleBase):
    """Wraps ``policy``; :meth:`bind_env` (called by the evaluator per env) sets the env's step length, robot
    radius, obstacle speed and action mode and resets the counters (``decisions``, ``interventions``,
    ``unresolved``, over robots still in their first episode)."""

    def __init__(self, policy: Any, headings: int = 32, fractions: tuple[float, ...] = (1.0, 0.6, 0.3)) -> None:
        super().__init__()
        self.policy = policy
        self.in_keys = [*getattr(policy, "in_keys", ["observation"]), "position", "obstacles"]
        self.out_keys = ["action", "shield_intervention"]
        ang = torch.arange(headings, dtype=torch.float64) * (2 * math.pi / headings)
        fan = torch.stack([ang.cos(), ang.sin()], -1).float()
        self._fan = torch.cat([fan * f for f in fractions])  # [C, 2] in units of the step length
        self.env: Any = None

    def bind_env(self, env: Any) -> None:
        """Take the env's geometry and action mode; reset the counters."""
        self.env = env
        self.grow = env.robot_radius + (env.obstacle_speed if env.dynamic else 0.0) + 1e-3
        self.discrete = env.action_mode == "discrete"
        self.headings = env.heading_vectors() if self.discrete else None
        self.decisions = self.interventions = self.unresolved = 0
        if hasattr(self.policy, "bind_env"):
            self.policy.bind_env(env)

    def summary(self) -> dict[str, int]:
        """What the shield did since :meth:`bind_env` (for ``eval.json``)."""
        return {"shield_decisions": self.decisions, "shield_interventions": self.interventions,
                "shield_unresolved": self.unresolved}  # fmt: skip

    def _moves(self, action: torch.Tensor) -> torch.Tensor:
        """The displacements ``[N, 2]`` the env would apply (continuous: scaled and clipped; discrete: headings)."""
        return displacement(action, action.shape[0], self.env.step_length, self.headings)

    def _unsafe(self, pos: torch.Tensor, moves: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
        """``[N, M]`` whether each of ``M`` moves ``[N, M, 2]`` from ``pos`` ``[N, 2]`` can hit a grown box."""
        t = entry_time(pos[:, None, None, :], moves[:, :, None, :], boxes[:, None, :, :])  # [N, M, K]
        return torch.isfinite(t).any(-1)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict = self.policy(tensordict)
        action, pos = tensordict.get("action"), tensordict.get("position")
        boxes = inflate(tensordict.get("obstacles"), self.grow)
        proposed = self._moves(action)
        unsafe = self._unsafe(pos, proposed[:, None], boxes)[:, 0]
        if unsafe.any():
            action = self._replace(action.clone(), proposed, pos, boxes, unsafe)
            tensordict.set("action", action)
        tensordict.set("shield_intervention", unsafe.unsqueeze(-1))
        self._count(tensordict, unsafe)
        return tensordict

    def _replace(
        self, action: torch.Tensor, proposed: torch.Tensor, pos: torch.Tensor, boxes: torch.Tensor, rows: torch.Tensor
    ) -> torch.Tensor:
        """The unsafe rows' actions replaced by the safe candidate closest to the proposal."""
        idx = rows.nonzero().squeeze(-1)
        s = self.env.step_length
        cand = (self.headings if self.discrete else self._fan) * s  # [C, 2]
        cand = cand.expand(len(idx), -1, -1)
        bad = self._unsafe(pos[idx], cand, boxes[idx])  # [n, C]
        dist = (cand - proposed[idx, None]).norm(dim=-1).masked_fill(bad, float("inf"))
        best = dist.argmin(-1)
        ok = torch.isfinite(dist.gather(-1, best[:, None])).squeeze(-1)
        if self.discrete:
            action[idx[ok]] = best[ok].to(action.dtype)
            self.unresolved += int((~ok).sum())
        else:  # no safe fan move: stay put (always safe)
            chosen = torch.where(ok[:, None], cand[torch.arange(len(idx)), best], torch.zeros(len(idx), 2))
            action[idx] = (chosen / s).to(action.dtype)
        return action

    def _count(self, tensordict: TensorDictBase, unsafe: torch.Tensor) -> None:
        """Count decisions and interventions of robots still in their episode (no success or collision
        yet, fewer than ``max_steps`` steps): the evaluator keeps stepping robots whose episode ended."""
        active = torch.ones_like(unsafe)
        for flag in ("success", "collision"):
            if flag in tensordict.keys():
                active &= ~tensordict.get(flag).reshape(-1)
        if "steps" in tensordict.keys():
            active &= tensordict.get("steps").reshape(-1) < self.env.max_steps
        self.decisions += int(active.sum())
        self.interventions += int((unsafe & active).sum())
