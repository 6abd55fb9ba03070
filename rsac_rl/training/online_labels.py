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
"""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from rsac_rl.configs import STATELESS_EXPERTS, expert_options
from rsac_rl.envs import FieldEnv

__all__ = ["STATELESS_EXPERTS", "OnlineExpertLabels"]


class OnlineExpertLabels:
    """Labels a collector batch ``[N, T]`` (reads ``position`` ``[N, T, 2]``, ``target`` ``[N, T, 2]``,
    ``obstacles`` ``[N, T, K, 4]`` and, where present, ``layout_seed``, ``heading`` ``[N, T, 1]`` and
    ``velocity`` ``[N, T, 2]`` (a steering robot's expert tracks its path from its pose); writes
    ``expert_action`` shaped like ``action`` and ``bc_label`` ``[N, T]`` bool, True)."""

    def __init__(self, expert_cfg: DictConfig, env: FieldEnv, seed: int) -> None:
        from rsac_rl.planning.expert import make_expert

        if expert_cfg.kind not in STATELESS_EXPERTS:
            raise ValueError(
                f"algo.bc_online needs a stateless expert ({', '.join(STATELESS_EXPERTS)}), got expert.kind="
                f"{expert_cfg.kind!r}"
            )
        e = expert_cfg
        self.expert = make_expert(e.kind, env, e.clearance, seed=seed, **expert_options(e))

    @torch.no_grad()
    def __call__(self, data: TensorDictBase) -> TensorDictBase:
        extra = [k for k in ("layout_seed", "heading", "velocity") if k in data.keys()]  # generated fields; steering
        keys = ("position", "target", "obstacles", *extra)
        flat = data.reshape(-1).select(*keys).clone(False)
        label = self.expert(flat).get("expert_action").reshape(*data.shape, *data.get("action").shape[data.ndim :])
        data.set("expert_action", label.to(data.get("action").dtype))
        data.set("bc_label", torch.ones(data.shape, dtype=torch.bool))
        return data
