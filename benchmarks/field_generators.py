"""Fields from other generators than training's, as JSON: a checkpoint's policy, with and without
``SafetyShield``, and the exact expert, on random start/target pairs of fields of each generator
(``env.random_layout.generator``), with static and moving obstacles.

The training generator (``rects``) is scored on its held-out seeds ``[1000000, 1010000)``, every other
generator on a seed range of its own (each generator also draws from its own random stream). The env is the
one the checkpoint was trained with (lidar, step length, goal radius, action mode, ...;
``rsac_rl.evaluation.checkpoint.trained_env``); the field's obstacle count and side range are the
checkpoint's ``env.random_layout`` unless ``--num-obstacles`` / ``--sizes`` say otherwise (lists give one
row per combination). Rows: success, collision and timeout rates, SPL, optimality ratio, unreachable pairs,
shield interventions (and their rate per decision). ``--recovery`` adds rows with the shield and the stuck
recovery (``eval.recovery=true``; ``--recovery-by sample,expert`` says by what: the policy's sampled actions,
or the exact planner driving a stuck robot to the end of its episode), with the recoveries started and the
share of decisions the recovery made.

    python benchmarks/field_generators.py [--checkpoint PATH] [--pairs 1000] [--generators rects,touching]
        [--dynamic both|static|moving] [--num-obstacles 4,8,16] [--sizes 30:120,10:40] [--no-expert]
        [--recovery [--recovery-by sample,expert]]
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path
from typing import Any

import torch

from rsac_rl.configs import env_kwargs
from rsac_rl.envs import GENERATORS
from rsac_rl.evaluation.checkpoint import load_policy, read_checkpoint, trained_env
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.planning.expert import EnvBoundExpert
from rsac_rl.safety import SafetyShield, wear

DEMO = Path(__file__).resolve().parents[1] / "tests" / "data" / "demo_run" / "checkpoints" / "best.pt"
#: Field seeds per generator: rects on the held-out range of the layout-general training, the others their own.
SEEDS = {
    "rects": (1_000_000, 1_010_000),
    "touching": (2_000_000, 2_010_000),
    "overlapping": (3_000_000, 3_010_000),
    "compound": (4_000_000, 4_010_000),
}
KEEP = (
    "episodes",
    "success_rate",
    "collision_rate",
    "timeout_rate",
    "stuck_rate",
    "spl",
    "optimality_ratio",
    "mean_path_length",
    "unreachable",
    "shield_decisions",
    "shield_interventions",
    "shield_unresolved",
    "recoveries",
    "recovery_steps",
)
#: Env keys the benchmark sets itself (the rest come from the checkpoint's training env).
OWN_KEYS = ("layout", "start", "target", "dynamic", "layout_seeds", "random_layout", "compile")


def base_env(ckpt: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """FieldEnv keyword arguments of the checkpoint's training env (less the benchmark's own keys), and its
    ``random_layout`` section (``{}`` when it has none)."""
    cfg = trained_env(ckpt) or {}
    kw = {k: v for k, v in env_kwargs(cfg).items() if k not in OWN_KEYS}
    return kw, dict(cfg.get("random_layout") or {})


def row(policy: Any, kw: dict[str, Any], pairs: int, seed: int) -> dict[str, Any]:
    """The eval.json row of ``policy`` on ``pairs`` random start/target pairs (plus the intervention rate)."""
    res = evaluate(policy, kw, targets=["random"], episodes=pairs, seed=seed)["targets"]["random"]
    out = {k: res[k] for k in KEEP if k in res}
    if out.get("shield_decisions"):
        out["shield_intervention_rate"] = round(out["shield_interventions"] / out["shield_decisions"], 5)
        if "recovery_steps" in out:  # share of decisions made by the recovery (sampled or the planner's)
            out["recovery_decision_rate"] = round(out["recovery_steps"] / out["shield_decisions"], 5)
    return out


def families(args: argparse.Namespace, layout: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """``(key, random_layout)`` per generator x obstacle count x side range; the key names what differs from
    the checkpoint's training fields."""
    counts = [int(k) for k in args.num_obstacles.split(",")] if args.num_obstacles else [None]
    sizes = [tuple(float(v) for v in s.split(":")) for s in args.sizes.split(",")] if args.sizes else [None]
    out = []
    for gen in args.generators.split(","):
        if gen not in GENERATORS:
            raise SystemExit(f"--generators: unknown generator {gen!r} (one of {', '.join(GENERATORS)})")
        for k in counts:
            for sz in sizes:
                spec = {**layout, "generator": gen}
                key = gen
                if k is not None:
                    spec["num_obstacles"], key = k, f"{key}/k{k}"
                if sz is not None:
                    spec["min_size"], spec["max_size"] = sz
                    key = f"{key}/s{sz[0]:g}-{sz[1]:g}"
                out.append((key, spec))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", type=Path, default=DEMO)
    parser.add_argument("--pairs", type=int, default=1000, help="random start/target pairs per row")
    parser.add_argument("--generators", default=",".join(GENERATORS), help="comma-separated generator names")
    parser.add_argument("--dynamic", choices=("both", "static", "moving"), default="both")
    parser.add_argument("--num-obstacles", default="", help="comma-separated counts (default: the checkpoint's)")
    parser.add_argument("--sizes", default="", help="comma-separated min:max side ranges (default: the checkpoint's)")
    parser.add_argument("--no-expert", action="store_true", help="leave out the exact expert's rows")
    parser.add_argument("--recovery", action="store_true", help="add rows with the shield and the stuck recovery")
    parser.add_argument(
        "--recovery-by", default="sample", help="comma-separated eval.recovery_by values of the recovery rows"
    )
    parser.add_argument("--expert-clearance", type=float, default=5.0)
    parser.add_argument("--seed", type=int, default=12, help="env seed: the same pairs for every policy")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("rsac_rl").setLevel(logging.WARNING)
    torch.set_num_threads(args.threads)
    ckpt = read_checkpoint(args.checkpoint)
    actor, meta = load_policy(ckpt)
    kw, layout = base_env(ckpt)
    train = trained_env(ckpt) or {}
    modes = {"both": (False, True), "static": (False,), "moving": (True,)}[args.dynamic]
    out: dict[str, Any] = {
        "benchmark": "field_generators",
        "checkpoint": str(args.checkpoint),
        "algo": meta.get("algo", "rsac"),
        "trained_on": {k: train.get(k) for k in ("layout", "layout_seeds", "random_layout", "dynamic")},
        "pairs": args.pairs,
        "seed": args.seed,
        "env": {k: v for k, v in kw.items() if k != "reward"},
        "fields": {},
    }
    t_all = time.perf_counter()
    with torch.no_grad():
        for key, spec in families(args, layout):
            seeds = SEEDS[spec["generator"]]
            fam: dict[str, Any] = {"random_layout": spec, "layout_seeds": list(seeds)}
            for dyn in modes:
                t0 = time.perf_counter()
                env = {**kw, "layout": "random", "layout_seeds": list(seeds), "random_layout": spec, "dynamic": dyn}
                rows = {"policy": row(actor, env, args.pairs, args.seed)}
                rows["shielded"] = row(SafetyShield(actor), env, args.pairs, args.seed)
                for by in args.recovery_by.split(",") if args.recovery else ():  # eval.recovery=true eval.shield=true
                    name = "shielded_recovery" if by == "sample" else f"shielded_recovery_{by}"
                    rows[name] = row(wear(actor, True, True, by), env, args.pairs, args.seed)
                if not args.no_expert:
                    rows["expert"] = row(EnvBoundExpert(clearance=args.expert_clearance), env, args.pairs, args.seed)
                rows["wall_s"] = round(time.perf_counter() - t0, 1)
                fam["moving" if dyn else "static"] = rows
            out["fields"][key] = fam
    out["wall_s"] = round(time.perf_counter() - t_all, 1)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
