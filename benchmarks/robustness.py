"""Robustness to sensor and actuation noise (issue #29), as JSON: each noise axis of ``env.noise`` swept over
levels (the first, 0, is shared: the noiseless row), for groups of checkpoints (one per seed), plain and
shielded, ``--episodes`` episodes from the checkpoint's own start to its own target (``--random-pairs``:
random start/target pairs of its field instead, for policies trained on them).

Per (group, mode, axis, level): success, collision rate, the optimality ratio (path / exact optimum over the
successes) and a BARN-style score (Perille et al. 2020: ``success * OT / clip(AT, 2 OT, 8 OT)`` per episode,
``OT`` the exact optimum's length over the top speed, in steps, ``AT`` the steps taken; 0.5 is a robot that
drives the optimum at half its top speed), each as rliable's IQM over the seeds with a 95 % stratified
bootstrap CI (:func:`rsac_rl.analysis.stats.aggregate_ci`).

    python benchmarks/robustness.py --group unicycle='outputs/robust/unicycle/seed*/checkpoints/last.pt' \\
        --group unicycle_dr='outputs/robust/unicycle_dr/seed*/checkpoints/last.pt' [--episodes 100] [--dynamic]
    python benchmarks/robustness.py --merge A.json B.json > robustness_<commit>.json   # groups run apart
    python benchmarks/robustness.py --markdown benchmarks/results/robustness_<commit>.json
"""

from __future__ import annotations

import argparse
import glob
import json
import logging
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rsac_rl.analysis.stats import aggregate_ci
from rsac_rl.configs import to_plain
from rsac_rl.evaluation.checkpoint import load_policy, read_checkpoint, trained_env
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.safety import wear

sys.path.insert(0, str(Path(__file__).parent))
from field_generators import base_env  # noqa: E402  (the checkpoint's env less the keys a benchmark sets)

ROOT = Path(__file__).resolve().parent.parent
#: The levels of each axis after the shared 0 (paper-map units: a 600 x 600 field, 5-unit steps, 100-unit lidar).
LEVELS: dict[str, tuple[float, ...]] = {
    "lidar_std": (2.0, 5.0, 10.0),
    "lidar_dropout": (0.1, 0.25, 0.5),
    "pose_std": (2.0, 5.0, 10.0),
    "heading_std": (0.05, 0.1, 0.2),
    "action_std": (0.1, 0.2, 0.4),
    "latency_steps": (1, 2, 4),
}
MODES = (("plain", False), ("shielded", True))


def episode_scores(res: dict[str, Any], top_speed: float) -> dict[str, np.ndarray]:
    """Per-episode success, collision, ratio (NaN unless a success with a path) and BARN score of a kept
    rollout (``res``: :func:`evaluate`'s ``rollouts`` entry)."""
    s = res["success"].reshape(-1).bool()
    opt = res["optimal_path_length"].reshape(-1).double()
    path = res["path_length"].reshape(-1).double()
    steps = res["steps"].reshape(-1).double()
    ot = (opt / top_speed).clamp(min=1.0)
    ok = s & opt.isfinite()
    barn = torch.where(ok, ot / steps.clamp(min=2 * ot, max=8 * ot), 0.0)
    return {
        "success": s.double().numpy(),
        "collision": res["collision"].reshape(-1).double().numpy(),
        "ratio": torch.where(ok, path / opt, torch.nan).numpy(),
        "barn": barn.numpy(),
    }


def cell(policy: Any, kw: dict[str, Any], episodes: int, seed: int, top_speed: float) -> dict[str, float]:
    """Mean success, collisions, ratio and BARN score of ``policy`` over ``episodes`` episodes of ``kw``'s env."""
    out = evaluate(policy, kw, episodes=episodes, seed=seed, keep_rollouts=True)
    e = episode_scores(next(iter(out["rollouts"].values())), top_speed)
    return {k: float(np.nanmean(v)) if np.isfinite(v).any() else float("nan") for k, v in e.items()}


def aggregate(per_seed: list[dict[str, float]]) -> dict[str, Any]:
    """IQM over the seeds with a 95 % CI per metric (one task: the pairs of this cell)."""
    out: dict[str, Any] = {}
    for k in ("success", "collision", "ratio", "barn"):
        m, lo, hi, stat, n = aggregate_ci([[s[k] for s in per_seed]], statistic="iqm")
        out[k] = {"iqm": round(m, 4), "ci": [round(lo, 4), round(hi, 4)], "seeds": n}
    return out


def sweep(paths: list[Path], args: argparse.Namespace) -> dict[str, Any]:
    """Every mode x axis x level of one group of checkpoints."""
    policies = []
    for p in paths:
        ckpt = read_checkpoint(p)
        actor, _ = load_policy(ckpt)
        kw, _ = base_env(ckpt)
        train = trained_env(ckpt) or {}
        kw["layout"] = train.get("layout", "paper")
        if args.random_pairs:
            kw |= {"start": "random", "target": "random"}
        else:
            kw |= {"start": to_plain(train.get("start")), "target": to_plain(train.get("target"))}
        policies.append((actor, kw))
    kind = (policies[0][1].get("robot") or {}).get("kinematics", "holonomic")
    base_kw = policies[0][1]
    robot = base_kw.get("robot") or {}
    top = float(robot.get("v_max") or base_kw.get("step_length", 5.0))
    axes = [a for a in args.axes.split(",") if not (a == "heading_std" and kind == "holonomic")]
    grid = [("none", 0.0)] + [(a, v) for a in axes for v in LEVELS[a]]
    rows: dict[str, Any] = {}
    for mode, shield in MODES:
        for axis, level in grid:
            t0 = time.perf_counter()
            per_seed = []
            for actor, kw in policies:
                noise = {} if axis == "none" else {axis: level}
                env = {**kw, "noise": noise, "dynamic": args.dynamic}
                per_seed.append(cell(wear(actor, shield, False), env, args.episodes, args.seed, top))
            key = f"{mode}/{axis}={level:g}"
            rows[key] = aggregate(per_seed) | {"wall_s": round(time.perf_counter() - t0, 1)}
            logging.getLogger("rsac_rl").warning("%s %s", key, json.dumps(rows[key]))
    return {"kinematics": kind, "checkpoints": [str(p) for p in paths], "rows": rows}


def _level_order(key: str) -> tuple[int, str, float]:
    """``axis=level`` keys in table order: the noiseless row, then each axis of :data:`LEVELS` by level."""
    axis, level = key.split("=")
    return (0, "", 0.0) if axis == "none" else (1 + list(LEVELS).index(axis), axis, float(level))


def markdown(data: dict[str, Any]) -> str:
    """One table per group: rows axis=level, columns plain / shielded success, collisions, ratio, BARN."""
    lines = []
    for name, g in data["groups"].items():
        lines += [f"**{name}** ({g['kinematics']}, {len(g['checkpoints'])} seeds)", ""]
        lines += ["| noise | plain: success, collisions, ratio, BARN | shielded: success, collisions, ratio, BARN |",
                  "|---|---|---|"]  # fmt: skip
        levels = sorted({k.split("/", 1)[1] for k in g["rows"]}, key=_level_order)
        for lv in levels:
            cells = []
            for mode, _ in MODES:
                r = g["rows"].get(f"{mode}/{lv}")
                if r is None:
                    cells.append("")
                    continue
                cells.append(f"{100 * r['success']['iqm']:.1f} %, {100 * r['collision']['iqm']:.1f} %, "
                             f"{r['ratio']['iqm']:.3f}, {r['barn']['iqm']:.3f}")  # fmt: skip
            lines.append(f"| {lv} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--markdown", type=Path, help="print the tables of this result JSON and stop")
    parser.add_argument("--merge", type=Path, nargs="+", help="print these result JSONs as one (their groups) and stop")
    parser.add_argument("--group", action="append", default=[], help="NAME=GLOB of checkpoints (one per seed)")
    parser.add_argument("--episodes", type=int, default=100, help="episodes per cell and seed")
    parser.add_argument("--random-pairs", action="store_true", help="random start/target pairs, not the trained ones")
    parser.add_argument("--axes", default=",".join(LEVELS), help="comma-separated env.noise keys to sweep")
    parser.add_argument("--dynamic", action="store_true", help="moving obstacles")
    parser.add_argument("--seed", type=int, default=12, help="env seed: the same pairs in every cell")
    args = parser.parse_args()
    if args.markdown:
        print(markdown(json.loads(args.markdown.read_text())))
        return
    if args.merge:
        parts = [json.loads(p.read_text()) for p in args.merge]
        merged = {**parts[0], "groups": {k: v for p in parts for k, v in p["groups"].items()}}
        merged["commits"] = sorted({p["commit"] for p in parts})
        merged["wall_s"] = round(sum(p["wall_s"] for p in parts), 1)
        print(json.dumps(merged, indent=1))
        return
    if not args.group:
        parser.error("give at least one --group NAME=GLOB")
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("rsac_rl").setLevel(logging.WARNING)
    torch.set_num_threads(1)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT)
    out: dict[str, Any] = {"benchmark": "robustness", "commit": commit.stdout.strip(), "episodes": args.episodes,
                           "dynamic": args.dynamic, "seed": args.seed, "levels": LEVELS, "groups": {}}  # fmt: skip
    t_all = time.perf_counter()
    with torch.no_grad():
        for spec in args.group:
            name, pattern = spec.split("=", 1)
            paths = [Path(p) for p in sorted(glob.glob(pattern))]
            if not paths:
                parser.error(f"--group {name}: no checkpoint matches {pattern}")
            out["groups"][name] = sweep(paths, args)
    out["wall_s"] = round(time.perf_counter() - t_all, 1)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
