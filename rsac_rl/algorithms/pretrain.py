"""Offline expert experience for SAC (the paper's §3.2): behaviour cloning of the actor, Monte-Carlo
regression of the critics (the BC term that keeps the cloned behaviour during RL is in ``sac_bc.py``).

A cloned actor with a randomly initialised critic collapses once RL starts (IBRL, Cal-QL): the critics are
pre-trained too, on the discounted returns of the demonstrations, and the target critics start as copies.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from torch import nn

from rsac_rl.algorithms.sac_bc import SACLosses
from rsac_rl.algorithms.updater import adam
from rsac_rl.progress import progress_bar

log = logging.getLogger(__name__)


def bc_loss(loss: SACLosses, td: TensorDictBase, continuous: bool) -> torch.Tensor:
    """Per-sample behaviour-cloning loss ``[B]`` of ``loss``'s actor against ``td["expert_action"]``.

    Continuous: squared error of the deterministic action (``tanh`` of the mean) to the expert action;
    discrete: cross-entropy of the action logits with the expert heading.
    """
    dist = loss._policy(td)  # the actor on plain tensors (BCSACLoss / BCDiscreteSACLoss): get_dist's numbers
    target = td.get("expert_action")
    if continuous:
        return (dist.deterministic_sample - target).pow(2).sum(-1)
    logits = dist.logits
    return nn.functional.cross_entropy(
        logits.reshape(-1, logits.shape[-1]), target.reshape(-1).long(), reduction="none"
    )


def fit_supervised(
    params: list[torch.Tensor],
    objective: Callable[[torch.Tensor], torch.Tensor],
    num_rows: int,
    steps: int,
    batch_size: int,
    lr: float,
    seed: int,
    desc: str,
    progress: bool = True,
    max_grad_norm: float | None = None,
    cosine: bool = False,
    stop: threading.Event | None = None,
) -> list[float]:
    """``steps`` Adam steps on ``objective(idx)``, ``idx`` ``[batch_size]`` rows drawn uniformly from
    ``num_rows`` with a generator seeded by ``seed`` (optionally clipping the gradient norm; ``cosine``:
    the learning rate decays from ``lr`` to 0 on a cosine). Returns the per-step losses. The one loop behind
    every expert pre-training (BC, MC critic, DQN margin). ``stop`` (set by another thread) ends it early."""
    opt = adam(params, lr)  # multi-tensor Adam: the same numbers as torch's per-tensor loop, faster
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, max(steps, 1)) if cosine else None
    g = torch.Generator().manual_seed(seed)
    history: list[float] = []
    for _ in progress_bar(range(steps), desc=desc, enabled=progress):
        if stop is not None and stop.is_set():
            break
        val = objective(torch.randint(0, num_rows, (batch_size,), generator=g))
        opt.zero_grad(set_to_none=True)
        val.backward()
        if max_grad_norm is not None:
            nn.utils.clip_grad_norm_(params, max_grad_norm)
        opt.step()
        if sched is not None:
            sched.step()
        history.append(float(val.detach()))
    return history


def pretrain_actor(
    loss: SACLosses,
    demos: TensorDictBase,
    steps: int,
    batch_size: int,
    lr: float,
    continuous: bool,
    seed: int = 0,
    progress: bool = True,
    cosine: bool = False,
    stop: threading.Event | None = None,
) -> list[float]:
    """Behaviour cloning: ``steps`` Adam steps on :func:`bc_loss` over flat demos ``[M]``. Returns losses
    (``stop``: see :func:`fit_supervised`)."""
    params = list(loss.actor_network_params.flatten_keys().values())
    demos = demos.select(*loss.actor_network.in_keys, "expert_action")  # index only what BC reads

    def objective(idx: torch.Tensor) -> torch.Tensor:
        return bc_loss(loss, demos[idx], continuous).mean()

    return fit_supervised(
        params,
        objective,
        demos.shape[0],
        steps,
        batch_size,
        lr,
        seed,
        "pretrain actor (BC)",
        progress,
        cosine=cosine,
        stop=stop,
    )


def _q_all(loss: SACLosses, td: TensorDictBase, continuous: bool) -> torch.Tensor:
    """Every critic's value ``[n_q, B]`` of the action in ``td`` (one stacked pass: the vmapped critics' numbers)."""
    q = loss.critics(loss.critic_params(), td)
    if continuous:
        return q.squeeze(-1)
    idx = td.get("action").long().reshape(1, -1, 1).expand(q.shape[0], -1, 1)
    return q.gather(-1, idx).squeeze(-1)


def pretrain_critic(
    loss: SACLosses,
    demos: TensorDictBase,
    returns: torch.Tensor,
    steps: int,
    batch_size: int,
    lr: float,
    continuous: bool,
    seed: int = 0,
    progress: bool = True,
    cosine: bool = False,
    stop: threading.Event | None = None,
) -> list[float]:
    """Regress every critic's ``Q(s, a)`` on the Monte-Carlo ``returns`` ``[M]`` of flat demos ``[M]``
    (``stop``: see :func:`fit_supervised`)."""
    params = list(loss.qvalue_network_params.flatten_keys().values())
    demos = demos.select(*loss.qvalue_network.in_keys, "action", strict=False)  # index only what Q reads

    def objective(idx: torch.Tensor) -> torch.Tensor:  # the mean over critics of each critic's MSE
        batch, g = demos[idx], returns[idx]
        return (_q_all(loss, batch, continuous) - g).pow(2).mean()

    return fit_supervised(
        params,
        objective,
        demos.shape[0],
        steps,
        batch_size,
        lr,
        seed + 1,
        "pretrain critic (MC)",
        progress,
        cosine=cosine,
        stop=stop,
    )
