"""SAC losses (continuous R-SAC and discrete SAC), their optimizer and target updater.

The losses are TorchRL's ``SACLoss`` (v2: twin Q, no V network; its forward computed on plain tensors with
the same numbers, ``sac_bc.py``) and ``DiscreteSACLoss``; the residual-like networks come from
:mod:`rsac_rl.models.builders`. Both losses bootstrap through a TD(0) value estimator
that reads ``steps_to_next_obs`` written by ``MultiStepTransform``: with n-step replay the Q target is
``R_n + gamma**k * (1 - terminated) * V(s_{t+k})`` (paper §3.3, eq. 18-19), where ``gamma`` MUST equal the
transform's gamma. Both write the per-sample ``td_error`` (``max_q |Q_q(s,a) - target|``, shape ``[B]``)
into the input sample for prioritized replay.
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Bounded, OneHot, TensorSpec
from torchrl.modules import ProbabilisticActor
from torchrl.objectives import DiscreteSACLoss, LossModule, SACLoss

from rsac_rl.algorithms.base import Algorithm, Relabel
from rsac_rl.algorithms.pretrain import pretrain_actor, pretrain_critic
from rsac_rl.algorithms.sac_bc import BCDiscreteSACLoss, BCSACLoss
from rsac_rl.algorithms.updater import ForeachSoftUpdate, Updater, adam, copy_targets
from rsac_rl.data.expert_dataset import mc_returns
from rsac_rl.models.builders import make_discrete_critic, make_sac_critic, num_actions_from, per_robot_action_spec
from rsac_rl.models.policy import build_policy

__all__ = ["SAC", "make_optimizer", "make_sac_loss"]


def make_sac_loss(
    actor: ProbabilisticActor,
    critic: TensorDictModule,
    action_spec: int | TensorSpec,
    gamma: float,
    *,
    tau: float = 0.005,
    alpha_init: float = 1.0,
    target_entropy: str | float = "auto",
    target_entropy_weight: float = 0.6,
    action_space: str | None = None,
    loss_function: str = "l2",
    **loss_kwargs: Any,
) -> tuple[SACLoss | DiscreteSACLoss, ForeachSoftUpdate]:
    """(R-)SAC loss with twin delayed critics and a learned temperature, and its ``SoftUpdate(tau)``.

    A continuous ``action_spec`` (``Bounded``) gives TorchRL's ``SACLoss`` (v2: twin Q, no V network,
    ``target_entropy="auto"`` = ``-act_dim``); a ``Categorical`` / ``OneHot`` spec or an int number of
    actions gives ``DiscreteSACLoss`` (exact expectation over actions, ``"auto"`` =
    ``target_entropy_weight * log(num_actions)``: TorchRL's 0.98 lets the temperature run away with few
    actions). ``action_space`` (discrete only) defaults to ``"one-hot"`` for a OneHot spec, else
    ``"categorical"`` (int64 actions ``[B]``, the FieldEnv's discrete mode). ``loss_function`` is the
    critics' regression loss ("l2"; TorchRL's default is "smooth_l1"). ``loss_kwargs`` go to the
    TorchRL loss unchanged: ``num_qvalue_nets`` (2), ``min_alpha``,
    ``max_alpha``, ``fixed_alpha``, ``deactivate_vmap``.

    The loss' ``forward(sample [B])`` returns ``loss_actor, loss_qvalue, loss_alpha, alpha, entropy``
    (scalars) and writes ``sample["td_error"] [B]``.
    """
    discrete = isinstance(action_spec, int) or not isinstance(per_robot_action_spec(action_spec), Bounded)
    common = dict(actor_network=actor, qvalue_network=critic, alpha_init=alpha_init, loss_function=loss_function)
    common["delay_qvalue"] = True
    if discrete:
        if action_space is None:
            is_onehot = isinstance(action_spec, TensorSpec) and isinstance(per_robot_action_spec(action_spec), OneHot)
            action_space = "one-hot" if is_onehot else "categorical"
        loss: SACLoss | DiscreteSACLoss = BCDiscreteSACLoss(
            action_space=action_space,
            num_actions=num_actions_from(action_spec),
            target_entropy_weight=target_entropy_weight,
            target_entropy=target_entropy,
            **common,
            **loss_kwargs,
        )
    else:
        spec = per_robot_action_spec(action_spec)
        loss = BCSACLoss(target_entropy=target_entropy, action_spec=spec, delay_actor=False, **common, **loss_kwargs)
    loss.make_value_estimator(gamma=gamma)
    return loss, ForeachSoftUpdate(loss, tau=tau)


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
) -> torch.optim.Adam:
    """One Adam with three parameter groups (actor, critics, temperature): one optimizer step per update.

    Works for ``SACLoss`` and ``DiscreteSACLoss`` (``actor_network_params``, ``qvalue_network_params``,
    ``log_alpha``); the alpha group is omitted when the temperature is fixed. ``weight_decay`` applies to
    the network groups only. ``fused=True``: the fused Adam kernel; otherwise the multi-tensor (foreach)
    implementation (torch's CPU default is a per-tensor Python loop).
    """
    groups = [
        {"params": list(loss.actor_network_params.flatten_keys().values()), "lr": lr if actor_lr is None else actor_lr},
        {
            "params": list(loss.qvalue_network_params.flatten_keys().values()),
            "lr": lr if critic_lr is None else critic_lr,
        },
    ]
    for g in groups:
        g["weight_decay"] = weight_decay
    log_alpha = getattr(loss, "log_alpha", None)
    if isinstance(log_alpha, nn.Parameter):
        groups.append({"params": [log_alpha], "lr": lr if alpha_lr is None else alpha_lr, "weight_decay": 0.0})
    return adam(groups, lr, eps=eps, fused=fused)


class SAC(Algorithm):
    """R-SAC / SAC (``algo.name`` ``rsac`` or ``sac``): continuous SAC, or discrete SAC on headings.

    The networks are residual-like or plain MLPs (``model.residual``); the loss is :func:`make_sac_loss`;
    expert pre-training is behaviour cloning of the actor (+ DAgger rounds) and Monte-Carlo regression of
    the critics; during RL a BC term on the expert rows (``algo.bc_weight``, TD3+BC scale) keeps the
    cloned behaviour. Shape contract: the actor reads ``observation [*B, D]`` and writes ``action``
    (``[*B, 2]`` in [-1, 1] or ``[*B]`` int64); the critics write ``state_action_value`` / ``action_value``.
    """

    def __init__(self, algo: DictConfig, model: DictConfig, obs_dim: int, action_spec: Any, num_headings: int) -> None:
        super().__init__(algo, model, obs_dim, action_spec, num_headings)
        net = dict(hidden=model.hidden, depth=model.depth, residual=model.residual, bearing_at=model.get("bearing_at"))
        self.continuous = self.action_mode == "continuous"
        self.actor = build_policy(self.meta())
        make_critic = make_sac_critic if self.continuous else make_discrete_critic
        critic = make_critic(obs_dim, action_spec, **net)
        self.loss, self.target_updater = make_sac_loss(
            self.actor,
            critic,
            action_spec,
            algo.gamma,
            tau=algo.target_update,
            alpha_init=algo.alpha_init,
            target_entropy=algo.target_entropy if algo.target_entropy == "auto" else float(algo.target_entropy),
            target_entropy_weight=algo.target_entropy_weight,
        )
        self.behaviour = self.actor

    def make_updater(self, with_demos: bool) -> Updater:
        a = self.cfg
        labelled = with_demos or a.bc_online  # expert rows, or online rows the expert labels (bc_online)
        self.loss.bc_weight = a.bc_weight if labelled else 0.0  # the BC term of the actor loss (sac_bc.py)
        keys = ["loss_actor", "loss_qvalue", "loss_alpha"] + (["loss_bc"] if self.loss.bc_weight > 0 else [])
        optimizer = make_optimizer(self.loss, a.lr, fused=a.fused)
        parallel = a.parallel_update and self.continuous and not a.compile  # discrete SAC steps in one thread
        return Updater(
            self.loss,
            optimizer,
            self.target_updater,
            loss_keys=keys,
            max_grad_norm=a.grad_clip,
            compile=a.compile,
            parallel=parallel,
        )

    def pretrain(
        self, demos: TensorDictBase, seed: int, relabel: Relabel | None = None, rounds: int = 0, round_steps: int = 0
    ) -> tuple[TensorDictBase, list[dict[str, float]]]:
        """BC of the actor (then ``rounds`` DAgger rounds of ``round_steps`` BC steps each, on demos grown by
        ``relabel``) and MC regression of the critics on the complete episodes (in a second thread, during
        BC, with ``algo.pretrain_parallel`` and no DAgger rounds; after them otherwise); targets start as
        copies."""
        a = self.cfg
        steps, bs, lr = a.pretrain_steps, a.pretrain_batch_size or a.batch_size, a.pretrain_lr or a.lr
        sup = dict(continuous=self.continuous, cosine=a.pretrain_cosine)
        rounds = rounds if relabel is not None else 0

        stop = threading.Event()  # one thread failed or was interrupted: the other ends at its next step
        threads = torch.get_num_threads()

        def critic(demos: TensorDictBase) -> list[float]:  # MC regression on the complete episodes
            torch.set_num_threads(threads)  # the run's intra-op threads (``threads``), in this thread too
            flat, g = demos.reshape(-1), mc_returns(demos, a.gamma).reshape(-1)
            keep = demos["episode_complete"].reshape(-1)
            return pretrain_critic(self.loss, flat[keep], g[keep], steps, bs, lr, seed=seed, stop=stop, **sup)

        # without DAgger rounds the critics' data is known now: they train on a second core while BC runs
        # (disjoint parameters and generators, so the same numbers as one after the other)
        pool = ThreadPoolExecutor(1, "pretrain-critic") if a.pretrain_parallel and not rounds else None
        qc_future = pool.submit(critic, demos) if pool is not None else None
        if qc_future is not None:
            qc_future.add_done_callback(lambda f: f.exception() is not None and stop.set())
        try:
            bc = pretrain_actor(self.loss, demos.reshape(-1), steps, bs, lr, seed=seed, stop=stop, **sup)
            logs: list[dict[str, float]] = []
            for r in range(rounds):
                demos = torch.cat([demos, relabel(self.actor, r)], 0)  # type: ignore[misc]
                bc = pretrain_actor(
                    self.loss, demos.reshape(-1), round_steps or steps, bs, lr, seed=seed + r + 1, **sup
                )
                logs.append({f"pretrain/dagger_{r}_bc_loss": bc[-1], "expert/frames": demos.numel()})
            qc = qc_future.result() if qc_future is not None else critic(demos)
        except BaseException:
            stop.set()
            raise
        finally:
            if pool is not None:
                pool.shutdown(wait=True)
        copy_targets(self.target_updater)  # target critics start as copies of the pre-trained critics
        logs.append({"pretrain/bc_loss": bc[-1], "pretrain/critic_loss": qc[-1]})
        return demos, logs
