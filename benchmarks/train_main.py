"""The main job (``make train``: R-SAC, paper map, static, target (500, 500)) timed end to end, as JSON:
wall time of the whole command, and the run's eval.json. Extra arguments are passed to rsac-train.

    python benchmarks/train_main.py [seed=1 ...]
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    run = Path(tempfile.mkdtemp(prefix="rsac_main_")) / "run"
    cmd = [str(Path(sys.executable).parent / "rsac-train"), *sys.argv[1:], f"hydra.run.dir={run}"]
    env = {**os.environ, "RL_WARNINGS": "0", "OMP_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    ev = json.loads((run / "eval.json").read_text())
    curves = json.loads((run / "curves.json").read_text())
    phases = {k: v[-1][1] for k, v in curves.items() if k.startswith("time/") and v}
    print(
        json.dumps(
            {
                "benchmark": "train_main",
                "commit": _git("rev-parse", "--short", "HEAD"),
                "dirty": bool(_git("status", "--porcelain", "--untracked-files=no")),
                "overrides": sys.argv[1:],
                "command_wall_s": round(wall, 1),
                "phases_s": phases,
                "eval": ev,
            },
            indent=1,
        )
    )


def _git(*cmd: str) -> str:
    """``git *cmd``'s output in this checkout ("unknown" outside one)."""
    try:
        out = subprocess.run(["git", *cmd], capture_output=True, text=True, check=True, cwd=Path(__file__).parent)
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return out.stdout.strip()


if __name__ == "__main__":
    main()
