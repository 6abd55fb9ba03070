"""Shared settings of the CLI smoke tests: this venv's console scripts, their environment and tiny budgets."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from fixtures.budgets import tiny_overrides as tiny  # noqa: F401 - the smoke tests' tiny budget

BIN = Path(sys.executable).parent
ENV = {**os.environ, "RL_WARNINGS": "0", "RL_LOGGING_LEVEL": "WARNING", "OMP_NUM_THREADS": "1"}


def run_cli(script: str, run_dir: Path, *overrides: str, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run console script ``script`` (``rsac-train``, ``rsac-eval``, ...) with ``overrides`` into
    ``hydra.run.dir=run_dir``; returns the finished process (text output captured)."""
    cmd = [str(BIN / script), *overrides, f"hydra.run.dir={run_dir}"]
    return subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=timeout)


def score_checkpoint(checkpoint: Path, out_dir: Path, *overrides: str) -> dict:
    """``rsac-eval checkpoint=...`` with ``overrides`` into ``out_dir``; it must succeed. Returns its eval.json."""
    p = run_cli("rsac-eval", out_dir, f"checkpoint={checkpoint}", *overrides, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads((out_dir / "eval.json").read_text())
