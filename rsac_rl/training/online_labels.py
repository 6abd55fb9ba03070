"""DAgger during RL (``algo.bc_online``): the expert labels the states the policy visits while it learns.

R-SAC's BC term (:mod:`rsac_rl.algorithms.sac_bc`) normally covers only the expert rows of each batch, the
states of the demonstrations. The RL policy drifts to states the demonstrations never showed (pressed
against the field's boundary next to a target on it, circling an obstacle) and nothing tells it there
what the expert would do: time-outs of robots that are stuck. With ``algo.bc_online=true`` every collected
state gets the expert's clean action as ``expert_action`` and ``bc_label = True`` before it is stored, so the
BC term (same weight, same TD3+BC scale) covers the online rows as well: DAgger's aggregation (Ross et al.
2011) run inside the RL loop, with the critic's Q term still pulling the policy towards shorter paths.

The labelling expert is the demonstrations' one (``expert.kind``, ``expert.clearance``) without DART noise;
it must be stateless (``exact``, ``noisy``, ``headings``): a batch of states from many robots and times is
labelled at once, which a stateful edge-follower (``bug``) cannot do.

``algo.progress_reward=geodesic`` (issue #28) also measures the reward's progress term along the labelling
planner's path instead of the straight line: the env rewards ``progress * (d - d') / step_length`` plus
``closer`` / ``farther`` with ``d`` the distance to the target, so a robot facing a fence with the target
behind it loses reward on every step of the detour to the gate, and standing in front of the fence is where
the RL phase leaves it. With the planner's cost-to-go ``g`` (the path length to the goal disk) in place of
``d`` the detour earns what the straight line would in an open field. The collected rows' rewards are
rewritten before they are stored; collision steps (their penalty replaces the reward) and rows without a
path keep the env's reward. The expert demonstrations keep theirs (their states' costs were not recorded).
"""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from rsac_rl.configs import PROGRESS_REWARDS, STATELESS_EXPERTS, expert_options
from rsac_rl.envs import FieldEnv
from rsac_rl.envs.reward import RewardConfig, step_reward

__all__ = ["PROGRESS_REWARDS", "STATELESS_EXPERTS", "OnlineExpertLabels", "geodesic_reward"]


def geodesic_reward(
    data: TensorDictBase, cost: torch.Tensor, cost_next: torch.Tensor, rc: RewardConfig, step_length: float
) -> torch.Tensor:
    """``data``'s ``("next", "reward")`` ``[N, T, 1]`` with the progress term and ``closer`` / ``farther``
    measured by the cost-to-go ``cost`` ``[N, T]`` before and ``cost_next`` ``[N, T]`` after each step instead
    of the straight-line distance to ``target`` (module docstring); collision steps and steps where either
    cost is infinite (no path) keep their reward."""
    reward = data.get(("next", "reward"))
    tgt = data.get("target")
    d = (tgt - data.get("position")).norm(dim=-1)
    d_next = (tgt - data.get(("next", "position"))).norm(dim=-1)
    # the env's own reward with each distance: the terms that do not read it cancel (a collision's penalty too)
    collision, none = data.get(("next", "collision")).reshape(d.shape), torch.zeros_like(d, dtype=torch.bool)
    planned, _ = step_reward(rc, cost, cost_next, none, collision, none, step_length)
    straight, _ = step_reward(rc, d, d_next, none, collision, none, step_length)
    keep = cost.isfinite() & cost_next.isfinite()
    return reward + torch.where(keep, planned - straight, 0.0).reshape(reward.shape).to(reward.dtype)


class OnlineExpertLabels:
    """Labels a collector batch ``[N, T]`` (reads ``position`` ``[N, T, 2]``, ``target`` ``[N, T, 2]``,
    ``obstacles`` ``[N, T, K, 4]`` and, where present, ``layout_seed``, ``heading`` ``[N, T, 1]`` and
    ``velocity`` ``[N, T, 2]`` (a steering robot's expert tracks its path from its pose); writes
    ``expert_action`` shaped like ``action`` and ``bc_label`` ``[N, T]`` bool, True)."""

    def __init__(self, expert_cfg: DictConfig, env: FieldEnv, seed: int, progress_reward: str = "euclidean") -> None:
        from rsac_rl.planning.expert import make_expert

        if expert_cfg.kind not in STATELESS_EXPERTS:
            raise ValueError(
                f"algo.bc_online needs a stateless expert ({', '.join(STATELESS_EXPERTS)}), got expert.kind="
                f"{expert_cfg.kind!r}"
            )
        if progress_reward not in PROGRESS_REWARDS:
            raise ValueError(f"algo.progress_reward must be one of {PROGRESS_REWARDS}, got {progress_reward!r}")
        e = expert_cfg
        self.expert = make_expert(e.kind, env, e.clearance, seed=seed, **expert_options(e))
        self.geodesic = progress_reward == "geodesic"
        self.reward_cfg, self.step_length = env.reward_cfg, env.step_length

    @torch.no_grad()
    def __call__(self, data: TensorDictBase) -> TensorDictBase:
        extra = [k for k in ("layout_seed", "heading", "velocity") if k in data.keys()]  # generated fields; steering
        keys = ("position", "target", "obstacles", *extra)
        flat = self.expert(data.reshape(-1).select(*keys).clone(False))
        label = flat.get("expert_action").reshape(*data.shape, *data.get("action").shape[data.ndim :])
        data.set("expert_action", label.to(data.get("action").dtype))
        data.set("bc_label", torch.ones(data.shape, dtype=torch.bool))
        if self.geodesic:
            cost = flat.get("expert_cost_to_go").reshape(data.shape)
            reward = geodesic_reward(data, cost, self._cost_after(data, cost, extra), self.reward_cfg, self.step_length)
            data.set(("next", "reward"), reward)
        return data

    def _cost_after(self, data: TensorDictBase, cost: torch.Tensor, extra: list[str]) -> torch.Tensor:
        """The cost-to-go ``[N, T]`` after each step of ``data`` ``[N, T]``: the next row's where the episode
        goes on inside the batch, else planned from ``("next", "position")`` (the batch's last step, and the
        steps that end an episode: the next row is then a new episode's start)."""
        after = torch.full_like(cost, float("nan"))
        go_on = ~data.get(("next", "done")).reshape(data.shape)[..., :-1]
        after[..., :-1] = torch.where(go_on, cost[..., 1:], after[..., :-1])
        todo = after.isnan()
        sub = data[todo].select("target", "obstacles", *extra).clone(False)
        after_keys = ("position", "obstacles", *extra)  # moving obstacles where they went; a steering robot's pose
        for key in (k for k in after_keys if ("next", k) in data.keys(True)):
            sub.set(key, data.get(("next", key))[todo])
        after[todo] = self.expert(sub).get("expert_cost_to_go").reshape(-1).to(after.dtype)
        return after
