"""Learner batches: online replay rows and expert rows drawn together (RLPD-style mixing), and the
priorities of the online rows written back after the update."""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import PrioritizedSampler, TensorDictReplayBuffer

__all__ = ["LABEL_KEYS", "LOSS_KEYS", "MixedBatches", "with_expert_flag"]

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
#: The expert's labels an online row may carry (``algo.bc_online``): stored beside :data:`LOSS_KEYS`.
LABEL_KEYS = ("expert_action", "bc_label")


def with_expert_flag(td: TensorDictBase, flag: bool) -> TensorDictBase:
    """Add ``is_expert`` ``[B]``, ``bc_label`` ``[B]`` (rows the BC term covers: expert rows, and online rows
    the expert labelled with ``algo.bc_online``) and, for unlabelled online rows, an ``expert_action``
    placeholder (so online and expert batches concatenate)."""
    td.set("is_expert", torch.full(td.batch_size, flag, dtype=torch.bool))
    if "bc_label" not in td.keys():
        td.set("bc_label", torch.full(td.batch_size, flag, dtype=torch.bool))
    if not flag and "expert_action" not in td.keys():
        td.set("expert_action", torch.zeros_like(td.get("action")))
    return td


class MixedBatches:
    """Learner batches of ``batch_size`` rows: ``round(batch_size * expert_ratio)`` from the expert buffer
    (when there is one) and the rest from the online replay, drawn for several updates at once.

    Shape contract: :meth:`sample` ``(k)`` returns a TensorDict ``[k, B]`` (one row of ``B`` per update,
    online rows first) with :data:`LOSS_KEYS`, ``is_expert`` and ``bc_label`` ``[k, B]`` bool,
    ``expert_action`` (zeros on unlabelled online rows), ``steps_to_next_obs`` (n-step replay) and
    ``priority_weight`` (prioritized replay; 1 on expert rows). Two buffer samples per call, whatever ``k``.
    With prioritized replay, :meth:`update_priorities` keeps the priorities of update ``i`` and
    :meth:`flush_priorities` writes those of every update of the chunk in one call (the next :meth:`sample`
    flushes first). All rows of a chunk were drawn with the priorities of the call (as in distributed
    prioritized replay), so one write per chunk gives the tree the same contents as one write per update: a
    row drawn by two updates keeps the later one's priority.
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
        self.prioritized = isinstance(replay.sampler, PrioritizedSampler)
        self._index: torch.Tensor | None = None
        self._pending: list[tuple[int, torch.Tensor]] = []

    def ready(self) -> bool:
        """Whether the online replay holds enough rows for a batch."""
        return len(self.replay) >= self.n_online

    def sample(self, k: int = 1) -> TensorDict:
        """``k`` learner batches as one TensorDict ``[k, B]`` (see the class docstring)."""
        self.flush_priorities()
        parts, weighted = [], False
        if self.n_online:
            online = self.replay.sample(k * self.n_online)
            weighted = "priority_weight" in online.keys()
            extra = ("steps_to_next_obs", "priority_weight", *LABEL_KEYS)
            keys = [*LOSS_KEYS, *(key for key in extra if key in online.keys())]
            self._index = online.get("index").reshape(k, self.n_online, -1) if self.prioritized else None
            parts.append(with_expert_flag(online.select(*keys), False).reshape(k, self.n_online))
        if self.n_demo:
            try:
                demo = self.demos.sample(k * self.n_demo)
            except RuntimeError as e:
                if "empty storage" not in str(e):
                    raise
                raise ValueError(
                    "the expert demonstrations hold no complete n-step transition: each robot's demo is shorter "
                    "than algo.n_step steps; raise expert.frames (or lower expert.num_envs or algo.n_step)"
                ) from e
            keys = [*LOSS_KEYS, "expert_action", *(key for key in ("steps_to_next_obs",) if key in demo.keys())]
            demo = with_expert_flag(demo.select(*keys), True)
            if weighted:
                demo.set("priority_weight", torch.ones(demo.batch_size))
            parts.append(demo.reshape(k, self.n_demo))
        batch = torch.cat(parts, 1) if len(parts) > 1 else parts[0]
        return batch if self.device.type == "cpu" else batch.to(self.device)

    def update_priorities(
        self, i: int, batch: TensorDictBase, priority: Callable[[torch.Tensor], torch.Tensor]
    ) -> None:
        """Keep ``priority(batch["td_error"])`` of the online rows of update ``i`` of the last :meth:`sample`
        for :meth:`flush_priorities` (no-op for a uniform replay)."""
        if self._index is None:
            return
        err = batch.get("td_error")[: self.n_online].detach().cpu()
        self._pending.append((i, priority(err)))

    def flush_priorities(self) -> None:
        """Write the kept priorities into the replay in one call, in update order (a row drawn by two updates
        ends with the later one's priority, and the running maximum sees every value, as with one write per
        update)."""
        if not self._pending:  # update_priorities keeps nothing without a prioritized replay
            return
        index = torch.cat([self._index[i] for i, _ in self._pending])  # [M, storage dims], in update order
        value = torch.cat([p.reshape(-1) for _, p in self._pending])
        self._pending.clear()
        self.replay.update_priority(index, value)  # the trees apply the writes in order: the last one wins
