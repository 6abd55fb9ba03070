"""The safety shield's effect and cost, as JSON: a checkpoint's policy with and without ``SafetyShield`` among
moving obstacles, on the paper's 7 targets from (0, 0) and on seeded random start/target pairs, plus the time
of one shielded decision vs an unshielded one (1,024 robots).

    python benchmarks/shield.py [--checkpoint RUN/checkpoints/last.pt] [--episodes 200] [--pairs 1000]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import torch

from rsac_rl import paper
from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.checkpoint import load_policy, read_checkpoint, trained_env
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.safety import SafetyShield

DEMO = Path(__file__).resolve().parent / "results" / "demo_run" / "checkpoints" / "best.pt"
KEEP = ("success_rate", "collision_rate", "timeout_rate", "spl", "optimality_ratio", "mean_path_length")


def rows(policy: object, kw: dict, targets: list, episodes: int, pairs: int) -> dict[str, dict]:
    """eval.json rows of ``policy`` on ``targets`` (``episodes`` each) and ``pairs`` random pairs."""
    fixed = evaluate(policy, {**kw, "start": [0, 0]}, targets=targets, episodes=episodes, seed=11)["targets"]
    rand = evaluate(policy, kw, targets=["random"], episodes=pairs, seed=12)["targets"]
    keep = (*KEEP, "shield_decisions", "shield_interventions", "shield_unresolved")
    return {key: {k: row[k] for k in keep if k in row} for key, row in {**fixed, **rand}.items()}


def decision_ms(policy: object, n: int = 1024, repeats: int = 30) -> float:
    """Median ms of one decision for ``n`` robots (dynamic, random pairs)."""
    env = FieldEnv(num_envs=n, dynamic=True, start="random", target="random", seed=0)
    if hasattr(policy, "bind_env"):
        policy.bind_env(env)
    td = env.reset()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        policy(td.clone())
        times.append(time.perf_counter() - t0)
    return round(1e3 * statistics.median(times), 3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", type=Path, default=DEMO)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--pairs", type=int, default=1000)
    args = parser.parse_args()
    torch.set_num_threads(1)
    ckpt = read_checkpoint(args.checkpoint)
    actor, _ = load_policy(ckpt)
    env_cfg = trained_env(ckpt) or {}
    kw = {k: env_cfg[k] for k in ("lidar_rays", "action", "num_headings") if k in env_cfg}
    kw |= {"layout": "paper", "dynamic": True, "start": "random", "target": "random"}
    targets = [list(t) for t in paper.TARGETS]
    out: dict[str, object] = {"benchmark": "shield", "checkpoint": str(args.checkpoint), "episodes": args.episodes}
    out["pairs"] = args.pairs
    with torch.no_grad():
        out["plain"] = rows(actor, kw, targets, args.episodes, args.pairs)
        out["shielded"] = rows(SafetyShield(actor), kw, targets, args.episodes, args.pairs)
        out["decision_ms_1024_robots"] = {"plain": decision_ms(actor), "shielded": decision_ms(SafetyShield(actor))}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
