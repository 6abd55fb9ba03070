"""Continuous (R-)SAC's gradient step on two cores: the critics' half and the actor's half in two threads.

One update of :class:`~rsac_rl.algorithms.sac_bc.BCSACLoss` (TorchRL's ``SACLoss`` v2 plus the BC term) on a
sample ``[B]``, split into the loss' own two halves::

    main thread, in SACLoss.forward's order of random draws:
        a' ~ pi(.|s')  without grad            (BCSACLoss.draw_next, for the critics' target)
        a  ~ pi(.|s)   reparametrised          (BCSACLoss.draw, the actor loss' draw)
    then at the same time:
        worker: BCSACLoss.critic_terms: y = r + gamma^k (1 - term) min_i (Q'_i(s', a') - alpha log pi(a'|s')),
                loss_qvalue = reduce(w * sum_i (Q_i(s, a_D) - y)^2);  loss_qvalue.backward()
        main:   BCSACLoss.actor_terms: loss_actor = reduce(w * (alpha log pi(a|s) - min_i Q_i(s, a))) (critics
                detached), loss_bc, loss_alpha;  (loss_actor + loss_alpha + loss_bc).backward()

The two graphs share no parameter (the actor's half sees the critics' weights detached, the target is
computed without grad, the temperature enters both as a constant), so every parameter gets the gradient
``sum(losses).backward()`` gives it, bit for bit, and the random numbers are drawn in the same order: the same
numbers as :meth:`BCSACLoss.forward` + one backward (``tests/test_agents.py``). Both halves are pure functions of
the parameters (the critics run on the stacked parameters, no module state is swapped), so the threads share
no module object. TorchRL's ops release the GIL, so the halves overlap on two cores; the Python around them
does not.
"""

from __future__ import annotations

from collections.abc import Collection
from concurrent.futures import Executor, wait
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase

from rsac_rl import torchrl_compat as compat
from rsac_rl.algorithms.sac_bc import BCSACLoss
from rsac_rl.algorithms.updater import sum_terms

__all__ = ["check_parallel_loss", "parallel_forward_backward"]


def check_parallel_loss(loss: Any) -> None:
    """Raise ``ValueError`` unless ``loss`` is a continuous :class:`BCSACLoss` this split computes exactly."""
    if not isinstance(loss, BCSACLoss):
        raise ValueError(f"algo.parallel_update needs continuous (R-)SAC's loss, not {type(loss).__name__}")
    if loss.reduction == "none":
        raise ValueError("algo.parallel_update needs a reduced loss (reduction 'mean' or 'sum')")
    if loss.vmap_randomness != "error":  # random critics would draw in the worker, beside the main thread
        raise ValueError("algo.parallel_update needs critics without random modules (dropout, noisy layers)")


def _critic_half(
    loss: BCSACLoss, td: TensorDictBase, next_action: torch.Tensor, next_log_prob: torch.Tensor, alpha: torch.Tensor,
    backward: bool,
) -> tuple[torch.Tensor, torch.Tensor]:  # fmt: skip
    """:meth:`BCSACLoss.critic_terms`, then (``backward``) its backward: ``(loss_qvalue, td_error [B])``."""
    loss_q, td_error = loss.critic_terms(td, next_action, next_log_prob, alpha)
    if backward:
        loss_q.backward()
    return loss_q.detach(), td_error


def _actor_half(
    loss: BCSACLoss, td: TensorDictBase, draw: tuple[Any, torch.Tensor, torch.Tensor], alpha: torch.Tensor,
    loss_keys: Collection[str],
) -> dict[str, torch.Tensor]:  # fmt: skip
    """:meth:`BCSACLoss.actor_terms`, then the backward of those of them in ``loss_keys`` (detached terms)."""
    terms = loss.actor_terms(td, *draw, alpha)
    summed = [terms[k] for k in ("loss_actor", "loss_alpha", "loss_bc") if k in terms and k in loss_keys]
    if summed:
        sum_terms(summed).backward()
    return {k: v.detach() for k, v in terms.items()}


def parallel_forward_backward(
    loss: BCSACLoss, td: TensorDictBase, pool: Executor, loss_keys: Collection[str]
) -> TensorDictBase:
    """Forward and backward of ``loss`` on ``td [B]`` with the critics' half on ``pool`` (one worker thread):
    gradients accumulate into the parameters as ``sum(out[k] for k in loss_keys).backward()`` would (``out =
    loss(td)``), ``td["td_error"]`` is written, and the returned TensorDict holds ``out``'s entries (detached).
    If either half raises, both have ended when the exception (the actor half's first) comes out."""
    alpha = compat.loss_alpha(loss)  # read once: both halves use the same value (it clamps log_alpha in place)
    next_action, next_log_prob = loss.draw_next(td)
    draw = loss.draw(td)
    critic_future = pool.submit(_critic_half, loss, td, next_action, next_log_prob, alpha, "loss_qvalue" in loss_keys)
    try:
        terms = _actor_half(loss, td, draw, alpha, loss_keys)
    except BaseException:
        wait([critic_future])  # the worker is done with the parameters before the caller sees the error
        raise
    loss_q, td_error = critic_future.result()
    td.set(loss.tensor_keys.priority, td_error)
    out: TensorDict = loss.output(loss_q, terms, alpha)
    return out
