"""A reactive bug-style expert (the Bug family of Lumelsky and Stepanov): an imperfect teacher that only
knows what is one step around it (``expert.kind=bug``).

Every robot heads straight for its target (GO). When that step is blocked (it would come closer than the
follow margin to an obstacle, or leave the field), the robot remembers its distance to the target
(``d_hit``) and its position (the hit point) and follows the obstacle's edge with the obstacle on its right
(it turns left; FOLLOW): each step it sweeps the candidate headings counter-clockwise, starting 90 degrees
right of its last heading (at the hit: from the blocked goal heading), and takes the first free one, so it
hugs the edge at the margin and wraps around convex corners.

Leave rule (no endless loops): back to GO when the straight step is free *and* the robot is strictly closer
to the target than at its hit point, so every hit point is closer than the one before. Two guards: a
robot that comes back to its hit point without having left (it went all around) follows the other way
from there; a robot with no edge on its side for two steps in a row (it was pushed off the edge, e.g.
by DAgger's learner) goes back to GO.

The follow margin is ``clearance`` (at least :data:`MIN_MARGIN`, plus the obstacle speed in dynamic fields);
a robot already closer than that to an obstacle follows at the distance it has. A step that reaches the
goal disk only needs to be clear of the obstacles themselves, so targets near an obstacle stay reachable.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from rsac_rl.envs.geometry import entry_time, inflate, segment_goal_time
from rsac_rl.planning.expert import dart, env_geometry, unit_headings

if TYPE_CHECKING:
    from rsac_rl.envs.field_env import FieldEnv

__all__ = ["MIN_MARGIN", "BugExpert"]

#: The smallest follow margin: float32 round-off at field scale (~6e-5 at 600) must never touch an obstacle.
MIN_MARGIN = 0.05
#: A robot follows at its current distance less this when it is already closer than the margin.
_SLACK = 1e-2


class BugExpert(TensorDictModuleBase):
    """Bug-style reactive expert for :class:`~rsac_rl.envs.FieldEnv` (see the module docstring).

    Args:
        width, height, step_length, goal_radius, robot_radius: the env's geometry.
        action: ``"continuous"`` (GO: the exact goal direction, the last step shortened to the target;
            FOLLOW: full steps along ``directions`` headings) or ``"discrete"`` (the env's ``num_headings``).
        clearance: the follow margin (distance kept from obstacle edges).
        noise: DART noise on the executed action (as :class:`~rsac_rl.planning.expert.ExpertPolicy`).
        seed: seed of the noise generator (the expert is deterministic otherwise).
        obstacle_speed: added to the margin in dynamic fields.
        directions: candidate headings of a continuous expert (a multiple of 4, so the axes are included).

    Memory (per robot, across calls): mode, hit point and ``d_hit``, side, last heading. It is rebuilt when
    the batch size changes and reset for rows whose ``steps`` is 0 (a new episode) or whose target changed.

    TensorDict contract: reads ``position`` ``[B, 2]``, ``target`` ``[B, 2]``, ``obstacles`` ``[B, K, 4]``
    and, when present, ``steps`` ``[B, 1]``; writes ``action`` (``[B, 2]`` float or ``[B]`` int64, with DART
    noise), ``expert_action`` (same, noise-free) and ``expert_cost_to_go`` ``[B]`` (the straight-line
    distance to the goal disk: a lower bound, the reactive expert does not plan).
    """

    def __init__(
        self,
        width: float,
        height: float,
        step_length: float = 5.0,
        goal_radius: float = 5.0,
        robot_radius: float = 0.0,
        action: str = "continuous",
        num_headings: int = 8,
        clearance: float = 5.0,
        noise: float = 0.0,
        seed: int = 0,
        obstacle_speed: float = 0.0,
        directions: int = 72,
    ) -> None:
        super().__init__()
        if action not in ("continuous", "discrete"):
            raise ValueError(f"action must be 'continuous' or 'discrete', got {action!r}")
        if clearance < 0 or noise < 0:
            raise ValueError(f"clearance and noise must be >= 0, got {clearance}, {noise}")
        if directions < 4 or directions % 4:
            raise ValueError(f"directions must be a positive multiple of 4, got {directions}")
        self.size = torch.tensor([float(width), float(height)])
        self.step_length, self.goal_radius = float(step_length), float(goal_radius)
        self.robot_radius = float(robot_radius)
        self.action_mode = action
        self.margin = max(float(clearance), MIN_MARGIN) + float(obstacle_speed)
        self.noise = float(noise)
        self.cands = unit_headings(num_headings if action == "discrete" else directions)  # [C, 2]
        self.quarter = max(1, round(self.cands.shape[0] / 4))  # candidates per 90 degrees
        self.rng = torch.Generator().manual_seed(int(seed))
        self.memory: dict[str, torch.Tensor] | None = None
        self.in_keys = ["position", "target", "obstacles"]
        self.out_keys = ["action", "expert_action", "expert_cost_to_go"]

    @classmethod
    def for_env(cls, env: FieldEnv, **kwargs: Any) -> BugExpert:
        """A bug expert matching ``env``'s geometry and action mode (``kwargs``: clearance, noise, seed)."""
        return cls(**env_geometry(env), **kwargs)

    # ------------------------------------------------------------------ memory
    def _recall(self, tgt: torch.Tensor, steps: torch.Tensor | None) -> dict[str, torch.Tensor]:
        """The memory of ``B = tgt.shape[0]`` robots, with new episodes' rows reset."""
        B = tgt.shape[0]
        mem = self.memory
        if mem is None or mem["target"].shape[0] != B:
            mem = {"target": tgt.clone(), "hit": torch.zeros(B, 2)}
            mem |= {"following": torch.zeros(B, dtype=torch.bool), "away": torch.zeros(B, dtype=torch.bool)}
            mem |= {"side": torch.ones(B, dtype=torch.long), "heading": torch.zeros(B, dtype=torch.long)}
            mem |= {"d_hit": torch.full((B,), float("inf")), "loose": torch.zeros(B, dtype=torch.long)}
        fresh = (mem["target"] != tgt).any(-1)
        if steps is not None:
            fresh |= steps.reshape(B) == 0
        mem["following"] = mem["following"] & ~fresh
        mem["side"] = torch.where(fresh, 1, mem["side"])
        mem["d_hit"] = torch.where(fresh, float("inf"), mem["d_hit"])
        mem["loose"] = torch.where(fresh, 0, mem["loose"])
        mem["target"] = tgt.clone()
        self.memory = mem
        return mem

    # ------------------------------------------------------------------ geometry
    def _margins(self, pos: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """Per-robot follow margin ``[B]``: :attr:`margin`, or less for a robot already closer (L-inf
        distance, the metric of a box grown on every side)."""
        if obs.shape[-2] == 0:
            return torch.full((pos.shape[0],), self.margin)
        boxes = inflate(obs, self.robot_radius)
        lo, hi = boxes[..., :2], boxes[..., :2] + boxes[..., 2:]
        p = pos.unsqueeze(1)
        gap = torch.maximum(lo - p, p - hi).clamp(min=0).amax(-1).amin(-1)  # [B]
        return (gap.clamp(max=self.margin) - _SLACK).clamp(min=0.0)

    def free(
        self, pos: torch.Tensor, disp: torch.Tensor, tgt: torch.Tensor, obs: torch.Tensor, margin: torch.Tensor
    ) -> torch.Tensor:
        """Which steps are free: ``disp`` ``[B, C, 2]`` from ``pos`` ``[B, 2]`` -> ``[B, C]`` bool.

        Free: the end is in the field and the step keeps ``margin`` ``[B]`` from every obstacle, or it
        reaches the goal disk (of ``tgt`` ``[B, 2]``) before entering any obstacle ``obs`` ``[B, K, 4]``.
        """
        end = pos.unsqueeze(1) + disp
        inside = ((end >= 0) & (end <= self.size)).all(-1)
        if obs.shape[-2] == 0:
            return inside
        grow = (self.robot_radius + margin)[:, None, None]  # [B, 1, 1]
        wide = torch.cat([obs[..., :2] - grow, obs[..., 2:] + 2 * grow], -1).unsqueeze(1)  # [B, 1, K, 4]
        p = pos[:, None, None, :]
        clear = ~entry_time(p, disp.unsqueeze(2), wide).isfinite().any(-1)
        t_goal = segment_goal_time(
            pos.unsqueeze(1).expand_as(disp), disp, tgt.unsqueeze(1).expand_as(disp), self.goal_radius
        )
        reach = t_goal.isfinite()
        part = disp * torch.where(reach, t_goal, 1.0).unsqueeze(-1)  # the part up to the goal disk
        real = inflate(obs, self.robot_radius).unsqueeze(1)
        clear_real = ~entry_time(p, part.unsqueeze(2), real).isfinite().any(-1)
        return inside & torch.where(reach, clear_real, clear)

    # ------------------------------------------------------------------ policy
    def forward(self, td: TensorDictBase) -> TensorDictBase:
        """Read ``position``, ``target`` ``[..., 2]``, ``obstacles`` ``[..., K, 4]`` (and ``steps``); write
        ``action``, ``expert_action`` and ``expert_cost_to_go`` (see the class docstring)."""
        pos, tgt, obs = td.get("position"), td.get("target"), td.get("obstacles")
        lead = pos.shape[:-1]
        pos, tgt = pos.reshape(-1, 2).float(), tgt.reshape(-1, 2).float()
        obs = obs.reshape(pos.shape[0], -1, 4).float()
        steps = td.get("steps", None)
        clean, k = self.decide(pos, tgt, obs, steps)
        dist = (tgt - pos).norm(dim=-1)
        if self.action_mode == "continuous":
            td.set("action", dart(clean, self.noise, self.rng, None).reshape(*lead, 2))
            td.set("expert_action", clean.reshape(*lead, 2))
        else:
            td.set("action", dart(k, self.noise, self.rng, self.cands.shape[0]).reshape(lead))
            td.set("expert_action", k.reshape(lead))
        td.set("expert_cost_to_go", (dist - self.goal_radius).clamp(min=0).reshape(lead))
        return td

    def decide(
        self, pos: torch.Tensor, tgt: torch.Tensor, obs: torch.Tensor, steps: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One step of the bug rule for ``B`` robots (updates the memory).

        Returns the continuous action ``[B, 2]`` (norm <= 1) and the heading index ``[B]`` of the step (the
        discrete action; for a continuous GO step, the candidate nearest the goal direction).
        """
        mem = self._recall(tgt, steps)
        B, C, L = pos.shape[0], self.cands.shape[0], self.step_length
        margin = self._margins(pos, obs)
        to_goal = tgt - pos
        dist = to_goal.norm(dim=-1)
        go_k = (self.cands.unsqueeze(0) * to_goal.unsqueeze(1)).sum(-1).argmax(-1)  # [B]
        if self.action_mode == "continuous":
            go = to_goal / (dist / L).clamp(min=1.0).unsqueeze(-1)  # the last step ends at the target
        else:
            go = self.cands[go_k] * L
        go_free = self.free(pos, go.unsqueeze(1), tgt, obs, margin)[:, 0]
        cand_free = self.free(pos, (self.cands * L).expand(B, C, 2), tgt, obs, margin)  # [B, C]

        following, side, hit = mem["following"], mem["side"], mem["hit"]
        # went all around back to the hit point: follow the other way from here
        from_hit = (pos - hit).norm(dim=-1)
        away = mem["away"] | (following & (from_hit > 2 * L))
        circled = following & away & (from_hit < L)
        side = torch.where(circled, -side, side)
        hit = torch.where(circled.unsqueeze(-1), pos, hit)
        away = away & ~circled
        # lost the edge (nothing on the obstacle side for two steps): go for the target again
        right = (mem["heading"] - side * self.quarter) % C
        loose = torch.where(following & cand_free.gather(1, right.unsqueeze(1)).squeeze(1), mem["loose"] + 1, 0)
        leave = following & ((go_free & (dist < mem["d_hit"] - 1e-3)) | (loose >= 2))
        following = following & ~leave
        start = ~following & ~go_free  # a new hit point
        d_hit = torch.where(start, dist, mem["d_hit"])
        hit = torch.where(start.unsqueeze(-1), pos, hit)
        away = away & ~start
        following = following | start
        # the edge: sweep from the goal heading (at a hit) or 90 degrees to the obstacle side of the last heading
        first = torch.where(start, go_k, right)
        order = (first.unsqueeze(1) + side.unsqueeze(1) * torch.arange(C)) % C  # [B, C]
        ok = cand_free.gather(1, order)
        pick = order.gather(1, ok.long().argmax(1, keepdim=True)).squeeze(1)
        stuck = following & ~ok.any(1)
        heading = torch.where(following, pick, mem["heading"])
        step = torch.where(following.unsqueeze(-1), self.cands[pick] * L, go)
        step = torch.where(stuck.unsqueeze(-1), torch.zeros_like(step), step)  # boxed in: stand still
        k = torch.where(following, pick, go_k)
        mem.update(following=following, side=side, hit=hit, away=away, d_hit=d_hit, heading=heading)
        mem["loose"] = torch.where(following, loose, 0)
        return step / L, k
