"""The table of ``+experiment=unicycle`` / ``+experiment=ackermann`` (issue #29), as JSON: per paper target, over the
grid's seeds, the trained policy's static result (its ``eval.json``: success, optimality ratio to the holonomic
optimum) and, among moving obstacles, plain and shielded (``--episodes`` seeded episodes per run: success,
collisions), with the expert's ratio (``benchmarks/results/steering_expert_*.json``) beside it.

    python benchmarks/steering_grid.py multirun/unicycle/grid [--episodes 20] [--expert-json FILE]
    python benchmarks/steering_grid.py --markdown benchmarks/results/steering_grid_unicycle_<commit>.json
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import torch

from rsac_rl.configs import env_kwargs, to_plain
from rsac_rl.evaluation.checkpoint import load_policy, read_checkpoint, trained_env
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.safety import wear

ROOT = Path(__file__).resolve().parent.parent


def _key(target: Any) -> str:
    return ",".join(f"{float(v):g}" for v in target)


def run_rows(run: Path, episodes: int, seed: int) -> tuple[str, dict[str, Any]]:
    """One run's target key and its static row, moving plain and moving shielded rows."""
    static = next(iter(json.loads((run / "eval.json").read_text())["targets"].values()))
    ckpt = read_checkpoint(run / "checkpoints" / "last.pt")
    actor, _ = load_policy(ckpt)
    kw = env_kwargs(trained_env(ckpt) or {})
    kw.pop("compile", None)
    kw |= {"dynamic": True}
    out = {"static": static}
    for mode, shield in (("moving", False), ("moving_shielded", True)):
        res = evaluate(wear(actor, shield, False), kw, episodes=episodes, seed=seed)["targets"]
        out[mode] = next(iter(res.values()))
    return _key(to_plain(kw["target"])), out


def summarise(rows: list[dict[str, Any]], expert_ratio: float | None) -> dict[str, Any]:
    """Over a target's seeds: runs reaching it static, mean ratio, moving success / collisions plain and shielded."""
    ok = [r["static"]["success_rate"] == 1.0 for r in rows]
    ratios = [r["static"]["optimality_ratio"] for r in rows if r["static"]["optimality_ratio"] is not None]
    mean = lambda xs: round(statistics.fmean(xs), 4) if xs else None  # noqa: E731
    out: dict[str, Any] = {"seeds": len(rows), "static_reached": sum(ok), "static_ratio": mean(ratios)}
    out["static_ratio_to_expert"] = round(out["static_ratio"] / expert_ratio, 4) if ratios and expert_ratio else None
    for mode in ("moving", "moving_shielded"):
        out[f"{mode}_success"] = mean([r[mode]["success_rate"] for r in rows])
        out[f"{mode}_collision"] = mean([r[mode]["collision_rate"] for r in rows])
        out[f"{mode}_ratio"] = mean([r[mode]["optimality_ratio"] for r in rows if r[mode]["optimality_ratio"]])
    return out


def markdown(data: dict[str, Any]) -> str:
    """One line per target."""
    lines = [f"**{data['kinematics']}** ({data['runs']} runs)", "",
             "| target | static: reached (seeds), ratio, vs expert | moving: success, collisions | "
             "moving, shielded: success, collisions |", "|---|---|---|---|"]  # fmt: skip
    pct = lambda v: "-" if v is None else f"{100 * v:.1f} %"  # noqa: E731
    for t, r in data["targets"].items():
        lines.append(
            f"| ({t}) | {r['static_reached']}/{r['seeds']}, {r['static_ratio']}, {r['static_ratio_to_expert']} | "
            f"{pct(r['moving_success'])}, {pct(r['moving_collision'])} | "
            f"{pct(r['moving_shielded_success'])}, {pct(r['moving_shielded_collision'])} |"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("grid", type=Path, nargs="?", help="a multirun directory of the grid")
    parser.add_argument("--markdown", type=Path, help="print the table of this result JSON and stop")
    parser.add_argument("--episodes", type=int, default=20, help="moving-obstacle episodes per run and mode")
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--expert-json", type=Path, default=None, help="steering_expert_*.json (default: newest)")
    args = parser.parse_args()
    if args.markdown:
        print(markdown(json.loads(args.markdown.read_text())))
        return
    if args.grid is None:
        parser.error("give the grid's multirun directory")
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("rsac_rl").setLevel(logging.WARNING)
    torch.set_num_threads(1)
    runs = sorted(p.parent for p in args.grid.glob("*/eval.json"))
    if not runs:
        parser.error(f"no finished run under {args.grid}")
    kin = (trained_env(read_checkpoint(runs[0] / "checkpoints" / "last.pt")) or {}).get("robot", {}).get("kinematics")
    expert_file = args.expert_json or max((ROOT / "benchmarks" / "results").glob("steering_expert_*.json"))
    expert = json.loads(expert_file.read_text())
    name = {"unicycle": "unicycle", "ackermann": "ackermann_reverse"}.get(str(kin), str(kin))
    expert_targets = expert.get(name, {}).get("static", {}).get("targets", {})
    by_target: dict[str, list[dict[str, Any]]] = {}
    t0 = time.perf_counter()
    with torch.no_grad():
        for run in runs:
            key, rows = run_rows(run, args.episodes, args.seed)
            by_target.setdefault(key, []).append(rows)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT)
    out: dict[str, Any] = {"benchmark": "steering_grid", "commit": commit.stdout.strip(), "grid": str(args.grid),
                           "kinematics": kin, "runs": len(runs), "episodes": args.episodes,
                           "expert_json": expert_file.name, "targets": {}}  # fmt: skip
    for key, rows in by_target.items():
        ratio = (expert_targets.get(key) or {}).get("optimality_ratio")
        out["targets"][key] = summarise(rows, ratio) | {"expert_ratio": ratio}
    out["wall_s"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    sys.exit(main())
