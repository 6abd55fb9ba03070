"""Steering-robot env throughput (issue 29). Prints ONE JSON object:

- ``holonomic_ab``: the paper map's holonomic ``FieldEnv`` at 4,096 moving robots (eager) in this tree vs
  the tree of ``--before`` (a ``git worktree`` of the commit before steering robots), alternated in their own
  processes (:func:`polygon_env_throughput.paper_ab`; ``ratio`` = now / before, target >= 0.9);
- ``robots``: 4,096 robots among the paper map's moving obstacles (random starts and targets, 16 lidar rays)
  for ``holonomic``, ``unicycle``, ``ackermann`` (compiled: AOTInductor packages) and ``unicycle`` eager and
  with every noise axis on, alternated in this process over ``--rounds``; target: the unicycle compiled
  >= 1 M robot-steps/s.

    python benchmarks/robot_env_throughput.py [--before /tmp/before] [--rounds 5] [--windows 9]

Rates are robot-steps/s of ``step_and_maybe_reset`` with random actions, one intra-op thread. On a shared
2-core machine figures spread between runs: compare within one run (``spread`` lists every round).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
N = 4096
NOISE = {"lidar_std": 1.0, "lidar_dropout": 0.05, "pose_std": 1.0, "heading_std": 0.02, "action_std": 0.05}
CASES = {
    "holonomic_compiled": ({}, True),
    "unicycle_compiled": ({"robot": {"kinematics": "unicycle"}}, True),
    "ackermann_compiled": ({"robot": {"kinematics": "ackermann", "v_min": -2.5}}, True),
    "unicycle_noisy_compiled": ({"robot": {"kinematics": "unicycle"}, "noise": {**NOISE, "latency_steps": 1}}, True),
    "unicycle_eager": ({"robot": {"kinematics": "unicycle"}}, False),
}


def robots(rounds: int, windows: int, steps: int) -> dict:
    """Every case of :data:`CASES`, alternated in this process."""
    import torch
    from polygon_env_throughput import alternate

    from rsac_rl.envs import FieldEnv

    torch.set_num_threads(1)
    base = dict(num_envs=N, dynamic=True, start="random", target="random", lidar_rays=16, seed=0)
    envs = {k: FieldEnv(**base, **kw, compile=c) for k, (kw, c) in CASES.items()}
    g = torch.Generator().manual_seed(0)
    acts = [torch.rand(N, 2, generator=g) * 2 - 1 for _ in range(8)]
    tds = {k: e.reset() for k, e in envs.items()}
    runs = alternate(envs, tds, acts, rounds, windows, steps)
    out = {k: statistics.median(v) for k, v in runs.items()}
    substeps = {k: (e.robot.kin.substeps if e.robot.kin is not None else 1) for k, e in envs.items()}
    return {**out, "target": {"unicycle_compiled": 1e6}, "substeps": substeps, "spread": runs}


def main() -> None:
    from polygon_env_throughput import paper_ab

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, default=Path("/tmp/before"), help="worktree of the commit before")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--windows", type=int, default=9)
    ap.add_argument("--steps", type=int, default=10)
    args = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    result: dict = {"commit": commit.stdout.strip(), "machine": platform.processor() or platform.machine()}
    result["cpus"] = os.cpu_count()
    if args.before.is_dir():
        before = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=args.before, capture_output=True, text=True
        )
        result["holonomic_ab"] = {"before_commit": before.stdout.strip()}
        result["holonomic_ab"] |= paper_ab(args.before, args.rounds, args.windows, args.steps)
    result["robots"] = robots(args.rounds, args.windows, args.steps)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
