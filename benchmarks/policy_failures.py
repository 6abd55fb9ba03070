"""Pictures of where a policy alone fails (issue #28): a checkpoint on one field per row of the generalist
table, ``--episodes`` random start/target pairs; the failed episodes' paths (coloured by outcome: collision,
stuck / timeout) over the field, with the exact shortest path of the first. One PNG per field, and a JSON of
what each picture shows (episodes, failures by kind).

    python benchmarks/policy_failures.py --checkpoint RUN/checkpoints/last.pt --out benchmarks/results/DIR
        [--fields shipped/orchard,held_out/farmyard:1000000,rect_world/touching:1000000] [--episodes 200]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import torch

from rsac_rl.analysis.trajectory_figures import plot_episodes
from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.checkpoint import load_policy, read_checkpoint
from rsac_rl.evaluation.evaluate import evaluate

sys.path.insert(0, str(Path(__file__).parent))
from field_generators import base_env  # noqa: E402
from generalist_fields import ROOT, rect_world_field  # noqa: E402

DEFAULT = (
    "shipped/f2c_test_parcel,shipped/orchard,shipped/farmyard,held_out/farmyard:1000000,rect_world/touching:1000001"
)


def layout_of(name: str) -> object:
    """A row name (``shipped/NAME``, ``held_out/KIND:SEED``, ``rect_world/GENERATOR:SEED``) as a layout."""
    group, rest = name.split("/", 1)
    if group == "shipped":
        return str(ROOT / "conf" / "fields" / f"{rest}.geojson")
    if group == "held_out":
        return rest
    gen, seed = rest.split(":")
    return rect_world_field(gen, int(seed))


def stall_kinds(ep: object, near: float = 5.0, window: int = 20) -> dict[str, int]:
    """The stuck / timed-out episodes of rollout ``ep`` by where they ended: ``stopped_near_target`` (the
    robot stood still, within ``near`` m of the target), ``stopped_far`` (stood still farther away: in front
    of a wall or an obstacle) or ``moving`` (still moving at the end: a limit cycle). Standing still: moved
    less than 5 cm over the last ``window`` steps."""
    ok, coll = ep["success"].reshape(-1), ep["collision"].reshape(-1)  # type: ignore[index]
    pos, tgt, steps = ep["positions"], ep["target"], ep["steps"].reshape(-1)  # type: ignore[index]
    out = {"stopped_near_target": 0, "stopped_far": 0, "moving": 0}
    for i in (~ok & ~coll).nonzero().squeeze(-1).tolist():
        p = pos[i, : int(steps[i]) + 1]
        still = float((p[-1] - p[max(0, len(p) - window)]).norm()) < 0.05
        far = float((p[-1] - tgt[i]).norm()) >= near
        out["moving" if not still else "stopped_far" if far else "stopped_near_target"] += 1
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--fields", default=DEFAULT, help="comma-separated row names (see the module docstring)")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--dynamic", action="store_true", help="among moving obstacles")
    parser.add_argument("--shown", type=int, default=12, help="failed episodes drawn per picture")
    parser.add_argument("--seed", type=int, default=12)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    torch.set_num_threads(1)
    ckpt = read_checkpoint(args.checkpoint)
    actor, _ = load_policy(ckpt)
    kw, _ = base_env(ckpt)
    kw = {**kw, "dynamic": args.dynamic, "start": "random", "target": "random"}
    args.out.mkdir(parents=True, exist_ok=True)
    summary = {"checkpoint": str(args.checkpoint), "episodes": args.episodes, "dynamic": args.dynamic, "fields": {}}
    for name in args.fields.split(","):
        env_kw = {**kw, "layout": layout_of(name)}
        with torch.no_grad():
            res = evaluate(actor, env_kw, targets=["random"], episodes=args.episodes, seed=args.seed,
                           keep_rollouts=True)  # fmt: skip
        ep = res["rollouts"]["random"]
        ok = ep["success"].reshape(-1)
        coll = ep["collision"].reshape(-1)
        failed = (~ok).nonzero().squeeze(-1).tolist()
        env = FieldEnv(**{**env_kw, "num_envs": 1})
        fig = plot_episodes(ep, env, failed[: args.shown], title=f"{name}: {len(failed)} of {args.episodes} failed")
        png = args.out / (name.replace("/", "_").replace(":", "_") + ".png")
        fig.savefig(png, dpi=110)
        n_coll = int(coll.sum())
        summary["fields"][name] = {"png": png.name, "failed": len(failed), "collisions": n_coll,
                                   "stuck_or_timeout": len(failed) - n_coll, "stuck_by_kind": stall_kinds(ep),
                                   "drawn": failed[: args.shown]}  # fmt: skip
    (args.out / "failures.json").write_text(json.dumps(summary, indent=1))
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
