"""The numbers of a report: per section x target x arm, each metric's mean (IQM from
:data:`~rsac_rl.analysis.stats.IQM_MIN_RUNS` seeds on) and rliable's stratified-bootstrap 95 % CI over seeds,
with the paper's numbers and the exact optimum beside them; and per arm the aggregate over its targets of
the normalised metrics (success rate, optimality ratio, SPL)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from rsac_rl import paper
from rsac_rl.analysis.grouping import Arm, Section
from rsac_rl.analysis.paper_refs import paper_reference, paper_start
from rsac_rl.analysis.stats import aggregate_ci, bootstrap_ci, statistic_for

__all__ = ["AGGREGATE_METRICS", "METRIC_KEYS", "aggregate_section", "summarize_section", "target_order"]

#: Summary metric -> its ``eval.json`` row key. Steps and path lengths are over successful episodes.
METRIC_KEYS: dict[str, str] = {
    "steps": "mean_steps",
    "path_length": "mean_path_length",
    "success_rate": "success_rate",
    "collision_rate": "collision_rate",
    "out_of_field_rate": "out_of_field_rate",
    "timeout_rate": "timeout_rate",
    "optimality_ratio": "optimality_ratio",
    "spl": "spl",
    "optimal_path_length": "optimal_path_length",
}
#: Metrics aggregated over targets by :func:`aggregate_section` (scale-free, so pooling targets is fair).
AGGREGATE_METRICS: tuple[str, ...] = ("success_rate", "optimality_ratio", "spl")


def target_order(keys: Iterable[str]) -> list[str]:
    """Target keys ("x,y", "random") in the paper's order (Table 3), the others sorted after them."""
    paper_keys = [paper.target_key(t) for t in paper.TARGETS]
    keys = set(keys)
    return [k for k in paper_keys if k in keys] + sorted(k for k in keys if k not in paper_keys)


def _row(section: Section, arm: Arm, target: str, n_resamples: int, seed: int) -> dict[str, Any] | None:
    evals = [r.targets[target] for r in arm.runs if target in r.targets]
    if not evals:
        return None
    metrics = {}
    for name, key in METRIC_KEYS.items():
        vals = [e.get(key) for e in evals]
        m, lo, hi = bootstrap_ci(vals, n_resamples=n_resamples, seed=seed)
        n = int(sum(v is not None and math.isfinite(float(v)) for v in vals))
        metrics[name] = {"mean": m, "lo": lo, "hi": hi, "n": n, "stat": statistic_for(n)}
    ref = paper_reference(arm.config, target, section.dynamic)
    return {
        "section": section.slug,
        "target": target,
        "arm": arm.label,
        "seeds": len(evals),
        "episodes": int(sum(int(e.get("episodes", 0) or 0) for e in evals)),
        "metrics": metrics,
        "paper": None if ref is None else {"steps": ref.steps, "path_length": ref.path_length, "source": ref.source},
        "optimum": paper.OPTIMAL_LENGTH.get(target) if paper_start(arm.config, target) else None,
    }


def summarize_section(section: Section, n_resamples: int = 2000, seed: int = 0) -> list[dict[str, Any]]:
    """One row per target x arm (targets in the paper's order): ``{"section", "target", "arm", "seeds",
    "episodes", "metrics": {name: {"mean", "lo", "hi", "n", "stat"}}, "paper": {"steps", "path_length",
    "source"} | None, "optimum": float | None}``.

    Each run's ``eval.json`` row is one sample of every :data:`METRIC_KEYS` metric (a run without a
    successful episode has no steps or path length: ``n`` counts the seeds with a value); ``mean`` is the
    point estimate of :func:`~rsac_rl.analysis.stats.bootstrap_ci`: the mean, or the IQM when ``stat`` is
    ``"iqm"`` (``n >= IQM_MIN_RUNS``); ``lo``/``hi``: rliable's 95 % percentile interval; ``episodes`` is
    summed over seeds; ``optimum`` is the exact shortest path to the target point on the paper's map."""
    rows = []
    for t in target_order({t for a in section.arms for r in a.runs for t in r.targets}):
        for a in section.arms:
            row = _row(section, a, t, n_resamples, seed)
            if row is not None:
                rows.append(row)
    return rows


def aggregate_section(section: Section, n_resamples: int = 2000, seed: int = 0) -> list[dict[str, Any]]:
    """One row per arm: ``{"section", "arm", "targets", "runs", "metrics": {name: {"mean", "lo", "hi", "n",
    "stat"}}}`` for each of :data:`AGGREGATE_METRICS` over all (run, target) scores of the arm
    (:func:`~rsac_rl.analysis.stats.aggregate_ci`: tasks are the targets, runs resampled within each target;
    the IQM of the pooled scores from ``IQM_MIN_RUNS`` on, else the mean of the target means). ``n``: the
    pooled scores with a value (a run with no successful episode has no optimality ratio); ``runs``: the
    (run, target) pairs; ``targets``: how many targets."""
    rows = []
    for a in section.arms:
        targets = target_order({t for r in a.runs for t in r.targets})
        metrics = {}
        for name in AGGREGATE_METRICS:
            tasks = [[r.targets[t].get(METRIC_KEYS[name]) for r in a.runs if t in r.targets] for t in targets]
            m, lo, hi, stat, n = aggregate_ci(tasks, n_resamples=n_resamples, seed=seed)
            metrics[name] = {"mean": m, "lo": lo, "hi": hi, "n": n, "stat": stat}
        runs = sum(t in r.targets for r in a.runs for t in targets)
        rows.append(
            {"section": section.slug, "arm": a.label, "targets": len(targets), "runs": runs, "metrics": metrics}
        )
    return rows
