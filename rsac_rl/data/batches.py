"""Learner batches: online replay rows and expert rows drawn together (RLPD-style mixing), and the
priorities of the online rows written back after the update."""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import PrioritizedSampler, TensorDictReplayBuffer

__all__ = ["LOSS_KEYS", "MixedBatches", "with_expert_flag"]

#: The entries a learner batch needs (online and expert rows are concatenated on these).
LOSS_KEYS = (
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
    ("next", "truncated"),
)


def with_expert_flag(td: TensorDictBase, flag: bool, action_like: torch.Tensor | None = None) -> TensorDictBase:
    """Add ``is_expert`` ``[B]`` and, for online rows, an ``expert_action`` placeholder (so online and
    expert batches concatenate)."""
    td.set("is_expert", torch.full(td.batch_size, flag, dtype=torch.bool))
    if not flag and "expert_action" not in td.keys():
        td.set("expert_action", torch.zeros_like(td.get("action") if action_like is None else action_like))
    return td


class MixedBatches:
    """Batches of ``batch_size`` rows: ``round(batch_size * expert_ratio)`` from the expert buffer (when
    there is one) and the rest from the online replay.

    Shape contract: :meth:`sample` returns a flat TensorDict ``[B]`` with :data:`LOSS_KEYS`, ``is_expert``
    ``[B]`` bool, ``expert_action`` (zeros on online rows), ``steps_to_next_obs`` (n-step replay) and
    ``priority_weight`` ``[B]`` (prioritized replay; 1 on expert rows). Online rows come first.
    """

    def __init__(
        self,
        replay: TensorDictReplayBuffer,
        demos: TensorDictReplayBuffer | None,
        batch_size: int,
        expert_ratio: float,
        device: str | torch.device = "cpu",
    ) -> None:
        self.replay, self.demos = replay, demos
        self.n_demo = int(round(batch_size * expert_ratio)) if demos is not None else 0
        self.n_online = batch_size - self.n_demo
        self.device = torch.device(device)
        self._online: TensorDictBase | None = None

    def ready(self) -> bool:
        """Whether the online replay holds enough rows for a batch."""
        return len(self.replay) >= self.n_online

    def sample(self) -> TensorDict:
        """One learner batch (see the class docstring)."""
        parts, online = [], None
        if self.n_online:
            online = self.replay.sample(self.n_online)
            keys = [*LOSS_KEYS, *(k for k in ("steps_to_next_obs", "priority_weight") if k in online.keys())]
            parts.append(with_expert_flag(online.select(*keys), False))
        if self.n_demo:
            demo = self.demos.sample(self.n_demo)
            keys = [*LOSS_KEYS, "expert_action", *(k for k in ("steps_to_next_obs",) if k in demo.keys())]
            demo = with_expert_flag(demo.select(*keys), True)
            if online is not None and "priority_weight" in online.keys():
                demo.set("priority_weight", torch.ones(demo.batch_size))
            parts.append(demo)
        self._online = online
        batch = torch.cat(parts, 0)
        return batch if self.device.type == "cpu" else batch.to(self.device)

    def update_priorities(self, batch: TensorDictBase, priority: Callable[[torch.Tensor], torch.Tensor]) -> None:
        """Write ``priority(batch["td_error"])`` of the online rows of the last :meth:`sample` back into the
        replay (no-op for a uniform replay)."""
        online = self._online
        if online is None or not isinstance(self.replay.sampler, PrioritizedSampler):
            return
        err = batch.get("td_error")[: self.n_online].detach().cpu()
        online.set("td_error", priority(err))
        self.replay.update_tensordict_priority(online)
