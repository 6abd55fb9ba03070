"""Every private attribute and behaviour of TorchRL / tensordict (and one of torch) that ``rsac_rl`` relies on,
behind small named functions: the rest of the package calls these, never ``obj._name`` of a library object.

Why each is needed:

- **SAC losses** (``algorithms/sac_bc.py``, ``sac_parallel.py``): the plain-tensor SAC forward reproduces
  ``SACLoss.forward`` bit for bit, so it reuses the loss' own pieces: the clamped temperature (``_alpha``), the
  temperature loss (``_alpha_loss``), the prioritized-replay weights (``_maybe_get_priority_weight``), the
  reduction (``_reduce_loss``), the loss version (``_version``) and the reparametrised draw
  (``torchrl.objectives.sac.compute_rsample_log_prob``).
- **Target updates** (``algorithms/updater.py``): the foreach soft update reads ``SoftUpdate``'s source and
  target parameters (``_target_names``, ``_sources``, ``_targets``) and steps them with ``torch._foreach_lerp_``.
- **Resume mid-episode** (``training/rollout_state.py``): the collector's carrier (``_carrier``) and trajectory
  counter (``_traj_pool``), the replay buffer's transforms (``_transform``) and the n-step transform's
  held-back steps (``MultiStepTransform._buffer``).
- **The env's fast step** (``envs/field_env.py``): ``EnvBase``'s ``_simple_done``, ``_post_step_mdp_hooks``,
  ``_step_mdp`` and the ``__dict__`` flags of its compiled and native-autoreset paths; tensordict's unchecked
  ``_get_str`` / ``_set_str`` / ``TensorDict._new_unsafe``.

``tests/test_torchrl_contract.py`` checks each of them against the installed releases and fails naming the
versions (:func:`versions`) and what changed. Checked with torchrl 0.14.1, tensordict 0.14.3, torch 2.14.1.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torch import Tensor
from torchrl.envs.transforms import MultiStepTransform

__all__ = [
    "alpha_loss",
    "collector_carrier",
    "env_has_post_step_hooks",
    "env_simple_done",
    "env_step_mdp",
    "env_takes_special_step_path",
    "foreach_lerp_",
    "load_traj_pool_state",
    "loss_alpha",
    "multistep_buffer",
    "multistep_transform",
    "new_tensordict_unchecked",
    "priority_weight",
    "reduce_loss",
    "rsample_log_prob",
    "sac_version",
    "set_multistep_buffer",
    "soft_update_pairs",
    "td_get_str",
    "td_set_str_unchecked",
    "traj_pool_state",
    "versions",
]


def versions() -> str:
    """``"torch X, torchrl Y, tensordict Z"``: the installed releases (for messages)."""
    import tensordict
    import torchrl

    return f"torch {torch.__version__}, torchrl {torchrl.__version__}, tensordict {tensordict.__version__}"


# ----------------------------------------------------------------------------------- losses (SACLoss & co.)
def sac_version(loss: Any) -> int:
    """``SACLoss``' version: 1 with a value network, 2 without."""
    return int(loss._version)


def loss_alpha(loss: Any) -> Tensor:
    """The temperature ``exp(log_alpha)`` (clamped in place to its bounds when it has them), detached."""
    return loss._alpha


def alpha_loss(loss: Any, log_prob: Tensor) -> Tensor:
    """The per-row temperature loss ``-log_alpha * (log_prob + target_entropy)`` (zeros without a target
    entropy)."""
    return loss._alpha_loss(log_prob)


def priority_weight(loss: Any, td: TensorDictBase) -> Tensor | None:
    """The importance weights of a prioritized sample (``td["priority_weight"]``), None when the loss
    does not use them (no such entry, or ``use_prioritized_weights`` off)."""
    return loss._maybe_get_priority_weight(td)


def reduce_loss(loss: Any, value: Tensor, td: TensorDictBase, weights: Tensor | None) -> Tensor:
    """``value`` reduced as the loss reduces its terms (``reduction``; with weights, ``"mean"`` is
    ``sum(w * l) / sum(w)``)."""
    return loss._reduce_loss(value, tensordict=td, weights=weights)


def rsample_log_prob(dist: Any) -> tuple[Tensor, Tensor]:
    """``(a, log pi(a))``: the reparametrised draw ``SACLoss`` makes from the actor's distribution."""
    from torchrl.objectives.sac import compute_rsample_log_prob  # imported on first use: envs import this module

    return compute_rsample_log_prob(dist)


# ----------------------------------------------------------------------------------- target networks
def soft_update_pairs(updater: Any) -> tuple[list[Tensor], list[Tensor]]:
    """``(sources, targets)``: the ``.data`` of every online parameter and of its target, in the order of
    ``SoftUpdate.step``'s loop (the loss' target attributes are read first, as ``step`` does).

    Raises:
        RuntimeError: a target parameter is part of a graph (``SoftUpdate``'s own check).
    """
    for name in updater._target_names:
        getattr(updater.loss_module, name)
    sources, targets = [], []
    for key, source in updater._sources.items(True, True):
        target = updater._targets.get(f"target_{key}" if isinstance(key, str) else (f"target_{key[0]}", *key[1:]))
        if target.requires_grad:
            raise RuntimeError("the target parameter is part of a graph.")
        sources.append(source.data)
        targets.append(target.data)
    return sources, targets


def foreach_lerp_(targets: Sequence[Tensor], sources: Sequence[Tensor], weight: float) -> None:
    """``t += weight * (s - t)`` for every pair, as one multi-tensor op (``torch._foreach_lerp_``)."""
    torch._foreach_lerp_(list(targets), list(sources), weight)


# ----------------------------------------------------------------------------------- collector and replay
def collector_carrier(collector: Any) -> TensorDictBase:
    """The single-process collector's carrier: the TensorDict the next step starts from (current
    observations, transform states such as episode reward sums, ``is_init``, trajectory ids)."""
    return collector._carrier


def traj_pool_state(collector: Any) -> dict[str, Any] | None:
    """The collector's trajectory-id counter as a state dict (None when it tracks no trajectory ids)."""
    return collector._traj_pool.state_dict() if getattr(collector, "track_traj_ids", False) else None


def load_traj_pool_state(collector: Any, state: dict[str, Any] | None) -> None:
    """Put back :func:`traj_pool_state`'s counter (nothing when either side tracks no trajectory ids)."""
    if state is not None and getattr(collector, "track_traj_ids", False):
        collector._traj_pool.load_state_dict(state)


def multistep_transform(replay: Any) -> MultiStepTransform | None:
    """The replay buffer's :class:`MultiStepTransform` (its transforms searched in order), or None."""
    transform = getattr(replay, "_transform", None)
    for t in transform if transform is not None else ():
        if isinstance(t, MultiStepTransform):
            return t
    return None


def multistep_buffer(transform: MultiStepTransform) -> TensorDictBase | None:
    """The last ``n_steps`` steps the n-step transform holds back until the next ``extend`` (None before
    the first)."""
    return transform._buffer


def set_multistep_buffer(transform: MultiStepTransform, buffer: TensorDictBase | None) -> None:
    """Replace what the n-step transform holds back (:func:`multistep_buffer`)."""
    transform._buffer = buffer


# ----------------------------------------------------------------------------------- env and TensorDict fast paths
def env_simple_done(env: Any) -> bool:
    """Whether the env's done spec is exactly ``done`` + ``terminated`` (+ ``truncated``) at the root."""
    return bool(env._simple_done)


def env_has_post_step_hooks(env: Any) -> bool:
    """Whether ``EnvBase.step_and_maybe_reset`` runs post-step-MDP hooks (a transform that registered some)."""
    return env._post_step_mdp_hooks is not None


def env_takes_special_step_path(env: Any) -> bool:
    """Whether ``EnvBase.step_and_maybe_reset`` takes one of its own paths: a compiled step
    (``__dict__["_compiled_step_and_maybe_reset"]``) or the native auto-reset (``_torchrl_native_autoreset``)."""
    d = env.__dict__
    return bool(d.get("_torchrl_native_autoreset", False)) or "_compiled_step_and_maybe_reset" in d


def env_step_mdp(env: Any, tensordict: TensorDictBase) -> TensorDictBase:
    """The env's cached ``step_mdp``: the root of the next step (``"next"``'s entries moved up)."""
    return env._step_mdp(tensordict)


def td_get_str(td: TensorDictBase, key: str, default: Any = None) -> Any:
    """``td.get(key, default)`` for a plain string key, without key parsing."""
    return td._get_str(key, default)


def td_set_str_unchecked(td: TensorDictBase, key: str, value: Tensor) -> None:
    """``td.set(key, value)`` for a plain string key, without the batch-size check (``value`` is known to
    fit), never in place."""
    td._set_str(key, value, validated=True, inplace=False, non_blocking=False)


def new_tensordict_unchecked(source: dict[str, Tensor], batch_size: torch.Size, device: Any) -> TensorDict:
    """``TensorDict(source, batch_size, device)`` without checking the shapes (they are known to fit)."""
    return TensorDict._new_unsafe(source, batch_size=batch_size, device=device)
