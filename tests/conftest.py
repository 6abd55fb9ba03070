"""Test-suite settings: one torch thread per worker (the suite runs on 2 cores with ``-n 2``; more threads
than cores make torch's OpenMP workers spin against each other and slow everything down 5x)."""

import os

os.environ.setdefault("RL_WARNINGS", "0")
os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")

import torch  # noqa: E402

torch.set_num_threads(1)

from rsac_rl.configs import register_configs  # noqa: E402

register_configs()  # the typed schemas the YAML files name (tests compose configs with hydra.compose)
