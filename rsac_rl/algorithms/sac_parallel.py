"""Continuous (R-)SAC's gradient step on two cores: the critics' half and the actor's half in two threads.

One update of :class:`~rsac_rl.algorithms.sac_bc.BCSACLoss` (TorchRL's ``SACLoss`` v2 plus the BC term) on a
sample ``[B]``, split as::

    main thread, in SACLoss.forward's order of random draws:
        a' ~ pi(.|s')  without grad            (qvalue_v2_loss' draw, for the critics' target)
        a  ~ pi(.|s)   reparametrised          (actor_loss' draw)
    then at the same time:
        worker: y = value_estimate(min_i Q'_i(s', a') - alpha log pi(a'|s'))       (target critics, no grad)
                loss_qvalue = reduce(w * sum_i (Q_i(s, a_D) - y)^2);  loss_qvalue.backward()
        main:   loss_actor = reduce(w * (alpha log pi(a|s) - min_i Q_i(s, a)))  (critics detached)
                loss_bc, loss_alpha;  (loss_actor + loss_alpha + loss_bc).backward()

The two graphs share no parameter (the actor's half sees the critics' weights detached, the target is
computed without grad, the temperature enters both as a constant), so every parameter gets the gradient
``sum(losses).backward()`` gives it, bit for bit, and the random numbers are drawn in the same order: the same
numbers as :meth:`BCSACLoss.forward` + one backward (``tests/test_agents.py``). The actor's half evaluates the
critics on a structural copy of the critic module: TorchRL swaps the parameters into the module for each call
(``to_module``), which two threads must not do on one module object. TorchRL's ops release the GIL, so the
halves overlap on two cores; the Python around them does not.
"""

from __future__ import annotations

import copy
from collections.abc import Collection
from concurrent.futures import Executor, wait
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives.sac import compute_rsample_log_prob
from torchrl.objectives.utils import _vmap_func, distance_loss

from rsac_rl.algorithms.sac_bc import BCSACLoss
from rsac_rl.algorithms.updater import sum_terms

__all__ = ["check_parallel_loss", "parallel_forward_backward"]


def check_parallel_loss(loss: Any) -> None:
    """Raise ``ValueError`` unless ``loss`` is a continuous :class:`BCSACLoss` this split computes exactly."""
    if not isinstance(loss, BCSACLoss):
        raise ValueError(f"algo.parallel_update needs continuous (R-)SAC's loss, not {type(loss).__name__}")
    if loss._version != 2 or loss.skip_done_states:
        raise ValueError("algo.parallel_update supports SACLoss v2 without skip_done_states")
    if loss.reduction == "none":
        raise ValueError("algo.parallel_update needs a reduced loss (reduction 'mean' or 'sum')")
    if loss.vmap_randomness != "error":  # random critics would draw in the worker, beside the main thread
        raise ValueError("algo.parallel_update needs critics without random modules (dropout, noisy layers)")


def _actor_side_critics(loss: BCSACLoss) -> Any:
    """The critics' vmapped call over a copy of the critic module (kept out of the module's state_dict)."""
    fn = loss.__dict__.get("_actor_side_critics")
    if fn is None:
        with loss.qvalue_network_params.detach()[0].to_module(loss.qvalue_network):  # plain tensors, not vmap's
            module = copy.deepcopy(loss.qvalue_network)
        fn = _vmap_func(module, (None, 0), randomness=loss.vmap_randomness, pseudo_vmap=loss.deactivate_vmap)
        loss.__dict__["_actor_side_critics"] = fn  # not a submodule: checkpoints keep their keys
    return fn


def _draw_actions(loss: BCSACLoss, td: TensorDictBase) -> tuple[TensorDictBase, Any, torch.Tensor, torch.Tensor]:
    """Both of SACLoss' random draws, in its order: ``(next_td with a', dist(s), a, log pi(a|s))``."""
    keys = loss.tensor_keys
    with set_exploration_type(ExplorationType.RANDOM):
        with torch.no_grad(), loss.actor_network_params.to_module(loss.actor_network, preserve_module_state=False):
            next_td = td.get("next").copy()
            next_action, next_log_prob = compute_rsample_log_prob(loss.actor_network.get_dist(next_td))
            next_td.set(keys.action, next_action)
            next_td.set("_next_log_prob", next_log_prob)
        with loss.actor_network_params.to_module(loss.actor_network, preserve_module_state=False):
            dist = loss.actor_network.get_dist(td)
            action, log_prob = compute_rsample_log_prob(dist)
    return next_td, dist, action, log_prob


def _critic_half(
    loss: BCSACLoss, td: TensorDictBase, next_td: TensorDictBase, alpha: torch.Tensor, backward: bool
) -> tuple[torch.Tensor, torch.Tensor]:
    """``SACLoss.qvalue_v2_loss`` on the drawn ``a'``, then (``backward``) its backward:
    ``(loss_qvalue, td_error [B])``."""
    keys = loss.tensor_keys
    weights = loss._maybe_get_priority_weight(td)
    with torch.no_grad():
        target_td = td.clone(False)
        next_log_prob = next_td.get("_next_log_prob")
        q_next = loss._vmap_qnetworkN0(next_td.exclude("_next_log_prob"), loss.target_qvalue_network_params)
        q_next = q_next.get(keys.state_action_value)
        if q_next.shape[-len(next_log_prob.shape) :] != next_log_prob.shape:
            next_log_prob = next_log_prob.unsqueeze(-1)
        target_td.set(("next", loss.value_estimator.tensor_keys.value), (q_next - alpha * next_log_prob).min(0)[0])
        target = loss.value_estimator.value_estimate(target_td).squeeze(-1)
    pred = loss._vmap_qnetworkN0(td.select(*loss.qvalue_network.in_keys, strict=False), loss.qvalue_network_params)
    pred = pred.get(keys.state_action_value).squeeze(-1)
    loss_q = distance_loss(pred, target.expand_as(pred), loss_function=loss.loss_function).sum(0)
    loss_q = loss._reduce_loss(loss_q, tensordict=td, weights=weights)
    if backward:
        loss_q.backward()
    return loss_q.detach(), (pred.detach() - target).abs().max(0)[0]


def _actor_half(
    loss: BCSACLoss,
    critics: Any,
    td: TensorDictBase,
    dist: Any,
    action: torch.Tensor,
    log_prob: torch.Tensor,
    alpha: torch.Tensor,
    loss_keys: Collection[str],
) -> dict[str, torch.Tensor]:
    """``BCSACLoss.actor_loss`` and the temperature loss on the drawn ``a``, then the backward of those of them
    in ``loss_keys``."""
    keys = loss.tensor_keys
    weights = loss._maybe_get_priority_weight(td)
    td_q = td.select(*loss.qvalue_network.in_keys, strict=False)
    td_q.set(keys.action, action)
    td_q = critics(td_q, loss._cached_detached_qvalue_params)
    min_q = td_q.get(keys.state_action_value).min(0)[0].squeeze(-1)
    if loss._wants_bc(td):
        loss._bc_term((dist.deterministic_sample - td.get("expert_action")).pow(2).sum(-1), min_q, td)
    loss_actor = loss._reduce_loss(alpha * log_prob - min_q, tensordict=td, weights=weights)
    loss_alpha = loss._reduce_loss(loss._alpha_loss(log_prob=log_prob.detach()), tensordict=td, weights=weights)
    out = {"loss_actor": loss_actor, "loss_alpha": loss_alpha}
    if loss._bc is not None:
        out["loss_bc"], loss._bc = loss._bc, None
    summed = [out[k] for k in ("loss_actor", "loss_alpha", "loss_bc") if k in out and k in loss_keys]
    if summed:
        sum_terms(summed).backward()
    out = {k: v.detach() for k, v in out.items()}
    out["entropy"] = -log_prob.detach().mean()
    return out


def parallel_forward_backward(
    loss: BCSACLoss, td: TensorDictBase, pool: Executor, loss_keys: Collection[str]
) -> TensorDictBase:
    """Forward and backward of ``loss`` on ``td [B]`` with the critics' half on ``pool`` (one worker thread):
    gradients accumulate into the parameters as ``sum(out[k] for k in loss_keys).backward()`` would (``out =
    loss(td)``), ``td["td_error"]`` is written, and the returned TensorDict holds ``out``'s entries (detached).
    If either half raises, both have ended when the exception (the actor half's first) comes out."""
    alpha = loss._alpha  # read once: both halves use the same value (it clamps log_alpha in place)
    critics = _actor_side_critics(loss)  # made (on the first call) before the worker uses the critic module
    next_td, dist, action, log_prob = _draw_actions(loss, td)
    critic_future = pool.submit(_critic_half, loss, td, next_td, alpha, "loss_qvalue" in loss_keys)
    try:
        out = _actor_half(loss, critics, td, dist, action, log_prob, alpha, loss_keys)
    except BaseException:
        wait([critic_future])  # the worker is done with the parameters before the caller sees the error
        raise
    loss_q, td_error = critic_future.result()
    td.set(loss.tensor_keys.priority, td_error)
    out.update(loss_qvalue=loss_q, alpha=alpha)
    return TensorDict(out, batch_size=[])
