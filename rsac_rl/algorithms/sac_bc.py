"""SAC losses with the behaviour-cloning term of R-SAC's RL phase computed from the actor's own pass.

``SACLoss`` / ``DiscreteSACLoss`` already run the actor on the batch for the policy loss; these subclasses
take the BC term from that same distribution instead of a second actor (and critic) pass::

    loss_bc = bc_weight * mean|Q(s, pi(s))| * mean_{expert rows} BC(pi(.|s), a_E)

``BC`` is the squared error of the deterministic action (continuous) or the cross-entropy with the expert
heading (discrete); ``Q(s, pi(s))`` is the critics' minimum on the policy's actions (detached), the TD3+BC
scale (Fujimoto & Gu 2021: alpha = 2.5 is ``bc_weight = 0.4``), which makes ``bc_weight`` independent of
the reward scale. Rows are those with ``sample["bc_label"]`` (expert rows, and with ``algo.bc_online`` the
online rows the expert labelled; ``is_expert`` without it); with ``bc_weight = 0`` (or no
``is_expert`` in the batch) the losses are TorchRL's, unchanged.
"""

from __future__ import annotations

from tensordict import TensorDictBase
from torch import Tensor, nn
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import DiscreteSACLoss, SACLoss
from torchrl.objectives.sac import compute_rsample_log_prob

__all__ = ["BCDiscreteSACLoss", "BCSACLoss"]


class _BCTerm:
    """The BC bookkeeping both losses share: ``bc_weight`` and the term of the last forward."""

    bc_weight: float = 0.0
    _bc: Tensor | None = None

    def _bc_term(self, per_row: Tensor, q_policy: Tensor, td: TensorDictBase) -> None:
        """``per_row`` ``[B]`` BC losses, ``q_policy`` ``[B]`` critic values of the policy's actions."""
        mask = td.get("bc_label" if "bc_label" in td.keys() else "is_expert").reshape(-1).float()
        scale = q_policy.detach().abs().mean()
        self._bc = self.bc_weight * scale * (per_row * mask).sum() / mask.sum().clamp(min=1.0)

    def _wants_bc(self, td: TensorDictBase) -> bool:
        return self.bc_weight > 0 and "is_expert" in td.keys()

    def _with_bc(self, out: TensorDictBase) -> TensorDictBase:
        if self._bc is not None:
            out.set("loss_bc", self._bc)
            self._bc = None
        return out


class BCSACLoss(_BCTerm, SACLoss):
    """TorchRL's ``SACLoss`` (v2) plus ``loss_bc`` (module docstring); same constructor."""

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[Tensor, dict[str, Tensor]]:
        """TorchRL 0.14's ``SACLoss.actor_loss``, keeping the distribution for the BC term."""
        weights = self._maybe_get_priority_weight(tensordict)
        with (
            set_exploration_type(ExplorationType.RANDOM),
            self.actor_network_params.to_module(self.actor_network, preserve_module_state=False),
        ):
            dist = self.actor_network.get_dist(tensordict)
            a_reparm, log_prob = compute_rsample_log_prob(dist)
        td_q = tensordict.select(*self.qvalue_network.in_keys, strict=False)
        td_q.set(self.tensor_keys.action, a_reparm)
        td_q = self._vmap_qnetworkN0(td_q, self._cached_detached_qvalue_params)
        min_q = td_q.get(self.tensor_keys.state_action_value).min(0)[0].squeeze(-1)
        if self._wants_bc(tensordict):
            err = (dist.deterministic_sample - tensordict.get("expert_action")).pow(2).sum(-1)
            self._bc_term(err, min_q, tensordict)
        loss_actor = self._reduce_loss(self._alpha * log_prob - min_q, tensordict=tensordict, weights=weights)
        return loss_actor, {"log_prob": log_prob.detach()}

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._with_bc(super().forward(tensordict))


class BCDiscreteSACLoss(_BCTerm, DiscreteSACLoss):
    """TorchRL's ``DiscreteSACLoss`` plus ``loss_bc`` (module docstring); same constructor."""

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[Tensor, dict[str, Tensor]]:
        """TorchRL 0.14's ``DiscreteSACLoss.actor_loss``, keeping the distribution for the BC term."""
        weights = self._maybe_get_priority_weight(tensordict)
        with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
            dist = self.actor_network.get_dist(tensordict.clone(False))
        prob, log_prob = dist.probs, dist.logits
        td_q = tensordict.select(*self.qvalue_network.in_keys, strict=False)
        td_q = self._vmap_qnetworkN0(td_q, self._cached_detached_qvalue_params)
        min_q = td_q.get(self.tensor_keys.action_value).min(0)[0]
        if self._wants_bc(tensordict):
            logits = log_prob.reshape(-1, log_prob.shape[-1])
            target = tensordict.get("expert_action").reshape(-1).long()
            ce = nn.functional.cross_entropy(logits, target, reduction="none")
            self._bc_term(ce, (prob * min_q).sum(-1), tensordict)
        loss = (prob * (self._alpha * log_prob - min_q)).sum(-1)
        loss = self._reduce_loss(loss, tensordict=tensordict, weights=weights)
        return loss, {"log_prob": (log_prob * prob).sum(-1).detach()}

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._with_bc(super().forward(tensordict))
