"""Reference policies for ``rsac-eval``: uniform random actions (``policy=random``), a baseline row."""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

__all__ = ["UniformRandomPolicy"]


class UniformRandomPolicy(TensorDictModuleBase):
    """Writes ``action`` drawn uniformly from the bound env's action spec (``[N, 2]`` in ``[-1, 1]`` or
    ``[N]`` headings), from its own generator seeded by ``seed`` at every :meth:`bind_env`."""

    in_keys = ["observation"]
    out_keys = ["action"]

    def __init__(self, seed: int = 0) -> None:
        super().__init__()
        self.seed = seed
        self.env: Any = None

    def bind_env(self, env: Any) -> None:
        """Act in ``env`` (the evaluator calls this per target)."""
        self.env = env
        self.gen = torch.Generator().manual_seed(self.seed)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        n = tensordict.batch_size[0]  # the env's robots, or a subset of them (e.g. StuckRecovery's rows)
        if self.env.action_mode == "discrete":
            action = torch.randint(0, self.env.num_headings, (n,), generator=self.gen)
        else:
            action = torch.rand(n, 2, generator=self.gen) * 2 - 1
        tensordict.set("action", action)
        return tensordict
