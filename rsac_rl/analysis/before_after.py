"""The before / after RL tables (issue #15; ``make paper``'s ``report/before_after_<grid>.{json,md}``, which the
report shows in each grid's section), from one or more sweep dirs whose runs are pooled.

Per group of runs (``expert.kind``, or the ``arm`` tag with ``group="arm"``): the expert's own optimality ratio
at the grid's target, and over seeds the ratio (and success, SPL, collisions) of the policy after pre-training
(``eval_pretrained.json``) and after RL (``eval.json``), with rliable's stratified-bootstrap 95 % CIs (IQM from
5 runs on, else the mean: :mod:`rsac_rl.analysis.stats`), plus the per-seed change RL made (after RL -
pre-trained). With a ``reference`` arm, each other arm's after-RL figures minus the reference's, paired by seed
(the same seed gives the same demonstrations).

``row``: the eval.json row to tabulate (default: the first; ``"random"`` for the random start/target pairs of
``+experiment=ablation_generalist``, where the expert's ratio is left out); with other rows in eval.json, the
number of those fixed targets each seed reached before and after RL is counted too.

The command line is ``rsac-report before-after`` (:mod:`rsac_rl.cli.report`); the JSON's ``benchmark`` key
stays ``expert_quality_grid``, the name of the script that made the tables in ``benchmarks/results/``. Example::

    from rsac_rl.analysis.before_after import before_after, markdown
    table = before_after(["multirun/paper/ablation"], group="arm", reference="full")
    print(markdown(table, "full"))
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

from rsac_rl.analysis.runs import find_runs, load_pretrained_eval, load_run
from rsac_rl.analysis.stats import bootstrap_ci, statistic_for

__all__ = [
    "BENCHMARK",
    "GROUPS",
    "add_paired",
    "before_after",
    "cell",
    "ci",
    "expert_ratio",
    "group_table",
    "load_groups",
    "markdown",
    "sweep_run_dirs",
]

#: The ``benchmark`` key of the table's JSON (the name of the script that made the tables of earlier commits).
BENCHMARK = "expert_quality_grid"
#: What a row of the table can stand for: an expert kind (``expert.kind``) or an ``arm`` tag.
GROUPS = ("expert", "arm")

#: One run of a group: seed, the tabulated row after / before RL, its key, fixed targets reached, rows.
RunRow = dict[str, Any]


def expert_ratio(kind: str, target: list[float], cfg: dict[str, Any]) -> float:
    """The expert's optimality ratio for one deterministic episode from the grid's start to ``target``, as
    ``rsac-eval policy=expert expert.kind=KIND`` would measure it (``cfg``: a run's resolved config)."""
    from rsac_rl.configs import env_kwargs
    from rsac_rl.evaluation.evaluate import evaluate
    from rsac_rl.planning.expert import EnvBoundExpert

    e = cfg["expert"]
    expert = EnvBoundExpert(kind, clearance=e["clearance"], kind_noise=e["kind_noise"], headings=e["headings"])
    row = evaluate(expert, env_kwargs(OmegaConf.create(cfg["env"])), targets=[target], episodes=1, seed=0)["targets"]
    return next(iter(row.values()))["optimality_ratio"]


def ci(values: Sequence[float | None]) -> dict[str, Any] | None:
    """The rliable point estimate and 95 % CI of the non-None ``values`` (None: there are none), to 6 decimals:
    the tables print 3, and rounding to 4 first moved some last digits (-0.00147 -> -0.0015 -> -0.002)."""
    kept = [v for v in values if v is not None]
    if not kept:
        return None
    point, lo, hi = bootstrap_ci(kept)
    return {"point": round(point, 6), "lo": round(lo, 6), "hi": round(hi, 6), "stat": statistic_for(len(kept))}


def sweep_run_dirs(sweeps: Sequence[str | Path]) -> list[Path]:
    """The run dirs one level below each sweep dir (its multirun jobs; :func:`~rsac_rl.analysis.runs.find_runs`
    keeps deeper ones, this table does not), pooled and sorted by path: the order the CIs' bootstrap sees the
    seeds in (``10/`` before ``2/``, as the tables of earlier commits were made)."""
    dirs: set[Path] = set()
    for sweep in sweeps:
        root = Path(sweep).expanduser().resolve()
        dirs.update(p for p in find_runs(root) if p.parent == root)
    return sorted(dirs)


def _run_row(after: dict[str, Any], before: dict[str, Any], key: str, seed: int) -> RunRow:
    """One run's entry: its ``key`` row after / before RL, and how many of the other fixed rows (not
    ``random``) it reached (success 1.0) before / after RL."""
    reached = [sum(r.get("success_rate") == 1.0 for k, r in t.items() if k != "random") for t in (before, after)]
    return {"seed": seed, "after": after[key], "before": before[key], "target": key,
            "fixed_targets_reached": reached, "rows": len(after)}  # fmt: skip


def load_groups(
    sweeps: Sequence[str | Path], group: str, row: str | None
) -> tuple[dict[str, list[RunRow]], dict[str, dict[str, Any]]]:
    """Per group key (expert kind or arm tag, see :data:`GROUPS`): each run's seed, its ``row`` of eval.json
    after RL and of eval_pretrained.json (None metrics without one), and how many of its other fixed rows it
    reached before / after RL; and one resolved config per group (the last run's)."""
    runs: dict[str, list[RunRow]] = defaultdict(list)
    cfgs: dict[str, dict[str, Any]] = {}
    for path in sweep_run_dirs(sweeps):
        run = load_run(path, rollouts=False)
        cfg = OmegaConf.to_container(run.config, resolve=True)
        name = cfg["expert"]["kind"] if group == "expert" else cfg.get("arm") or "untagged"
        after = run.eval["targets"]
        key = row or next(iter(after))
        pretrained = load_pretrained_eval(run.path)  # None without eval.pretrained=true (or without pre-training)
        none = {key: {"optimality_ratio": None, "success_rate": None, "spl": None}}
        before = pretrained["targets"] if pretrained is not None else none
        runs[name].append(_run_row(after, before, key, cfg["seed"]))
        cfgs[name] = cfg
    return runs, cfgs


def _metric_cis(rows: Sequence[RunRow]) -> dict[str, Any]:
    """Success, SPL and collisions before / after RL and RL's change in them (paired by run), each with a CI."""
    out: dict[str, Any] = {}
    for metric in ("success_rate", "spl", "collision_rate"):
        a = [r["before"].get(metric) for r in rows]
        b = [r["after"].get(metric) for r in rows]
        out[f"pretrained_{metric}"] = ci(a)
        out[f"after_rl_{metric}"] = ci(b)
        out[f"rl_change_{metric}"] = ci([y - x for x, y in zip(a, b, strict=True) if None not in (x, y)])
    return out


def group_table(rows: Sequence[RunRow], ratio: float | None) -> dict[str, Any]:
    """One row of the table: ratios before / after RL and RL's change (paired by run), success, SPL and
    collisions before / after RL and their change, fixed targets reached (with other rows), each with a CI;
    ``ratio``: the expert's (None: not compared)."""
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
    return {**out, **_metric_cis(rows)}


def add_paired(kinds: dict[str, dict[str, Any]], runs: dict[str, list[RunRow]], reference: str) -> None:
    """``after_rl_[success_|fixed_targets_]minus_<reference>``: per arm, the after-RL ratio (success, fixed
    targets reached) minus the reference arm's, paired by seed (the seeds where both have a value); added to
    the groups' entries in ``kinds`` in place."""
    paired: dict[str, Callable[[RunRow], Any]] = {
        "": lambda r: r["after"]["optimality_ratio"],
        "success_": lambda r: r["after"]["success_rate"],
    }
    if "fixed_targets_reached" in kinds[reference]:
        paired["fixed_targets_"] = lambda r: r["fixed_targets_reached"][1]
    for name, value in paired.items():
        ref = {r["seed"]: value(r) for r in runs[reference]}
        for kind, rows in runs.items():
            pairs = [(value(r), ref.get(r["seed"])) for r in rows]
            diff = [a - b for a, b in pairs if a is not None and b is not None]
            if kind != reference and diff:
                kinds[kind][f"after_rl_{name}minus_{reference}"] = ci(diff)


def _expert_ratios(
    runs: dict[str, list[RunRow]], cfgs: dict[str, dict[str, Any]], given: dict[str, Any]
) -> dict[str, float | None]:
    """Per group, its expert's ratio at the group's target: from ``given`` (an expert-quality result's
    ``kinds``) where it holds the kind, else one episode of the expert (once per kind); None for ``random``."""
    by_kind: dict[str, float | None] = {}
    out: dict[str, float | None] = {}
    for name, rows in runs.items():
        kind = cfgs[name]["expert"]["kind"]
        if rows[0]["target"] == "random":  # many pairs: no one expert episode to compare with
            by_kind[kind] = None
        elif kind not in by_kind:
            target = [float(v) for v in rows[0]["target"].split(",")]
            known = given[kind]["summary"]["ratio_500_500"] if kind in given else None
            by_kind[kind] = known if known is not None else expert_ratio(kind, target, cfgs[name])
        out[name] = by_kind[kind]
    return out


def before_after(
    sweeps: Sequence[str | Path],
    group: str = "expert",
    reference: str | None = None,
    row: str | None = None,
    expert_json: str | Path | None = None,
) -> dict[str, Any]:
    """The table of the runs one level below ``sweeps`` (pooled): ``{"benchmark", "sweep", "group", "kinds":
    {group key: its row (:func:`group_table`, with :func:`add_paired`'s differences from ``reference``)}}``.

    Args:
        sweeps: sweep dirs (``multirun/paper/<grid>``).
        group: ``"expert"`` (one row per ``expert.kind``) or ``"arm"`` (per ``arm`` tag).
        reference: the arm the others are compared with, paired by seed (None: no comparison).
        row: the eval.json row (target key) to tabulate; None: each run's first.
        expert_json: a ``benchmarks/expert_quality.py`` result holding each kind's ratio (else each expert is
            evaluated, one deterministic episode per kind).

    Raises:
        FileNotFoundError: no run with an eval.json one level below the sweeps.
        ValueError: ``group`` is none of :data:`GROUPS`, or ``reference`` is none of the groups.
    """
    if group not in GROUPS:
        raise ValueError(f"group must be one of {GROUPS}, got {group!r}")
    runs, cfgs = load_groups(sweeps, group, row)
    if not runs:
        raise FileNotFoundError(f"no run with an eval.json one level below {[str(p) for p in sweeps]}")
    if reference is not None and reference not in runs:
        raise ValueError(f"reference {reference!r} is none of the groups {sorted(runs)}")
    given = json.loads(Path(expert_json).read_text())["kinds"] if expert_json else {}
    ratios = _expert_ratios(runs, cfgs, given)
    out: dict[str, Any] = {"benchmark": BENCHMARK, "sweep": [str(p) for p in sweeps], "group": group}
    out["kinds"] = {name: group_table(rows, ratios[name]) for name, rows in runs.items()}
    if reference is not None:
        add_paired(out["kinds"], runs, reference)
    return out


def cell(c: dict[str, Any] | None, signed: bool = False) -> str:
    """A CI (:func:`ci`) as one table cell, ``point [lo, hi]`` to 3 decimals (``signed``: with ``+``); ``—``
    for None."""
    if c is None:
        return "—"
    f = "{:+.3f}" if signed else "{:.3f}"
    return f"{f.format(c['point'])} [{f.format(c['lo'])}, {f.format(c['hi'])}]"


def markdown(table: dict[str, Any], reference: str | None) -> str:
    """The table (:func:`before_after`'s) as markdown: one row per expert kind / arm, cells ``point [95 % CI]``
    (rliable; IQM from 5 runs on)."""
    ref = f"after RL minus {reference} (paired)"
    head = ["", "runs", "expert ratio", "ratio pre-trained", "ratio after RL (arrived)", "RL's change", ref,
            "success pre-trained", "success after RL", "success minus " + str(reference),
            "collisions pre-trained → after RL"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for kind, k in table["kinds"].items():
        runs = len(k["seeds"])
        ratio = "—" if k["expert_ratio"] is None else f"{k['expert_ratio']:.3f}"
        collisions = f"{cell(k['pretrained_collision_rate'])} → {cell(k['after_rl_collision_rate'])}"
        cells = [kind, str(runs), ratio, cell(k["pretrained_ratio"]),
                 f"{cell(k['after_rl_ratio'])} ({k['after_rl_ratio_runs']}/{runs})", cell(k["rl_change"], True),
                 cell(k.get(f"after_rl_minus_{reference}"), True), cell(k["pretrained_success_rate"]),
                 cell(k["after_rl_success_rate"]), cell(k.get(f"after_rl_success_minus_{reference}"), True),
                 collisions]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
