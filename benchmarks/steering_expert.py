"""The steering robots' expert (:class:`~rsac_rl.planning.steering_expert.SteeringExpert`) on the paper map.
Prints one JSON object (and writes it with ``--out``).

For each robot (``unicycle``, start heading random; ``ackermann``, v_min = 0: no reverse, and
``ackermann_reverse``, ``+experiment=ackermann``'s car: reverse at half speed, turning radius 20, both starting
facing the target: in the (0, 0) corner a car facing out cannot move), static and moving obstacles: the 7
paper targets from (0, 0) (``--episodes`` seeded episodes each where obstacles move, 1 where static) and
``--pairs`` random start/target
pairs, with success, collision, timeout and out-of-field rates, and the path length over the holonomic
optimum (``optimality_ratio``: the exact planner's shortest path to the goal disk, as ``rsac-eval`` scores
it; ``paper_ratio``: over the paper's visibility-graph optimum to the target, ``rsac_rl.paper.OPTIMAL_LENGTH``).

    python benchmarks/steering_expert.py [--pairs 200] [--episodes 20] \
        [--out benchmarks/results/steering_expert_<commit>.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import time
from pathlib import Path
from typing import Any

import torch

from rsac_rl import paper
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.planning.expert import EnvBoundExpert

ROOT = Path(__file__).resolve().parents[1]
ROBOTS: dict[str, dict[str, Any]] = {
    "unicycle": {"kinematics": "unicycle"},
    "ackermann": {"kinematics": "ackermann", "min_turn_radius": 20.0, "start_heading": "target"},
    "ackermann_reverse": {"kinematics": "ackermann", "v_min": -2.5, "min_turn_radius": 20.0, "start_heading": "target"},
}
FIELDS = (
    "episodes",
    "success_rate",
    "collision_rate",
    "timeout_rate",
    "out_of_field_rate",
    "mean_steps",
    "mean_path_length",
    "optimal_path_length",
    "optimality_ratio",
)


def _mean(xs: list[float | None]) -> float | None:
    v = [x for x in xs if x is not None]
    return round(sum(v) / len(v), 4) if v else None


def case(robot: dict[str, Any], dynamic: bool, episodes: int, pairs: int) -> dict[str, Any]:
    """One robot among static or moving obstacles: the 7 targets, the random pairs and a summary."""
    t0 = time.perf_counter()
    kw = {"robot": robot, "dynamic": dynamic}
    targets = [*paper.TARGETS, *(["random"] if pairs else [])]
    res = evaluate(EnvBoundExpert("exact"), kw, targets=targets, episodes=episodes, random_episodes=pairs, seed=0)
    rows = {k: {f: v.get(f) for f in FIELDS} for k, v in res["targets"].items()}
    rand = rows.pop("random", None)
    for key, r in rows.items():
        ref = paper.OPTIMAL_LENGTH.get(key)
        r["paper_ratio"] = round(r["mean_path_length"] / ref, 4) if ref and r["mean_path_length"] else None
    per = list(rows.values())
    summary = {
        "targets_always_reached": sum(r["success_rate"] == 1.0 for r in per),
        "target_success_mean": _mean([r["success_rate"] for r in per]),
        "target_collision_mean": _mean([r["collision_rate"] for r in per]),
        "target_out_of_field_mean": _mean([r["out_of_field_rate"] for r in per]),
        "target_ratio_mean": _mean([r["optimality_ratio"] for r in per]),
        "target_ratio_max": max((r["optimality_ratio"] for r in per if r["optimality_ratio"]), default=None),
        "target_paper_ratio_mean": _mean([r["paper_ratio"] for r in per]),
    }
    if rand is not None:
        summary |= {f"pairs_{k}": rand[k] for k in ("success_rate", "collision_rate", "out_of_field_rate")}
        summary["pairs_ratio"] = rand["optimality_ratio"]
    out = {"wall_s": round(time.perf_counter() - t0, 1), "summary": summary, "targets": rows}
    return out | ({"random_pairs": rand} if rand is not None else {})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=200, help="random start/target pairs per case (0: none)")
    ap.add_argument("--episodes", type=int, default=20, help="moving-obstacle episodes per paper target")
    ap.add_argument("--robots", default=",".join(ROBOTS), help="comma-separated: " + ", ".join(ROBOTS))
    ap.add_argument("--out", default=None, help="also write the JSON here")
    a = ap.parse_args()
    torch.set_num_threads(1)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout
    out: dict[str, Any] = {
        "benchmark": "steering_expert",
        "command": "python benchmarks/steering_expert.py " + f"--pairs {a.pairs} --episodes {a.episodes}",
        "commit": commit.strip(),
        "torch": torch.__version__,
        "machine": platform.machine(),
        "cpu": platform.processor() or platform.machine(),
        "threads": 1,
        "env": "paper map 600 x 600, step 5, goal radius 5, obstacle speed 2 (moving), start heading random",
        "robots": {k: ROBOTS[k] for k in a.robots.split(",") if k},
    }
    for name, robot in out["robots"].items():
        out[name] = {
            "static": case(robot, False, 1, a.pairs),
            "moving": case(robot, True, a.episodes, a.pairs),
        }
    text = json.dumps(out, indent=1)
    print(text)
    if a.out:
        Path(a.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
