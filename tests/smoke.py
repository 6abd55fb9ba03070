"""Shared settings of the CLI smoke tests: this venv's console scripts, their environment and tiny budgets.

:func:`run_cli` runs a console script inside the test process by default: a new ``rsac-train`` process
spends ~6 s importing torch, tensordict and torchrl before any work (most of a tiny run), and the suite
makes dozens of them. The same ``main()`` the console script calls runs with ``sys.argv`` set, its output
captured and the process state it touches (working dir, logging handlers, Hydra's global state, torch's
thread count, the RNGs) restored afterwards. Tests of the scripts as processes (a SIGKILL, determinism
across processes, the launchers, an installed wheel) start real processes with their own ``subprocess.run``
(``BIN`` and ``ENV`` below).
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


def run_cli(script: str, run_dir: Path, *overrides: str, cwd: Path | None = None) -> sp.CompletedProcess:
    """Run console script ``script`` (``rsac-train``, ``rsac-eval``, ...) with ``overrides`` into
    ``hydra.run.dir=run_dir`` in this process (:func:`run_in_process`); returns the finished "process"
    (exit code, text output captured)."""
    return run_in_process(script, [*overrides, f"hydra.run.dir={run_dir}"], cwd=cwd)


def export_onnx(checkpoint: Path, out: Path) -> None:
    """``rsac-export checkpoint=... format=onnx out=...`` as a process of this venv; it must succeed."""
    p = sp.run(
        [str(BIN / "rsac-export"), f"checkpoint={checkpoint}", "format=onnx", f"out={out}"],
        env=ENV, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]


def score_checkpoint(checkpoint: Path, out_dir: Path, *overrides: str) -> dict:
    """``rsac-eval checkpoint=...`` with ``overrides`` into ``out_dir``; it must succeed. Returns its eval.json."""
    p = run_cli("rsac-eval", out_dir, f"checkpoint={checkpoint}", *overrides)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads((out_dir / "eval.json").read_text())
