"""Test-suite settings: one torch thread per worker (the suite runs on 2 cores with ``-n 2``; more threads
than cores make torch's OpenMP workers spin against each other and slow everything down 5x)."""

import os

os.environ.setdefault("RL_WARNINGS", "0")
os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")

import torch  # noqa: E402

torch.set_num_threads(1)
