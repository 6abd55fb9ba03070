"""Shared settings of the CLI smoke tests: this venv's console scripts, their environment and tiny budgets.

:func:`run_cli` runs a console script inside the test process by default: a new ``rsac-train`` process
spends ~6 s importing torch, tensordict and torchrl before any work (most of a tiny run), and the suite
makes dozens of them. The same ``main()`` the console script calls runs with ``sys.argv`` set, its output
captured and the process state it touches (working dir, logging handlers, Hydra's global state, torch's
thread count, the RNGs) restored afterwards. Tests of the scripts as processes (a SIGKILL, determinism
across processes, the launchers, an installed wheel) still start real processes
(``run_cli(..., subprocess=True)`` or their own ``subprocess.run``).
"""

from __future__ import annotations

import json
import os
import subprocess as sp
import sys
from pathlib import Path

from fixtures.budgets import tiny_overrides as tiny  # noqa: F401 - the smoke tests' tiny budget
from fixtures.inprocess import run_in_process

BIN = Path(sys.executable).parent
ENV = {**os.environ, "RL_WARNINGS": "0", "RL_LOGGING_LEVEL": "WARNING", "OMP_NUM_THREADS": "1"}


def run_cli(
    script: str, run_dir: Path, *overrides: str, timeout: float = 600, cwd: Path | None = None, subprocess: bool = False
) -> sp.CompletedProcess:
    """Run console script ``script`` (``rsac-train``, ``rsac-eval``, ...) with ``overrides`` into
    ``hydra.run.dir=run_dir``; returns the finished process (text output captured). In this process
    (:func:`run_in_process`) unless ``subprocess=True`` (then ``timeout`` applies)."""
    args = [*overrides, f"hydra.run.dir={run_dir}"]
    if not subprocess:
        return run_in_process(script, args, cwd=cwd)
    return sp.run([str(BIN / script), *args], env=ENV, cwd=cwd, capture_output=True, text=True, timeout=timeout)


def score_checkpoint(checkpoint: Path, out_dir: Path, *overrides: str) -> dict:
    """``rsac-eval checkpoint=...`` with ``overrides`` into ``out_dir``; it must succeed. Returns its eval.json."""
    p = run_cli("rsac-eval", out_dir, f"checkpoint={checkpoint}", *overrides, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads((out_dir / "eval.json").read_text())
