"""The real-field generalist's table (issue #27), as JSON: a ``+experiment=generalist_fields`` checkpoint on the
shipped fields (``conf/fields/*.geojson``) and on held-out generated fields (``polygons``, ``orchard``,
``farmyard``, seeds from 1,000,000: training draws ``[0, 1000000)``) and on the rectangle world's four
generators in metres (``rect_world/rects|touching|overlapping|compound``: never seen in training), static and
moving, ``--pairs`` random start/target pairs per row (a generated row: ``--fields`` fields with
``pairs / fields`` pairs each). ``--trained-fields RUN/checkpoints/demos.pt`` adds rows of the fields the run
trained on (``trained/<kind>``, the most visited first): the gap to the held-out rows is what it memorised.

Columns per row: the policy alone, shielded (``eval.shield=true``) and with the planner taking over stuck
robots (``eval.shield=true eval.recovery=true eval.recovery_by=expert``): success, collision, timeout and
stuck rates, SPL, the optimality ratio, the shield's interventions and the takeovers. The env is the
checkpoint's training env (metres, lidar, step length) on the row's field.

    python benchmarks/generalist_fields.py --checkpoint outputs/generalist_fields/seed0/checkpoints/last.pt
        [--pairs 1000] [--fields 20] [--rows all|shipped|generated] [--dynamic both|static|moving]
        [--modes alone,shielded,takeover] [--label NAME]
    python benchmarks/generalist_fields.py --checkpoint RUNS/seed*/checkpoints/last.pt ...   # seeds: IQM, 95 % CI
    python benchmarks/generalist_fields.py --markdown benchmarks/results/generalist_fields_<commit>.json
"""

from __future__ import annotations

import argparse
import json
import logging
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import torch

from rsac_rl.analysis.stats import bootstrap_ci
from rsac_rl.envs.generators import GENERATORS
from rsac_rl.envs.layouts import RandomLayoutSpec, random_layout
from rsac_rl.evaluation.checkpoint import load_policy, read_checkpoint, trained_env
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.fields import Field
from rsac_rl.fields.generators import KINDS
from rsac_rl.safety import wear

sys.path.insert(0, str(Path(__file__).parent))
from field_generators import base_env  # noqa: E402  (the checkpoint's env less the keys a benchmark sets)

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = ("f2c_test_parcel", "orchard", "farmyard")
#: Held-out generated fields: seeds from here on (``generalist_fields`` trains on ``[0, 1000000)``).
HELD_OUT = 1_000_000
#: The rectangle world (600 x 600 units, the paper's 5-unit step) in metres for this robot's 1 m step.
RECT_SCALE = 0.2
#: The three ways of running the policy: (name, eval.shield, eval.recovery).
MODES = (("alone", False, False), ("shielded", True, False), ("takeover", True, True))
#: Counts summed over a row's fields (rates are recomputed from them).
COUNTS = ("success", "collision", "timeout", "stuck", "shield_decisions", "shield_interventions",
          "shield_unresolved", "recoveries", "recovery_steps")  # fmt: skip


def _counts(res: dict[str, Any]) -> dict[str, float]:
    """One eval.json row as counts (episodes, endings, SPL sum, path and optimum sums of the successes)."""
    n = int(res["episodes"])
    c = {"episodes": n, "spl_sum": res["spl"] * n}
    for k in ("success", "collision", "timeout", "stuck"):
        c[k] = round(res[f"{k}_rate"] * n)
    ok = c["success"]
    c["path_sum"] = res["mean_path_length"] * ok if ok else 0.0
    c["opt_sum"] = res.get("optimal_path_length_success", 0.0) * ok if ok else 0.0
    for k in COUNTS[4:]:
        c[k] = res.get(k, 0)
    return c


def _rates(total: dict[str, float]) -> dict[str, Any]:
    n = total["episodes"]
    out: dict[str, Any] = {"episodes": int(n)}
    for k in ("success", "collision", "timeout", "stuck"):
        out[f"{k}_rate"] = round(total[k] / n, 4)
    out["spl"] = round(total["spl_sum"] / n, 4)
    out["optimality_ratio"] = round(total["path_sum"] / total["opt_sum"], 4) if total["opt_sum"] else None
    for k in COUNTS[4:]:
        if total.get(k):
            out[k] = int(total[k])
    return out


def score(
    policy: Any, kw: dict[str, Any], layouts: list[str], pairs: list[int], seed: int, sampled: bool = False
) -> dict[str, Any]:
    """``policy`` on ``pairs[i]`` random pairs of ``layouts[i]``, summed into one row (``sampled``: actions
    drawn from the policy's distribution instead of its deterministic mode)."""
    total: dict[str, float] = {}
    for layout, n in zip(layouts, pairs, strict=True):
        res = evaluate(policy, {**kw, "layout": layout}, targets=["random"], episodes=n, seed=seed,
                       deterministic=not sampled)["targets"]  # fmt: skip
        for k, v in _counts(res["random"]).items():
            total[k] = total.get(k, 0) + v
    return _rates(total)


def rect_world_field(generator: str, seed: int) -> Field:
    """Field ``seed`` of a rectangle-world generator (``rects``, ``touching``, ``overlapping``, ``compound``:
    8 rectangles of 30-120 units in the 600 x 600 field) in metres at :data:`RECT_SCALE` (120 m x 120 m, sides
    6-24 m; the paper's 5-unit step is this robot's 1 m step)."""
    spec = RandomLayoutSpec(generator=generator)
    boxes = [tuple(v * RECT_SCALE for v in r) for r in random_layout(seed, spec).obstacles]
    side = spec.width * RECT_SCALE
    return Field.rectangle(side, spec.height * RECT_SCALE, boxes, name=f"{generator}_m:{seed}")


def trained_seeds(demos: Path) -> list[int]:
    """The generated fields a run's demonstrations (``checkpoints/demos.pt``: its expert demos and DAgger
    rollouts, with ``layout_seed``) ran in, most visited first: its *training* fields, beside the held-out."""
    seeds = torch.load(demos, weights_only=False)["layout_seed"].flatten()
    values, counts = seeds[seeds >= 0].unique(return_counts=True)
    return [int(values[i]) for i in counts.argsort(descending=True, stable=True)]


def rows(args: argparse.Namespace) -> list[tuple[str, list[Any], list[int]]]:
    """``(name, layouts, pairs per layout)`` of every row."""
    out: list[tuple[str, list[Any], list[int]]] = []
    per = [args.pairs // args.fields + (i < args.pairs % args.fields) for i in range(args.fields)]  # a kind's fields
    if args.rows in ("all", "shipped", "fields"):
        out += [(f"shipped/{n}", [str(ROOT / "conf" / "fields" / f"{n}.geojson")], [args.pairs]) for n in SHIPPED]
    if args.rows in ("all", "generated", "fields"):
        for kind in KINDS:
            out.append((f"held_out/{kind}", [f"{kind}:{HELD_OUT + i}" for i in range(args.fields)], per))
    if args.trained_fields:
        seeds = trained_seeds(args.trained_fields)
        for k, kind in enumerate(KINDS):
            mine = [s for s in seeds if s % len(KINDS) == k][: args.fields]
            if len(mine) < args.fields:
                raise SystemExit(f"{args.trained_fields} holds {len(mine)} {kind} fields, fewer than --fields")
            out.append((f"trained/{kind}", [f"{kind}:{s}" for s in mine], per))
    if args.rows in ("all", "rect_world"):
        for gen in GENERATORS:
            out.append((f"rect_world/{gen}", [rect_world_field(gen, HELD_OUT + i) for i in range(args.fields)], per))
    return out


def summary(per_seed: list[dict[str, Any]]) -> dict[str, Any]:
    """Per row and mode, over the checkpoints (seeds): rliable's IQM with its 95 % stratified-bootstrap CI of
    each rate and the SPL (``[point, lo, hi]``), and the per-seed values."""
    out: dict[str, Any] = {}
    for name in per_seed[0]:
        out[name] = {}
        for mode in per_seed[0][name]:
            if mode == "wall_s":
                continue
            cell = {}
            for key in ("success_rate", "collision_rate", "stuck_rate", "spl"):
                vals = [s[name][mode][key] for s in per_seed]
                cell[key] = [round(v, 4) for v in bootstrap_ci(vals, statistic="iqm")]
                cell[f"{key}_seeds"] = vals
            out[name][mode] = cell
    return out


def merge(parts: list[dict[str, Any]], label: str | None = None) -> dict[str, Any]:
    """One-checkpoint results (the same pairs and env seed; one per training seed) as one multi-seed result,
    over the rows every part has."""
    for p in parts[1:]:
        if (p["pairs"], p["seed"]) != (parts[0]["pairs"], parts[0]["seed"]):
            raise ValueError("--merge: the results differ in pairs or env seed")
    common = [n for n in parts[0]["rows"] if all(n in p["rows"] for p in parts)]
    out = {k: v for k, v in parts[0].items() if k not in ("rows", "checkpoints", "wall_s", "label", "commit")}
    out["label"] = label if label is not None else parts[0].get("label")
    out["checkpoints"] = [c for p in parts for c in p["checkpoints"]]
    out["commits"] = sorted({p["commit"] for p in parts})
    out["wall_s"] = [p["wall_s"] for p in parts]
    out["seeds"] = [{n: p["rows"][n] for n in common} for p in parts]
    out["summary"] = summary(out["seeds"])
    return out


def _cell(c: dict[str, Any], key: str, pct: bool | None = None) -> str:
    """``value`` or, for a seeds summary, ``IQM [lo, hi]`` (rates in %, the SPL as a fraction)."""
    v = c[key]
    pct = key != "spl" if pct is None else pct
    f = (lambda x: f"{100 * x:.1f}") if pct else (lambda x: f"{x:.3f}")  # noqa: E731
    if isinstance(v, list):
        return f"{f(v[0])} [{f(v[1])}, {f(v[2])}]" + (" %" if pct else "")
    return f(v) + (" %" if pct else "")


def markdown(results: list[dict[str, Any]]) -> str:
    """The table of result JSONs side by side (one column block per result and mode, headed by its label):
    one line per row, success / collisions / stuck / SPL (with several checkpoints: the IQM over them and its
    95 % CI); rows missing from a result are left empty."""
    tables = [d.get("summary") or d["rows"] for d in results]
    cols = []
    for d, table in zip(results, tables, strict=True):
        modes = [m for m, _, _ in MODES if m in next(iter(table.values()))]
        cols += [(table, m, f"{d.get('label') or ''} {m}".strip()) for m in modes]
    head = "| field | obstacles | " + " | ".join(
        f"{name}: success, collisions{', stuck' if m == 'alone' else ''}, SPL" for _, m, name in cols
    )
    lines = [head + " |", "|---|---|" + "---|" * len(cols)]
    names = list(dict.fromkeys(n for t in tables for n in t))
    for name in names:
        field, motion = name.rsplit("/", 1)
        cells = [field, motion]
        for table, m, _ in cols:
            row = table.get(name)
            keys = ["success_rate", "collision_rate"] + (["stuck_rate"] if m == "alone" else [])
            cells.append("" if row is None else ", ".join([_cell(row[m], k) for k in keys + ["spl"]]))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def score_checkpoint(path: Path, args: argparse.Namespace, modes: list[tuple[str, bool, bool]]) -> dict[str, Any]:
    """Every row of one checkpoint: ``{row: {mode: rates, "wall_s": s}}``."""
    ckpt = read_checkpoint(path)
    actor, _ = load_policy(ckpt)
    kw, _ = base_env(ckpt)
    out: dict[str, Any] = {}
    dyns = {"both": (False, True), "static": (False,), "moving": (True,)}[args.dynamic]
    with torch.no_grad():
        for name, layouts, pairs in rows(args):
            for dyn in dyns:
                t0 = time.perf_counter()
                env = {**kw, "dynamic": dyn, "start": "random", "target": "random"}
                row = {m: score(wear(actor, sh, rec, "expert"), env, layouts, pairs, args.seed, args.sampled)
                       for m, sh, rec in modes}  # fmt: skip
                row["wall_s"] = round(time.perf_counter() - t0, 1)
                out[f"{name}/{'moving' if dyn else 'static'}"] = row
                logging.getLogger("rsac_rl").warning("%s %s %s: %s", path, name, dyn, json.dumps(row))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--markdown", type=Path, nargs="+", help="print the table of these result JSONs and stop")
    parser.add_argument("--checkpoint", type=Path, nargs="+", help="one or more (seeds: the table's IQM over them)")
    parser.add_argument("--pairs", type=int, default=1000, help="random start/target pairs per row")
    parser.add_argument("--fields", type=int, default=20, help="held-out generated fields per kind")
    parser.add_argument("--rows", choices=("all", "fields", "shipped", "generated", "rect_world"), default="all")
    parser.add_argument(
        "--trained-fields",
        type=Path,
        default=None,
        help="a run's checkpoints/demos.pt: also score --fields of its training fields per kind",
    )
    parser.add_argument("--dynamic", choices=("both", "static", "moving"), default="both")
    parser.add_argument("--modes", default="alone,shielded,takeover", help="comma-separated: alone,shielded,takeover")
    parser.add_argument("--seed", type=int, default=12, help="env seed: the same pairs for every mode")
    parser.add_argument("--sampled", action="store_true", help="sample the policy's actions (default: its mode)")
    parser.add_argument("--label", default=None, help="the policy's name in the table (e.g. the arm)")
    parser.add_argument("--merge", type=Path, nargs="+", help="join one-checkpoint result JSONs (seeds) and stop")
    args = parser.parse_args()
    if args.markdown:
        print(markdown([json.loads(p.read_text()) for p in args.markdown]))
        return
    if args.merge:
        print(json.dumps(merge([json.loads(p.read_text()) for p in args.merge], args.label), indent=1))
        return
    if not args.checkpoint:
        parser.error("--checkpoint is required")
    modes = [m for m in MODES if m[0] in args.modes.split(",")]
    logging.basicConfig(level=logging.WARNING)
    logging.getLogger("rsac_rl").setLevel(logging.WARNING)
    torch.set_num_threads(1)
    ckpt = read_checkpoint(args.checkpoint[0])
    _, meta = load_policy(ckpt)
    train = trained_env(ckpt) or {}
    kw, _ = base_env(ckpt)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT)
    out: dict[str, Any] = {
        "benchmark": "generalist_fields",
        "label": args.label,
        "commit": commit.stdout.strip(),
        "checkpoints": [str(c) for c in args.checkpoint],
        "algo": meta.get("algo", "rsac"),
        "trained_on": {
            k: train.get(k) for k in ("layout", "layout_seeds", "random_layout", "dynamic", "map_observation")
        },
        "pairs": args.pairs,
        "seed": args.seed,
        "actions": "sampled" if args.sampled else "deterministic",
        "env": {k: v for k, v in kw.items() if k != "reward"},
    }
    t_all = time.perf_counter()
    per_seed = [score_checkpoint(c, args, modes) for c in args.checkpoint]
    if len(per_seed) == 1:
        out["rows"] = per_seed[0]
    else:
        out["seeds"] = per_seed
        out["summary"] = summary(per_seed)
    out["wall_s"] = round(time.perf_counter() - t_all, 1)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
