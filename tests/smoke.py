"""Shared settings of the CLI smoke tests: this venv's console scripts, their environment and tiny budgets."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from rsac_rl.sweeps import tiny_overrides as tiny  # noqa: F401 - the smoke tests' tiny budget

BIN = Path(sys.executable).parent
ENV = {**os.environ, "RL_WARNINGS": "0", "RL_LOGGING_LEVEL": "WARNING", "OMP_NUM_THREADS": "1"}
