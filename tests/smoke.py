"""Shared settings of the CLI smoke tests: this venv's console scripts, their environment and tiny budgets."""

from __future__ import annotations

import os
import sys
from pathlib import Path

BIN = Path(sys.executable).parent
ENV = {**os.environ, "RL_WARNINGS": "0", "RL_LOGGING_LEVEL": "WARNING", "OMP_NUM_THREADS": "1"}
_TINY = {
    "collector.num_envs": 8,
    "collector.frames_per_batch": 64,
    "collector.total_frames": 256,
    "algo.pretrain_steps": 20,
    "algo.batch_size": 32,
    "algo.utd_ratio": 0.1,
    "expert.frames": 512,
    "expert.episodes": 32,
    "model.hidden": 32,
}


def tiny(**overrides: object) -> list[str]:
    """Hydra overrides for a run of a few seconds; ``tiny(collector__total_frames=640)`` changes one key
    (``__`` stands for ``.``)."""
    cfg = {**_TINY, **{k.replace("__", "."): v for k, v in overrides.items()}}
    return [f"{k}={v}" for k, v in cfg.items()]
