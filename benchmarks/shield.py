"""The safety shield's effect and cost, as JSON: a checkpoint's policy with and without ``SafetyShield`` among
moving obstacles, on the paper's 7 targets from (0, 0) and on seeded random start/target pairs, the shield's
intervention rate, the SPL and path-length change over the episodes both finished (same pairs), and the
time of one shielded decision vs an unshielded one (1,024 robots).

    python benchmarks/shield.py [--checkpoint RUN/checkpoints/last.pt] [--episodes 200] [--pairs 1000]
    python benchmarks/shield.py --checkpoint LAYOUT_GENERAL/last.pt --layout-seeds 1000000 1010000  # held-out fields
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

DEMO = Path(__file__).resolve().parents[1] / "tests" / "data" / "demo_run" / "checkpoints" / "best.pt"
KEEP = ("success_rate", "collision_rate", "timeout_rate", "stuck_rate", "spl", "optimality_ratio", "mean_path_length")


def evaluate_all(policy: object, kw: dict, targets: list, episodes: int, pairs: int) -> dict[str, dict]:
    """eval.json rows and episode results of ``policy`` on ``targets`` (``episodes`` each) and ``pairs`` pairs."""
    rand = evaluate(policy, kw, targets=["random"], episodes=pairs, seed=12, keep_rollouts=True)
    if not targets or not episodes:
        return rand
    fixed = evaluate(policy, {**kw, "start": [0, 0]}, targets=targets, episodes=episodes, seed=11, keep_rollouts=True)
    return {"targets": fixed["targets"] | rand["targets"], "rollouts": fixed["rollouts"] | rand["rollouts"]}


def rows(result: dict) -> dict[str, dict]:
    """The kept eval.json fields per target, with the shield's intervention rate where it was worn."""
    keep = (*KEEP, "shield_decisions", "shield_interventions", "shield_unresolved")
    out = {key: {k: row[k] for k in keep if k in row} for key, row in result["targets"].items()}
    for row in out.values():
        if row.get("shield_decisions"):
            row["intervention_rate"] = round(row["shield_interventions"] / row["shield_decisions"], 5)
    return out


def paired(plain: dict, shielded: dict) -> dict[str, dict]:
    """Per target, over the episodes both policies finished (same seeds, so the same start/target pairs):
    the mean per-episode SPL of each and the mean path-length change of the shielded one."""
    out = {}
    for key, a in plain["rollouts"].items():
        b = shielded["rollouts"][key]
        both = a["success"] & b["success"] & torch.isfinite(a["optimal_path_length"])
        n = int(both.sum())
        if n == 0:
            out[key] = {"both_success": 0}
            continue
        opt = a["optimal_path_length"][both]
        spl_a = (opt / torch.maximum(a["path_length"][both], opt)).mean()
        spl_b = (opt / torch.maximum(b["path_length"][both], opt)).mean()
        change = (b["path_length"][both] / a["path_length"][both] - 1).mean()
        out[key] = {"both_success": n, "spl_plain": round(float(spl_a), 4), "spl_shielded": round(float(spl_b), 4),
                    "spl_change": round(float(spl_b - spl_a), 4), "path_change": round(float(change), 5)}  # fmt: skip
    return out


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
    parser.add_argument("--layout-seeds", type=int, nargs=2, default=None, metavar=("LOW", "HIGH"),
                        help="random fields of these seeds, not the paper map (e.g. 1000000 1010000)")  # fmt: skip
    args = parser.parse_args()
    torch.set_num_threads(1)
    ckpt = read_checkpoint(args.checkpoint)
    actor, _ = load_policy(ckpt)
    env_cfg = trained_env(ckpt) or {}
    kw = {k: env_cfg[k] for k in ("lidar_rays", "action", "num_headings") if k in env_cfg}
    kw |= {"layout": "paper", "dynamic": True, "start": "random", "target": "random"}
    targets = [list(t) for t in paper.TARGETS]
    if args.layout_seeds:  # held-out random fields of the checkpoint's generator: random pairs only
        kw |= {k: env_cfg[k] for k in ("random_layout", "edge_target_prob", "min_target_distance") if k in env_cfg}
        kw |= {"layout": "random", "layout_seeds": list(args.layout_seeds)}
        targets = []
    out: dict[str, object] = {"benchmark": "shield", "checkpoint": str(args.checkpoint), "episodes": args.episodes}
    out["pairs"] = args.pairs
    out["field"] = {"layout": kw["layout"], "layout_seeds": kw.get("layout_seeds")}
    with torch.no_grad():
        plain = evaluate_all(actor, kw, targets, args.episodes, args.pairs)
        shielded = evaluate_all(SafetyShield(actor), kw, targets, args.episodes, args.pairs)
        out["plain"], out["shielded"] = rows(plain), rows(shielded)
        out["where_both_succeed"] = paired(plain, shielded)
        out["decision_ms_1024_robots"] = {"plain": decision_ms(actor), "shielded": decision_ms(SafetyShield(actor))}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
