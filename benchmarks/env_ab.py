"""FieldEnv throughput of an older commit against the working tree, interleaved in one process. Prints JSON.

On a shared, noisy machine two benchmark runs minutes apart can differ by 2x; here both envs step in turns of
``--turn`` seconds, ``--rounds`` times, so load changes hit both alike. The old commit's ``rsac_rl`` package is
extracted with ``git archive`` and imported under another name.

    python benchmarks/env_ab.py [COMMIT, default 68909ad] [--robots 4096] [--compile] [--rounds 10] [--turn 0.6]
"""

from __future__ import annotations

import argparse
import io
import json
import re
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from env_throughput import KW  # noqa: E402  (the same env config as the throughput benchmark)

#: The default old commit (``make bench``): the last one before the near-pair culling and the episode pool.
BEFORE_FAST_PATHS = "68909ad"


def old_package(commit: str) -> str:
    """Extract ``rsac_rl`` at ``commit`` as an importable package ``rsac_old``; returns its name."""
    root = Path(tempfile.mkdtemp(prefix="rsac_ab_"))
    tar = subprocess.run(["git", "archive", commit, "rsac_rl"], check=True, capture_output=True).stdout
    tarfile.open(fileobj=io.BytesIO(tar)).extractall(root, filter="data")
    (root / "rsac_rl").rename(root / "rsac_old")
    for f in (root / "rsac_old").rglob("*.py"):
        f.write_text(re.sub(r"\brsac_rl\b", "rsac_old", f.read_text()))
    sys.path.insert(0, str(root))
    return "rsac_old"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("commit", nargs="?", default=BEFORE_FAST_PATHS)
    ap.add_argument("--robots", type=int, default=4096)
    ap.add_argument("--compile", action="store_true")
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--turn", type=float, default=0.6)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    old = __import__(old_package(a.commit) + ".envs", fromlist=["FieldEnv"]).FieldEnv
    from rsac_rl.envs import FieldEnv

    n = a.robots
    envs = {
        a.commit: old(num_envs=n, compile=a.compile, **KW),
        "working tree": FieldEnv(num_envs=n, compile=a.compile, **KW),
    }
    tds = {k: e.reset() for k, e in envs.items()}
    g = torch.Generator().manual_seed(0)
    actions = [torch.rand(n, 2, generator=g) * 2 - 1 for _ in range(8)]

    def turn(k: str, seconds: float) -> float:
        env, td, steps, t0 = envs[k], tds[k], 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds:
            td["action"] = actions[steps % 8]
            _, td = env.step_and_maybe_reset(td)
            steps += 1
        tds[k] = td
        return steps * n / (time.perf_counter() - t0)

    for k in envs:  # warm-up (and compilation)
        turn(k, 1.0)
    rates: dict[str, list[float]] = {k: [] for k in envs}
    for _ in range(a.rounds):
        for k in envs:
            rates[k].append(turn(k, a.turn))
    med = {k: statistics.median(v) for k, v in rates.items()}
    out = {
        "benchmark": "env_ab",
        "unit": "robot-steps/s",
        "config": {**KW, "robots": n, "compile": a.compile, "threads": a.threads, "rounds": a.rounds},
        "median": {k: round(v) for k, v in med.items()},
        "min_max": {k: [round(min(v)), round(max(v))] for k, v in rates.items()},
        "speedup_of_median": round(med["working tree"] / med[a.commit], 2),
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
