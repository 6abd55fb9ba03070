"""SAC losses (continuous R-SAC and discrete SAC), their optimizer and target updater.

The losses are TorchRL's ``SACLoss`` (v2: twin Q, no V network) and ``DiscreteSACLoss``; the residual-like
networks come from :mod:`rsac_rl.models.builders`. Both losses bootstrap through a TD(0) value estimator
that reads ``steps_to_next_obs`` written by ``MultiStepTransform``: with n-step replay the Q target is
``R_n + gamma**k * (1 - terminated) * V(s_{t+k})`` (paper §3.3, eq. 18-19), where ``gamma`` MUST equal the
transform's gamma. Both write the per-sample ``td_error`` (``max_q |Q_q(s,a) - target|``, shape ``[B]``)
into the input sample for prioritized replay.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import OneHot, TensorSpec
from torchrl.modules import ProbabilisticActor
from torchrl.objectives import DiscreteSACLoss, LossModule, SACLoss, SoftUpdate, group_optimizers

from rsac_rl.models.builders import num_actions_from, per_robot_action_spec

__all__ = ["make_discrete_sac_loss", "make_optimizer", "make_sac_loss"]


def make_sac_loss(
    actor: ProbabilisticActor,
    critic: TensorDictModule,
    action_spec: TensorSpec,
    gamma: float,
    *,
    tau: float = 0.005,
    num_qvalue_nets: int = 2,
    loss_function: str = "l2",
    alpha_init: float = 1.0,
    min_alpha: float | None = None,
    max_alpha: float | None = None,
    fixed_alpha: bool = False,
    target_entropy: str | float = "auto",
    deactivate_vmap: bool = False,
) -> tuple[SACLoss, SoftUpdate]:
    """Continuous (R-)SAC loss with twin delayed critics and a learned temperature.

    ``target_entropy="auto"`` is ``-act_dim``. Returns ``(loss, SoftUpdate(loss, tau=tau))``; the loss'
    ``forward(sample [B])`` returns ``loss_actor, loss_qvalue, loss_alpha, alpha, entropy`` (scalars).
    """
    loss = SACLoss(
        actor_network=actor,
        qvalue_network=critic,
        num_qvalue_nets=num_qvalue_nets,
        loss_function=loss_function,
        alpha_init=alpha_init,
        min_alpha=min_alpha,
        max_alpha=max_alpha,
        fixed_alpha=fixed_alpha,
        target_entropy=target_entropy,
        action_spec=per_robot_action_spec(action_spec),
        delay_actor=False,
        delay_qvalue=True,
        deactivate_vmap=deactivate_vmap,
    )
    loss.make_value_estimator(gamma=gamma)
    return loss, SoftUpdate(loss, tau=tau)


def make_discrete_sac_loss(
    actor: ProbabilisticActor,
    critic: TensorDictModule,
    num_actions: int | TensorSpec,
    gamma: float,
    *,
    action_space: str | None = None,
    tau: float = 0.005,
    target_entropy_weight: float = 0.6,
    target_entropy: str | float = "auto",
    num_qvalue_nets: int = 2,
    loss_function: str = "l2",
    alpha_init: float = 1.0,
    min_alpha: float | None = None,
    max_alpha: float | None = None,
    fixed_alpha: bool = False,
    deactivate_vmap: bool = False,
) -> tuple[DiscreteSACLoss, SoftUpdate]:
    """Discrete SAC loss (twin delayed ``action_value`` critics, exact expectation over actions).

    ``num_actions`` may be an int or the action spec; ``action_space`` defaults to ``"one-hot"`` for a
    OneHot spec and ``"categorical"`` otherwise (int64 actions ``[B]``, the FieldEnv's discrete mode).
    ``target_entropy="auto"`` is ``target_entropy_weight * log(num_actions)`` (0.6 by default: TorchRL's 0.98
    lets the temperature run away with few actions). Returns ``(loss, SoftUpdate(loss, tau=tau))``.
    """
    if action_space is None:
        is_onehot = isinstance(num_actions, TensorSpec) and isinstance(per_robot_action_spec(num_actions), OneHot)
        action_space = "one-hot" if is_onehot else "categorical"
    loss = DiscreteSACLoss(
        actor_network=actor,
        qvalue_network=critic,
        action_space=action_space,
        num_actions=num_actions_from(num_actions),
        num_qvalue_nets=num_qvalue_nets,
        loss_function=loss_function,
        alpha_init=alpha_init,
        min_alpha=min_alpha,
        max_alpha=max_alpha,
        fixed_alpha=fixed_alpha,
        target_entropy_weight=target_entropy_weight,
        target_entropy=target_entropy,
        delay_qvalue=True,
        deactivate_vmap=deactivate_vmap,
    )
    loss.make_value_estimator(gamma=gamma)
    return loss, SoftUpdate(loss, tau=tau)


def make_optimizer(
    loss: LossModule,
    lr: float,
    *,
    actor_lr: float | None = None,
    critic_lr: float | None = None,
    alpha_lr: float | None = None,
    weight_decay: float = 0.0,
    eps: float = 1e-8,
    fused: bool | None = None,
) -> torch.optim.Optimizer:
    """Adam with separate parameter groups (actor, critic, temperature) merged by ``group_optimizers``.

    Works for ``SACLoss`` and ``DiscreteSACLoss`` (``actor_network_params``, ``qvalue_network_params``,
    ``log_alpha``); the alpha group is omitted when the temperature is fixed. ``weight_decay`` applies to
    the network groups only. ``fused`` is passed to ``torch.optim.Adam`` (``None``: torch's default).
    """
    groups: list[torch.optim.Optimizer] = [
        torch.optim.Adam(
            list(loss.actor_network_params.flatten_keys().values()),
            lr=actor_lr if actor_lr is not None else lr,
            weight_decay=weight_decay,
            eps=eps,
            fused=fused,
        ),
        torch.optim.Adam(
            list(loss.qvalue_network_params.flatten_keys().values()),
            lr=critic_lr if critic_lr is not None else lr,
            weight_decay=weight_decay,
            eps=eps,
            fused=fused,
        ),
    ]
    log_alpha = getattr(loss, "log_alpha", None)
    if isinstance(log_alpha, nn.Parameter):
        groups.append(torch.optim.Adam([log_alpha], lr=alpha_lr if alpha_lr is not None else lr, eps=eps, fused=fused))
    return group_optimizers(*groups)
