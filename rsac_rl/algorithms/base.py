"""The Algorithm interface: what the Trainer needs from a learning algorithm, and nothing else.

An algorithm owns its networks and TorchRL loss, and answers for (BenchMARL's ``Algorithm`` and TorchRL's
sota ``make_*`` factories, as one object)::

    actor            evaluation policy (observation -> action), saved as ``actor`` in every checkpoint
    behaviour        collection policy the Collector runs (the actor, or epsilon-greedy around it)
    loss             the TorchRL LossModule (networks, target networks, temperature), saved as ``loss``
    make_updater()   one gradient step: objective (loss, optionally + BC term), Adam, clipping, target update
    priority(err)    per-sample |TD error| [B] for the prioritized replay, from what the loss wrote
    on_batch(n)      per-collected-batch hook (epsilon annealing), returns metrics to log
    pretrain(demos)  supervised pre-training on expert demonstrations (the paper's Section 3.2)

R-SAC, plain SAC and every ablation are one implementation (:class:`~rsac_rl.algorithms.sac.SAC`) that
differs by config keys only; DQN and D3QN are :class:`~rsac_rl.algorithms.dqn.DQN`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.objectives import LossModule

from rsac_rl.algorithms.updater import Updater
from rsac_rl.models.policy import policy_meta

__all__ = ["Algorithm", "Relabel"]

#: DAgger relabelling: ``relabel(behaviour, round) -> demos [N, T]`` (the behaviour acts, the expert labels).
Relabel = Callable[[TensorDictModuleBase, int], TensorDictBase]


class Algorithm(ABC):
    """One learning algorithm on the shared training graph.

    Args:
        algo: the ``algo`` config group (typed: :class:`~rsac_rl.configs.SACConfig` / ``DQNConfig``).
        model: the ``model`` config group (``residual``, ``hidden``, ``depth``).
        obs_dim: observation size ``D`` of the env (``observation [*B, D]``).
        action_spec: the env's per-robot action spec (``Bounded [2]`` or ``Categorical(n)``).
        num_headings: the env's number of discrete headings (recorded in ``policy_meta``).

    Subclasses build ``actor``, ``behaviour``, ``loss`` and ``target_updater`` in ``__init__``.
    """

    actor: TensorDictModuleBase
    behaviour: TensorDictModuleBase
    loss: LossModule
    target_updater: Any

    def __init__(self, algo: DictConfig, model: DictConfig, obs_dim: int, action_spec: Any, num_headings: int) -> None:
        self.cfg = algo
        self.model_cfg = model
        self.obs_dim = obs_dim
        self.action_spec = action_spec
        self.num_headings = num_headings
        self.action_mode = "discrete" if action_spec.dtype == torch.int64 else "continuous"

    @property
    def name(self) -> str:
        """``algo.name`` (``rsac``, ``sac``, ``dqn``, ``d3qn``)."""
        return str(self.cfg.name)

    def meta(self) -> dict[str, Any]:
        """The ``policy_meta`` of every checkpoint: what :func:`rsac_rl.models.policy.build_policy` needs."""
        dueling = bool(self.cfg.get("dueling", False))
        model = {k: self.model_cfg[k] for k in ("residual", "hidden", "depth")}
        if self.model_cfg.get("bearing_at") is not None:  # model.target_bearing, resolved by the trainer
            model["bearing_at"] = int(self.model_cfg.bearing_at)
        return policy_meta(self.obs_dim, self.action_mode, self.num_headings, model, algo=self.name, dueling=dueling)

    @abstractmethod
    def make_updater(self, with_demos: bool) -> Updater:
        """The learner step (objective, optimizer, clipping, target update); ``with_demos``: expert rows are
        in the batches (SAC then adds its BC term)."""

    def priority(self, td_error: torch.Tensor) -> torch.Tensor:
        """Per-sample ``|TD error|`` ``[B]`` from the ``td_error`` the loss wrote into the sample."""
        return td_error

    def on_batch(self, frames: int) -> dict[str, float]:
        """Called after each collected batch of ``frames`` robot-steps; returns metrics to log."""
        return {}

    @abstractmethod
    def pretrain(self, demos: TensorDictBase, seed: int, relabel: Relabel | None) -> tuple[TensorDictBase, dict]:
        """Supervised pre-training on expert demos ``[N, T]``; returns the demos (grown by DAgger rounds, if
        any, through ``relabel``) and the metrics to log. The target networks start as copies afterwards."""

    def extra_state(self) -> dict[str, Any]:
        """State outside ``loss`` that a checkpoint must hold (e.g. the current epsilon)."""
        return {}

    def load_extra_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`extra_state` (``state``: a checkpoint or ``state.pt`` dict)."""
        del state  # nothing beyond ``loss`` by default

    def to(self, device: str | torch.device) -> Algorithm:
        """Move the loss (and with it every network) to ``device``."""
        self.loss.to(device)
        return self
