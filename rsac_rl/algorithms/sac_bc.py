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

Continuous (R-)SAC's forward (:class:`BCSACLoss`) is TorchRL 0.14.1's ``SACLoss.forward`` (v2) computed on
plain tensors: the same ops on the same tensors in the same order, so the same numbers bit for bit (outputs,
``td_error`` and every gradient; ``tests/test_algorithms.py`` checks it against TorchRL's forward), without
what costs as much as the arithmetic at batch 128 on a CPU: swapping parameters into modules
(``to_module``) for each of the five network calls, ``vmap``'s TensorDict plumbing around the twin critics
(:meth:`~rsac_rl.models.residual.ResidualMLP.forward_stacked` runs vmap's ops directly), and TensorDict
copies, selects and key look-ups. Its two halves (:meth:`BCSACLoss.critic_terms`, :meth:`BCSACLoss.actor_terms`)
are also what ``algo.parallel_update`` runs on two threads (``sac_parallel.py``). Discrete SAC's critic and actor
losses (:class:`BCDiscreteSACLoss`) are ``DiscreteSACLoss``'s on plain tensors the same way, and pre-training's
BC and critic regression use the same pieces (``pretrain.py``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import ProbabilisticTensorDictModule, TensorDictModule
from torch import Tensor, nn
from torchrl.objectives import DiscreteSACLoss, SACLoss
from torchrl.objectives.utils import distance_loss
from torchrl.objectives.value import TD0Estimator
from torchrl.objectives.value.functional import td0_return_estimate

from rsac_rl import torchrl_compat as compat
from rsac_rl.models.residual import ResidualMLP

__all__ = ["BCDiscreteSACLoss", "BCSACLoss", "SACLosses"]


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


class _Networks:
    """The networks of both losses on plain tensors: the actor's distribution without ``to_module`` and the
    stacked twin critics as :meth:`~rsac_rl.models.residual.ResidualMLP.forward_stacked` (vmap's ops, or the
    pseudo-vmap's with ``deactivate_vmap``). Attributes of the TorchRL loss this is mixed into."""

    actor_network: Any
    qvalue_network: Any
    value_estimator: Any
    actor_network_params: Any
    qvalue_network_params: Any
    target_qvalue_network_params: Any
    tensor_keys: Any
    deactivate_vmap: bool

    def _check_networks(self) -> None:
        """Check the structure the plain-tensor calls rely on (our builders': ``rsac_rl.models.builders``)."""
        parts = list(getattr(self.actor_network, "module", []))
        if len(parts) != 2 or not isinstance(parts[0], TensorDictModule):
            raise TypeError("the SAC losses need an actor of one parameter module and one distribution module")
        if not isinstance(parts[1], ProbabilisticTensorDictModule) or list(parts[0].out_keys) != list(parts[1].in_keys):
            raise TypeError("the SAC losses need the actor's distribution to read the parameter module's outputs")
        if not isinstance(self.qvalue_network.module, ResidualMLP):
            raise TypeError("the SAC losses need ResidualMLP critics (rsac_rl.models.builders)")
        own = dict(parts[0].named_parameters())  # the actor's parameters in the loss are the module's own
        for key, p in self.actor_network_params.flatten_keys(".").items():
            if own.get(key.removeprefix("module.0.")) is not p:
                raise TypeError("the SAC losses need the actor's parameters to be the loss' (delay_actor=False)")
        first = next(iter(self.actor_network_params.keys(True, True)))
        self.__dict__["_actor_parts"] = (parts[0], parts[1])  # plain attributes: no new state_dict keys
        self.__dict__["_actor_first"] = (first, self._submodule_param(first))
        names = [tuple(("module." + n).split(".")) for n, _ in self.qvalue_network.module.named_parameters()]
        self.__dict__["_critic_keys"] = names

    def _submodule_param(self, key: tuple[str, ...]) -> tuple[nn.Module, str]:
        """The actor's submodule and attribute name of the parameter at ``key`` of ``actor_network_params``."""
        module = self.actor_network
        for name in key[:-1]:
            module = getattr(module, name)
        return module, key[-1]

    def _policy(self, source: TensorDictBase) -> Any:
        """The actor's distribution on ``source``'s observation (``get_dist`` without the TensorDicts)."""
        key, (module, name) = self.__dict__["_actor_first"]
        if getattr(module, name) is not self.actor_network_params.get(key):  # e.g. a deep copy of the loss:
            self.actor_network_params.to_module(self.actor_network)  # its actor's parameters become the loss'
        net, prob = self.__dict__["_actor_parts"]
        params = net.module(*(source.get(k) for k in net.in_keys))
        params = dict(zip(net.out_keys, params if isinstance(params, tuple) else (params,), strict=True))
        kwargs = {
            (k[-1] if isinstance(k, tuple) else k): params[i] for k, i in zip(prob.dist_keys, prob.in_keys, strict=True)
        }
        return prob.distribution_class(**kwargs, **prob.distribution_kwargs)

    def critic_params(self, target: bool = False, detach: bool = False) -> list[Tensor]:
        """The stacked twin-critic parameters ``[n_q, ...]`` (online or target), in the critic's order."""
        source = self.target_qvalue_network_params if target else self.qvalue_network_params
        params = [source.get(k) for k in self.__dict__["_critic_keys"]]
        return [p.detach() for p in params] if detach else params

    def critics(self, params: Sequence[Tensor], source: TensorDictBase, action: Tensor | None = None) -> Tensor:
        """Every critic's output ``[n_q, B, out]`` (``state_action_value`` / ``action_value``) on ``source``'s
        entries (``action`` in place of its action): the numbers of TorchRL's (pseudo-)vmapped critics."""
        keys = self.qvalue_network.in_keys
        inputs = [action if action is not None and k == self.tensor_keys.action else source.get(k) for k in keys]
        return self.qvalue_network.module.forward_stacked(params, *inputs, loop=self.deactivate_vmap)

    def _td0_target(self, td: TensorDictBase, next_value: Tensor) -> Tensor:
        """``TD0Estimator.value_estimate`` given the next state's value (n-step discount from
        ``steps_to_next_obs``)."""
        est = self.value_estimator
        if type(est) is not TD0Estimator or est.average_rewards:
            raise TypeError("the SAC losses compute the TD(0) target (make_value_estimator(gamma=...), no averaging)")
        keys = est.tensor_keys
        reward = td.get(("next", keys.reward))
        gamma = est.gamma if est.gamma.device == reward.device else est.gamma.to(reward.device)
        steps = td.get(keys.steps_to_next_obs, None)
        if steps is not None:
            gamma = gamma ** steps.view_as(reward)
        done = td.get(("next", keys.done))
        terminated = td.get(("next", keys.terminated), default=done)
        return td0_return_estimate(gamma=gamma, next_state_value=next_value, reward=reward, terminated=terminated)


class BCSACLoss(_BCTerm, _Networks, SACLoss):
    """TorchRL's ``SACLoss`` (v2) plus ``loss_bc`` (module docstring); same constructor.

    The critic must be a :class:`~rsac_rl.models.residual.ResidualMLP` (in a ``ValueOperator``, as
    :func:`~rsac_rl.models.builders.make_sac_critic` builds it) and the actor a probabilistic actor of one
    parameter module and one distribution module (:func:`~rsac_rl.models.builders.make_sac_actor`); the loss
    is v2 (no value network) with the TD(0) estimator and ``skip_done_states=False``.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if compat.sac_version(self) != 2 or self.skip_done_states:
            raise TypeError("BCSACLoss computes SAC v2 (no value network) with skip_done_states=False")
        self._check_networks()

    # ------------------------------------------------------------------------------------------- draws
    def draw(self, source: TensorDictBase) -> tuple[Any, Tensor, Tensor]:
        """``(dist, a, log pi(a|s))``: a reparametrised draw of the policy on ``source`` (SACLoss' draw)."""
        dist = self._policy(source)
        action, log_prob = compat.rsample_log_prob(dist)
        return dist, action, log_prob

    def draw_next(self, td: TensorDictBase) -> tuple[Tensor, Tensor]:
        """``(a', log pi(a'|s'))`` without grad on ``td["next"]``: the draw of the critics' target."""
        with torch.no_grad():
            _, action, log_prob = self.draw(td.get("next"))
        return action, log_prob

    # ------------------------------------------------------------------------------------------- halves
    def critic_terms(
        self, td: TensorDictBase, next_action: Tensor, next_log_prob: Tensor, alpha: Tensor
    ) -> tuple[Tensor, Tensor]:
        """``SACLoss.qvalue_v2_loss`` on the drawn ``a'``: ``(loss_qvalue, td_error [B])``."""
        weights = compat.priority_weight(self, td)
        with torch.no_grad():
            nxt = td.get("next")
            q_next = self.critics(self.critic_params(target=True), nxt, next_action)
            if q_next.shape[-len(next_log_prob.shape) :] != next_log_prob.shape:
                next_log_prob = next_log_prob.unsqueeze(-1)
            next_value = (q_next - alpha * next_log_prob).min(0)[0]
            target = self._td0_target(td, next_value).squeeze(-1)
        pred = self.critics(self.critic_params(), td).squeeze(-1)
        td_error = abs(pred - target)
        loss = distance_loss(pred, target.expand_as(pred), loss_function=self.loss_function).sum(0)
        return compat.reduce_loss(self, loss, td, weights), td_error.detach().max(0)[0]

    def actor_terms(
        self, td: TensorDictBase, dist: Any, action: Tensor, log_prob: Tensor, alpha: Tensor
    ) -> dict[str, Tensor]:
        """``SACLoss.actor_loss`` (plus the BC term) and the temperature loss on the drawn ``a``:
        ``loss_actor``, ``loss_alpha``, ``entropy`` and, when the BC term is on, ``loss_bc``."""
        weights = compat.priority_weight(self, td)
        q = self.critics(self.critic_params(detach=True), td, action)
        min_q = q.min(0)[0].squeeze(-1)
        bc = None
        if self._wants_bc(td):
            self._bc_term((dist.deterministic_sample - td.get("expert_action")).pow(2).sum(-1), min_q, td)
            bc, self._bc = self._bc, None
        out = {"loss_actor": compat.reduce_loss(self, alpha * log_prob - min_q, td, weights)}
        out["loss_alpha"] = compat.reduce_loss(self, compat.alpha_loss(self, log_prob.detach()), td, weights)
        out["entropy"] = (-log_prob.detach()).mean()
        return out if bc is None else {**out, "loss_bc": bc}

    @staticmethod
    def output(loss_qvalue: Tensor, terms: dict[str, Tensor], alpha: Tensor) -> TensorDict:
        """The loss' output, in ``SACLoss.forward``'s order of entries (``loss_bc`` last)."""
        out = {"loss_actor": terms["loss_actor"], "loss_qvalue": loss_qvalue, "loss_alpha": terms["loss_alpha"]}
        out.update(alpha=alpha, entropy=terms["entropy"])
        if "loss_bc" in terms:
            out["loss_bc"] = terms["loss_bc"]
        return TensorDict(out, batch_size=[])

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """``SACLoss.forward`` plus ``loss_bc``; writes ``tensordict["td_error"]`` ``[B]``."""
        alpha = compat.loss_alpha(self)  # read once (it clamps log_alpha in place when bounded): every term's value
        loss_q, td_error = self.critic_terms(tensordict, *self.draw_next(tensordict), alpha)
        terms = self.actor_terms(tensordict, *self.draw(tensordict), alpha)
        tensordict.set(self.tensor_keys.priority, td_error)
        return self.output(loss_q, terms, alpha)


class BCDiscreteSACLoss(_BCTerm, _Networks, DiscreteSACLoss):
    """TorchRL's ``DiscreteSACLoss`` plus ``loss_bc`` (module docstring); same constructor."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.skip_done_states:
            raise TypeError("BCDiscreteSACLoss computes DiscreteSACLoss with skip_done_states=False")
        self._check_networks()

    def _compute_target(self, tensordict: TensorDictBase) -> Tensor:
        """TorchRL 0.14's ``DiscreteSACLoss._compute_target`` (exact expectation over the next actions) on
        plain tensors: the same numbers."""
        with torch.no_grad():
            nxt = tensordict.get("next")
            next_prob = self._policy(nxt).probs
            next_log_prob = torch.log(torch.where(next_prob == 0, 1e-8, next_prob))
            next_action_value = self.critics(self.critic_params(target=True), nxt)
            next_value = next_action_value.min(0)[0] - compat.loss_alpha(self) * next_log_prob
            next_value = (next_prob * next_value).sum(-1).unsqueeze(-1)
            return self._td0_target(tensordict, next_value).squeeze(-1)

    def qvalue_loss(self, tensordict: TensorDictBase) -> tuple[Tensor, dict[str, Tensor]]:
        """TorchRL 0.14's ``DiscreteSACLoss.qvalue_loss`` with the critics on plain tensors: the same numbers."""
        weights = compat.priority_weight(self, tensordict)
        target_value = self._compute_target(tensordict)
        action_value = self.critics(self.critic_params(), tensordict)
        action = tensordict.get(self.tensor_keys.action)
        action = action.expand((action_value.shape[0], *action.shape))  # the critics' dim
        if self.action_space == "categorical":
            if action.shape != action_value.shape:
                action = action.unsqueeze(-1)
            chosen_action_value = torch.gather(action_value, -1, index=action).squeeze(-1)
        else:
            chosen_action_value = (action_value * action.to(torch.float)).sum(-1)
        td_error = torch.abs(chosen_action_value - target_value)
        target = target_value.expand_as(chosen_action_value)
        loss = distance_loss(chosen_action_value, target, loss_function=self.loss_function).sum(0)
        loss = compat.reduce_loss(self, loss, tensordict, weights)
        return loss, {"td_error": td_error.detach().max(0)[0]}

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[Tensor, dict[str, Tensor]]:
        """TorchRL 0.14's ``DiscreteSACLoss.actor_loss``, keeping the distribution for the BC term (the actor and
        the detached critics called on plain tensors: the same numbers)."""
        weights = compat.priority_weight(self, tensordict)
        dist = self._policy(tensordict)  # the actor and the critics on plain tensors (same numbers)
        prob, log_prob = dist.probs, dist.logits
        min_q = self.critics(self.critic_params(detach=True), tensordict).min(0)[0]
        if self._wants_bc(tensordict):
            logits = log_prob.reshape(-1, log_prob.shape[-1])
            target = tensordict.get("expert_action").reshape(-1).long()
            ce = nn.functional.cross_entropy(logits, target, reduction="none")
            self._bc_term(ce, (prob * min_q).sum(-1), tensordict)
        loss = (prob * (compat.loss_alpha(self) * log_prob - min_q)).sum(-1)
        loss = compat.reduce_loss(self, loss, tensordict, weights)
        return loss, {"log_prob": (log_prob * prob).sum(-1).detach()}

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._with_bc(super().forward(tensordict))


#: the two SAC losses (continuous and discrete), as pre-training takes them
SACLosses = BCSACLoss | BCDiscreteSACLoss
