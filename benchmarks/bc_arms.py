"""Join pre-training-only arms' scores into one results file, paired by seed (issue #28).

Each arm is a set of runs trained with ``collector.total_frames=0`` (BC and DAgger only) and scored by
``generalist_fields.py --checkpoint RUN/checkpoints/pretrained.pt --modes alone ...``; this reads those
JSONs, pairs every arm's runs with the baseline's by their training seed and writes per run the policy
alone's numbers per row, the pre-training's wall time and the arm's keys, then per seed and on average each
arm minus the baseline, and (with ``--trained-fields`` rows) each run's trained minus held-out success.

    python benchmarks/bc_arms.py --baseline B=B2.json,B3.json --arm W=W2.json,W3.json \
        --describe "B=fifth-round pre-training" --describe "W=model.hidden=512" [--name NAME]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from rsac_rl.evaluation.checkpoint import read_checkpoint
from rsac_rl.fields.generators import KINDS

sys.path.insert(0, str(Path(__file__).parent))
from bc_fit import head_commit  # noqa: E402

KEYS = ("success_rate", "collision_rate", "stuck_rate", "spl")


def last_scalar(run: Path, name: str) -> float | None:
    """The last value the run logged under ``time/<name>`` (its CSV logger), or None."""
    path = run / "logs" / "train" / "scalars" / "time" / f"{name}.csv"
    if not path.is_file():
        return None
    return round(float(path.read_text().strip().splitlines()[-1].split(",")[-1]), 1)


def read_run(eval_json: Path) -> dict[str, Any]:
    """One scored run: its seed, model and expert keys, pre-training times and the alone numbers per row."""
    scores = json.loads(eval_json.read_text())
    if scores.get("benchmark") != "generalist_fields" or len(scores.get("checkpoints", [])) != 1:
        raise SystemExit(f"{eval_json}: not one checkpoint's generalist_fields.py JSON")
    ckpt_path = Path(scores["checkpoints"][0])
    cfg = read_checkpoint(ckpt_path)["cfg"]
    run = ckpt_path.parents[1]
    return {
        "eval_json": str(eval_json),
        "seed": int(cfg["seed"]),
        "model": {k: cfg["model"].get(k) for k in ("hidden", "depth", "residual")},
        "expert": {k: cfg["expert"].get(k) for k in ("frames", "dagger_rounds", "dagger_steps", "slot_lifetime")},
        "pretrain_s": last_scalar(run, "pretrain_s"),
        "expert_collect_s": last_scalar(run, "expert_collect_s"),
        "eval_commit": scores.get("commit"),
        "alone": {row: {k: v["alone"][k] for k in KEYS} for row, v in scores["rows"].items()},
    }


def minus(a: dict[str, Any], b: dict[str, Any]) -> dict[str, dict[str, float]]:
    """Row by row ``a - b`` of the alone numbers (rows in both, the trained-field rows left out)."""
    rows = [r for r in b if r in a and not r.startswith("trained/")]
    return {r: {k: round(a[r][k] - b[r][k], 4) for k in KEYS} for r in rows}


def mean_of(diffs: list[dict[str, dict[str, float]]]) -> dict[str, dict[str, float]]:
    """The mean over seeds of paired differences."""
    rows = set.intersection(*(set(d) for d in diffs))
    return {r: {k: round(sum(d[r][k] for d in diffs) / len(diffs), 4) for k in KEYS} for r in sorted(rows)}


def trained_gap(alone: dict[str, Any]) -> dict[str, float]:
    """Success on the run's own training fields minus on held-out fields, per kind (where both were scored)."""
    out = {}
    for kind in KINDS:
        t, h = alone.get(f"trained/{kind}/static"), alone.get(f"held_out/{kind}/static")
        if t and h:
            out[kind] = round(t["success_rate"] - h["success_rate"], 4)
    return out


def parse_arm(text: str) -> tuple[str, list[Path]]:
    name, _, files = text.partition("=")
    if not name or not files:
        raise SystemExit(f"an arm is NAME=EVAL.json[,EVAL.json...], got {text!r}")
    return name, [Path(f) for f in files.split(",")]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--baseline", required=True, help="NAME=EVAL.json,... (generalist_fields.py JSONs)")
    parser.add_argument("--arm", action="append", required=True, help="NAME=EVAL.json,... (repeatable)")
    parser.add_argument("--describe", action="append", default=[], help="NAME=what the arm changes")
    parser.add_argument("--name", default="policy_alone_bc_arms", help="the results file's benchmark name")
    args = parser.parse_args()
    base_name, base_files = parse_arm(args.baseline)
    arms = dict(parse_arm(a) for a in args.arm)
    runs = {name: [read_run(f) for f in files] for name, files in [(base_name, base_files), *arms.items()]}
    base = {r["seed"]: r for r in runs[base_name]}
    out: dict[str, Any] = {
        "benchmark": args.name,
        "commit": head_commit(),
        "baseline": base_name,
        "arms": dict(d.partition("=")[::2] for d in args.describe),
        "runs": {name: {f"seed{r['seed']}": r for r in rs} for name, rs in runs.items()},
        "minus_baseline": {},
        "trained_minus_held_out_success": {
            name: {f"seed{r['seed']}": trained_gap(r["alone"]) for r in rs} for name, rs in runs.items()
        },
    }
    for name in arms:
        paired = {
            f"seed{r['seed']}": minus(r["alone"], base[r["seed"]]["alone"]) for r in runs[name] if r["seed"] in base
        }
        if not paired:
            raise SystemExit(f"arm {name}: no run shares a seed with the baseline {base_name}")
        out["minus_baseline"][name] = {**paired, "mean": mean_of(list(paired.values()))}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
