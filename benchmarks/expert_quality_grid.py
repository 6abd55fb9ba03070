"""The expert-quality table of issue #15 from a ``+experiment=expert_quality`` sweep directory, as JSON: per
``expert.kind``, the expert's own optimality ratio at the grid's target, and over seeds the ratio (and success)
of the policy after pre-training (``eval_pretrained.json``) and after RL (``eval.json``), with rliable's
stratified-bootstrap 95 % CIs (IQM from 5 runs on, else the mean: :mod:`rsac_rl.analysis.stats`), plus the
per-seed change RL made (after RL - pre-trained).

    python benchmarks/expert_quality_grid.py multirun/expert_quality/<date> [MORE_SWEEPS ...] [--expert-json FILE]
    python benchmarks/expert_quality_grid.py multirun/mechanisms_headings/<date> --group arm --reference full

``--group arm``: one row per ``arm`` tag instead of per expert kind (e.g. ``+experiment=mechanisms_headings``:
one expert, four arms), each with the per-seed difference of its after-RL ratio from the ``--reference`` arm's
(paired by seed: the same seed gives the same demonstrations).

``--row KEY``: the eval.json row to tabulate (default: the first; e.g. ``--row random`` for the random
start/target pairs of ``+experiment=ablation_generalist``, where success and SPL are the figures that move: their
CIs and RL's change in them are given too, and the expert's ratio is left out; with other rows in eval.json, the
number of those fixed targets each seed reached before and after RL, with CIs, and paired with ``--reference``).

``--markdown FILE``: the table as markdown too (``make paper`` writes ``report/before_after_<grid>.md``).

``--expert-json``: a ``benchmarks/expert_quality.py`` result holding each kind's ratio (else the expert is
evaluated here, one deterministic episode per kind, as ``rsac-eval policy=expert expert.kind=KIND`` would).
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path

from omegaconf import OmegaConf

from rsac_rl.analysis.runs import load_run
from rsac_rl.analysis.stats import bootstrap_ci, statistic_for


def expert_ratio(kind: str, target: list[float], cfg: dict) -> float:
    """The expert's optimality ratio for one deterministic episode from the grid's start to ``target``."""
    from rsac_rl.configs import env_kwargs
    from rsac_rl.evaluation.evaluate import evaluate
    from rsac_rl.planning.expert import EnvBoundExpert

    e = cfg["expert"]
    expert = EnvBoundExpert(kind, clearance=e["clearance"], kind_noise=e["kind_noise"], headings=e["headings"])
    row = evaluate(expert, env_kwargs(OmegaConf.create(cfg["env"])), targets=[target], episodes=1, seed=0)["targets"]
    return next(iter(row.values()))["optimality_ratio"]


def ci(values: list[float | None]) -> dict | None:
    """The rliable point estimate and 95 % CI of the non-None ``values`` (None: there are none), to 6 decimals:
    the tables print 3, and rounding to 4 first moved some last digits (-0.00147 -> -0.0015 -> -0.002)."""
    values = [v for v in values if v is not None]
    if not values:
        return None
    point, lo, hi = bootstrap_ci(values)
    return {"point": round(point, 6), "lo": round(lo, 6), "hi": round(hi, 6), "stat": statistic_for(len(values))}


def load_runs(sweeps: list[Path], group: str, row: str | None) -> tuple[dict[str, list[dict]], dict[str, dict]]:
    """Per group key (expert kind or arm tag): each run's seed, its ``row`` of eval.json after RL and of
    eval_pretrained.json (None metrics without one), and how many of its other fixed rows it reached
    before / after RL; and one config per group."""
    runs: dict[str, list[dict]] = defaultdict(list)
    cfgs: dict[str, dict] = {}
    # the run dirs one level below each sweep, in path order (the order the CIs' bootstrap sees the seeds in)
    for path in sorted(e.parent for sweep in sweeps for e in sweep.glob("*/eval.json")):
        run = load_run(path, rollouts=False)
        cfg = OmegaConf.to_container(run.config, resolve=True)
        kind = cfg["expert"]["kind"] if group == "expert" else cfg.get("arm") or "untagged"
        after = run.eval["targets"]
        key = row or next(iter(after))
        pre_file = run.path / "eval_pretrained.json"  # absent without eval.pretrained=true (or without pre-training)
        none = {key: {"optimality_ratio": None, "success_rate": None, "spl": None}}
        before = json.loads(pre_file.read_text())["targets"] if pre_file.is_file() else none
        reached = [sum(r.get("success_rate") == 1.0 for k, r in t.items() if k != "random") for t in (before, after)]
        runs[kind].append({"seed": cfg["seed"], "after": after[key], "before": before[key], "target": key,
                           "fixed_targets_reached": reached, "rows": len(after)})  # fmt: skip
        cfgs[kind] = cfg
    return runs, cfgs


def group_table(rows: list[dict], ratio: float | None) -> dict:
    """One row of the table: ratios before / after RL and RL's change (paired by run), success, SPL and
    collisions before / after RL and their change, fixed targets reached (with other rows), each with a CI."""
    pre = [r["before"]["optimality_ratio"] for r in rows]
    post = [r["after"]["optimality_ratio"] for r in rows]
    change = [b - a for a, b in zip(pre, post, strict=True) if a is not None and b is not None]
    out = {
        "target": rows[0]["target"],
        "seeds": [r["seed"] for r in rows],
        "expert_ratio": ratio,
        "pretrained_ratio": ci(pre),
        "after_rl_ratio": ci(post),
        "after_rl_ratio_runs": sum(p is not None for p in post),  # runs that reached the target
        "rl_change": ci(change),
        "after_rl_shorter_than_expert": None if ratio is None else sum(p is not None and p < ratio for p in post),
        "after_rl_shorter_than_pretrained": sum(c < 0 for c in change),
        "pretrained_success": [r["before"]["success_rate"] for r in rows],
        "after_rl_success": [r["after"]["success_rate"] for r in rows],
        "per_seed": {"pretrained": pre, "after_rl": post},
    }
    if rows[0]["rows"] > 1:  # other rows: how many fixed targets each seed reached (success 1.0), before / after RL
        reached = [r["fixed_targets_reached"] for r in rows]
        out["fixed_targets_reached"] = reached
        out["fixed_targets_reached_pretrained"] = ci([n for n, _ in reached])
        out["fixed_targets_reached_after_rl"] = ci([n for _, n in reached])
    for metric in ("success_rate", "spl", "collision_rate"):
        a = [r["before"].get(metric) for r in rows]
        b = [r["after"].get(metric) for r in rows]
        out[f"pretrained_{metric}"] = ci(a)
        out[f"after_rl_{metric}"] = ci(b)
        out[f"rl_change_{metric}"] = ci([y - x for x, y in zip(a, b, strict=True) if None not in (x, y)])
    return out


def add_paired(kinds: dict[str, dict], runs: dict[str, list[dict]], reference: str) -> None:
    """``after_rl_[success_|fixed_targets_]minus_<reference>``: per arm, the after-RL ratio (success, fixed
    targets reached) minus the reference arm's, paired by seed (the seeds where both have a value)."""
    paired = {"": lambda r: r["after"]["optimality_ratio"], "success_": lambda r: r["after"]["success_rate"]}
    if "fixed_targets_reached" in kinds[reference]:
        paired["fixed_targets_"] = lambda r: r["fixed_targets_reached"][1]
    for name, value in paired.items():
        ref = {r["seed"]: value(r) for r in runs[reference]}
        for kind, rows in runs.items():
            pairs = [(value(r), ref.get(r["seed"])) for r in rows]
            diff = [a - b for a, b in pairs if a is not None and b is not None]
            if kind != reference and diff:
                kinds[kind][f"after_rl_{name}minus_{reference}"] = ci(diff)


def _cell(c: dict | None, signed: bool = False) -> str:
    if c is None:
        return "—"
    f = "{:+.3f}" if signed else "{:.3f}"
    return f"{f.format(c['point'])} [{f.format(c['lo'])}, {f.format(c['hi'])}]"


def markdown(out: dict, reference: str | None) -> str:
    """The table as markdown: one row per expert kind / arm, cells ``point [95 % CI]`` (rliable; IQM from 5
    runs on)."""
    ref = f"after RL minus {reference} (paired)"
    head = ["", "runs", "expert ratio", "ratio pre-trained", "ratio after RL (arrived)", "RL's change", ref,
            "success pre-trained", "success after RL", "success minus " + str(reference),
            "collisions pre-trained → after RL"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for kind, k in out["kinds"].items():
        runs = len(k["seeds"])
        ratio = "—" if k["expert_ratio"] is None else f"{k['expert_ratio']:.3f}"
        collisions = f"{_cell(k['pretrained_collision_rate'])} → {_cell(k['after_rl_collision_rate'])}"
        cells = [kind, str(runs), ratio, _cell(k["pretrained_ratio"]),
                 f"{_cell(k['after_rl_ratio'])} ({k['after_rl_ratio_runs']}/{runs})", _cell(k["rl_change"], True),
                 _cell(k.get(f"after_rl_minus_{reference}"), True), _cell(k["pretrained_success_rate"]),
                 _cell(k["after_rl_success_rate"]), _cell(k.get(f"after_rl_success_minus_{reference}"), True),
                 collisions]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("sweep", type=Path, nargs="+", help="sweep directories (their runs are pooled)")
    parser.add_argument("--expert-json", type=Path, default=None)
    parser.add_argument("--group", choices=("expert", "arm"), default="expert", help="one row per expert kind or arm")
    parser.add_argument("--reference", default=None, help="with --group arm: the arm the others are compared to")
    parser.add_argument("--row", default=None, help="the eval.json row (target key) to tabulate; default: the first")
    parser.add_argument("--markdown", type=Path, default=None, help="also write the table as markdown here")
    args = parser.parse_args()
    runs, cfgs = load_runs(args.sweep, args.group, args.row)
    if not runs:
        parser.error(f"no run with an eval.json one level below {[str(p) for p in args.sweep]}")
    if args.reference is not None and args.reference not in runs:
        parser.error(f"--reference {args.reference!r} is none of the groups {sorted(runs)}")
    given = json.loads(args.expert_json.read_text())["kinds"] if args.expert_json else {}
    out: dict = {"benchmark": "expert_quality_grid", "sweep": [str(p) for p in args.sweep], "group": args.group}
    out["kinds"] = {}
    ratios: dict[str, float | None] = {}
    for kind, rows in runs.items():
        expert = cfgs[kind]["expert"]["kind"]
        if rows[0]["target"] == "random":  # many pairs: no one expert episode to compare with
            ratios[expert] = None
        elif expert not in ratios:
            target = [float(v) for v in rows[0]["target"].split(",")]
            known = given[expert]["summary"]["ratio_500_500"] if expert in given else None
            ratios[expert] = known if known is not None else expert_ratio(expert, target, cfgs[kind])
        out["kinds"][kind] = group_table(rows, ratios[expert])
    if args.reference is not None:
        add_paired(out["kinds"], runs, args.reference)
    print(json.dumps(out, indent=1))
    if args.markdown is not None:
        args.markdown.write_text(markdown(out, args.reference))


if __name__ == "__main__":
    main()
