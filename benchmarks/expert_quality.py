"""Expert quality on the paper map. Prints one JSON object.

- ``kinds``: every ``expert.kind`` (``--kinds``, continuous actions, static field): the 7 paper targets from
  (0, 0) and ``--pairs`` random start/target pairs, with success, optimality ratio (path / exact optimum to
  the goal disk) and failures (collisions, timeouts, out-of-field).
- ``static_discrete_8`` / ``_16``: the exact expert on 8 / 16 discrete headings (7 targets).
- ``dynamic_continuous``: the exact expert among moving obstacles, ``--episodes`` seeded episodes per target
  (``--episodes 0`` skips it).

    python benchmarks/expert_quality.py [--kinds exact,noisy,headings,bug] [--pairs 200] [--episodes 200]
"""

from __future__ import annotations

import argparse
import json
import time
from typing import Any

import torch

from rsac_rl import paper
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.planning.expert import EXPERT_KINDS, EnvBoundExpert

FIELDS = (
    "success_rate",
    "collision_rate",
    "timeout_rate",
    "out_of_field_rate",
    "mean_steps",
    "mean_path_length",
    "optimal_path_length",
    "optimality_ratio",
    "spl",
)


def rows(result: dict) -> dict:
    return {k: {f: v[f] for f in FIELDS} for k, v in result["targets"].items()}


def kind_quality(kind: str, args: argparse.Namespace) -> dict[str, Any]:
    """The 7 paper targets and the random pairs of one expert kind, with a summary line."""
    t0 = time.perf_counter()
    kw = dict(clearance=args.clearance, kind_noise=args.kind_noise, headings=args.headings, seed=0)
    targets = [*paper.TARGETS, *(["random"] if args.pairs else [])]
    res = rows(evaluate(EnvBoundExpert(kind, **kw), {}, targets=targets, random_episodes=args.pairs, seed=0))
    pairs = res.pop("random", None)
    ratios = [r["optimality_ratio"] for r in res.values() if r["optimality_ratio"] is not None]
    summary = {
        "targets_reached": sum(r["success_rate"] == 1.0 for r in res.values()),
        "mean_target_ratio": round(sum(ratios) / len(ratios), 4) if ratios else None,
        "max_target_ratio": max(ratios) if ratios else None,
        "ratio_500_500": res["500,500"]["optimality_ratio"],
    }
    if pairs is not None:
        summary |= {"pairs_success": pairs["success_rate"], "pairs_ratio": pairs["optimality_ratio"]}
    out = {"wall_s": round(time.perf_counter() - t0, 1), "summary": summary, "targets": res}
    return out | ({"random_pairs": {"episodes": args.pairs, **pairs}} if pairs is not None else {})


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--kinds", default=",".join(EXPERT_KINDS), help="comma-separated expert.kind values")
    ap.add_argument("--pairs", type=int, default=200, help="random start/target pairs per kind (0: none)")
    ap.add_argument("--episodes", type=int, default=200, help="dynamic episodes per target (0: skip)")
    ap.add_argument("--clearance", type=float, default=5.0)
    ap.add_argument("--kind-noise", type=float, default=0.5, help="expert.kind_noise of kind=noisy (radians)")
    ap.add_argument("--headings", type=int, default=8, help="expert.headings of kind=headings")
    args = ap.parse_args()
    kinds = [k for k in args.kinds.split(",") if k]
    unknown = [k for k in kinds if k not in EXPERT_KINDS]
    if unknown:
        ap.error(f"--kinds: unknown {unknown}, choose from {', '.join(EXPERT_KINDS)}")
    torch.set_num_threads(1)
    out: dict = {"benchmark": "expert_quality", "torch": torch.__version__}
    out |= {"clearance": args.clearance, "kind_noise": args.kind_noise, "headings": args.headings}
    out["kinds"] = {k: kind_quality(k, args) for k in kinds}
    if "exact" in out["kinds"]:  # the name earlier results used
        out["static_continuous"] = {"episodes_per_target": 1, "targets": out["kinds"]["exact"]["targets"]}
    runs = [
        ("static_discrete_8", {"action": "discrete"}, 1),
        ("static_discrete_16", {"action": "discrete", "num_headings": 16}, 1),
    ]
    if args.episodes:
        runs.append(("dynamic_continuous", {"dynamic": True}, args.episodes))
    for name, kw, n in runs:
        t0 = time.perf_counter()
        res = evaluate(EnvBoundExpert(clearance=args.clearance), kw, targets=paper.TARGETS, episodes=n, seed=0)
        out[name] = {"episodes_per_target": n, "wall_s": round(time.perf_counter() - t0, 1), "targets": rows(res)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
