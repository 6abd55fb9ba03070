"""The one policy builder: the actor a checkpoint's ``policy_meta`` describes, for training and loading alike.

``policy_meta`` (saved in every checkpoint) records the observation size, action mode, number of headings,
the model config and the algorithm family; :func:`build_policy` rebuilds that actor without any env or
training code. ``policy_meta`` written before the DQN baselines has no ``algo``/``dueling`` entries and
means a SAC actor.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn
from torchrl.data import Bounded, Categorical

from rsac_rl.models.builders import make_discrete_actor, make_qnet, make_sac_actor

#: Algorithms whose evaluated policy is a greedy Q-value actor (the rest are SAC actors).
Q_VALUE_ALGOS = ("dqn", "d3qn")

__all__ = ["Q_VALUE_ALGOS", "GreedyNet", "build_policy", "policy_meta"]


def policy_meta(
    obs_dim: int,
    action: str,
    num_headings: int,
    model_cfg: dict[str, Any],
    algo: str = "rsac",
    dueling: bool = False,
) -> dict[str, Any]:
    """What :func:`build_policy` needs to rebuild an actor (``algo`` in ``dqn``/``d3qn``: a Q-value actor)."""
    return {
        "obs_dim": int(obs_dim),
        "action": action,
        "num_headings": int(num_headings),
        "model": {k: model_cfg[k] for k in ("residual", "hidden", "depth", "bearing_at") if k in model_cfg},
        "algo": str(algo),
        "dueling": bool(dueling),
    }


def build_policy(meta: dict[str, Any]) -> TensorDictModuleBase:
    """A fresh actor with the architecture ``meta`` describes (reads ``observation``, writes ``action``).

    SAC family (or no ``algo`` entry): the tanh-Gaussian / categorical actor; DQN family: the greedy
    :class:`~torchrl.modules.QValueActor` (dueling head when ``meta["dueling"]``).
    """
    m = meta["model"]
    b = {"bearing_at": None if m.get("bearing_at") is None else int(m["bearing_at"])}  # model.target_bearing
    if meta.get("algo", "rsac") in Q_VALUE_ALGOS:
        if meta["action"] != "discrete":
            raise ValueError(f"checkpoint: algo {meta['algo']!r} needs a discrete action mode, got {meta['action']!r}")
        spec = Categorical(n=int(meta["num_headings"]), shape=(), dtype=torch.int64)
        net = (int(m["hidden"]), int(m["depth"]), bool(m["residual"]))
        return make_qnet(meta["obs_dim"], spec, *net, dueling=bool(meta.get("dueling", False)), **b)
    if meta["action"] == "continuous":
        spec = Bounded(low=-1.0, high=1.0, shape=(2,), dtype=torch.float32)
        return make_sac_actor(meta["obs_dim"], spec, int(m["hidden"]), int(m["depth"]), bool(m["residual"]), **b)
    spec = Categorical(n=int(meta["num_headings"]), shape=(), dtype=torch.int64)
    return make_discrete_actor(meta["obs_dim"], spec, int(m["hidden"]), int(m["depth"]), bool(m["residual"]), **b)


class GreedyNet(nn.Module):
    """The deterministic action of an actor from :func:`build_policy`, as a plain ``nn.Module``
    ``observation [B, D] float32 -> action``: SAC ``tanh(loc)`` clamped 1e-6 inside ``[-1, 1]`` (``[B, 2]``,
    TanhNormal's deterministic sample), discrete SAC the most probable heading, DQN / D3QN the greedy heading
    (``[B]`` int64). It shares the actor's parameters (no copy), so it follows the actor as it trains; the same
    actions as the actor under ``ExplorationType.DETERMINISTIC``, without TorchRL's distribution machinery.
    Calling it on a TensorDict (:meth:`act`) writes ``action``.
    """

    def __init__(self, actor: TensorDictModuleBase, meta: dict[str, Any]) -> None:
        super().__init__()
        self.continuous = meta["action"] == "continuous" and meta.get("algo") not in Q_VALUE_ALGOS
        self.categorical = meta.get("algo") not in Q_VALUE_ALGOS and not self.continuous  # discrete SAC
        net = actor.module[0].module  # the nn.Module inside the first TensorDictModule
        # SAC: Sequential(ResidualMLP -> [loc, raw scale], NormalParamExtractor); only loc matters here
        self.net = net[0] if self.continuous else net  # discrete: logits; DQN / D3QN: Q-values
        self.obs_dim = int(meta["obs_dim"])

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        out = self.net(observation)
        if self.continuous:  # TanhNormal's deterministic sample: TorchRL's safe tanh keeps 1e-6 from the bounds
            lim = 1.0 - torch.finfo(out.dtype).resolution
            return torch.tanh(out[..., : out.shape[-1] // 2]).clamp(-lim, lim)
        if self.categorical:  # torch's Categorical.mode: the argmax of the normalised probabilities (ties too)
            out = (out - out.logsumexp(-1, keepdim=True)).softmax(-1)
        return out.argmax(-1)

    @torch.no_grad()
    def act(self, td: TensorDictBase) -> TensorDictBase:
        """Write ``td["action"]`` from ``td["observation"]`` (a policy for rollouts)."""
        td.set("action", self(td.get("observation")))
        return td
