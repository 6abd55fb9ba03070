"""Expert quality on the paper map: continuous and 8-heading discrete experts in static mode (7 targets from
(0, 0)), and the continuous expert in dynamic mode (200 seeded episodes per target). Prints one JSON object.

    python benchmarks/expert_quality.py [--episodes 200]
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from rsac_rl import paper
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.planning.expert import EnvBoundExpert

FIELDS = (
    "success_rate",
    "collision_rate",
    "mean_steps",
    "mean_path_length",
    "optimal_path_length",
    "optimality_ratio",
    "spl",
)


def rows(result: dict) -> dict:
    return {k: {f: v[f] for f in FIELDS} for k, v in result["targets"].items()}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--clearance", type=float, default=5.0)
    args = ap.parse_args()
    torch.set_num_threads(1)
    out: dict = {"benchmark": "expert_quality", "clearance": args.clearance, "torch": torch.__version__}
    for name, kw, n in (
        ("static_continuous", {}, 1),
        ("static_discrete_8", {"action": "discrete"}, 1),
        ("static_discrete_16", {"action": "discrete", "num_headings": 16}, 1),
        ("dynamic_continuous", {"dynamic": True}, args.episodes),
    ):
        t0 = time.perf_counter()
        res = evaluate(EnvBoundExpert(clearance=args.clearance), kw, targets=paper.TARGETS, episodes=n, seed=0)
        out[name] = {"episodes_per_target": n, "wall_s": round(time.perf_counter() - t0, 1), "targets": rows(res)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
