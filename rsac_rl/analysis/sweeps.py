"""Sweep exploration (for ``notebooks/sweep_results.ipynb``): per-run and end-of-training tables with
rliable's stratified-bootstrap 95 % CIs over seeds (the mean, the IQM from
:data:`~rsac_rl.analysis.stats.IQM_MIN_RUNS` seeds on; :mod:`rsac_rl.analysis.stats`), and a final-metric
figure. Loading is :mod:`rsac_rl.analysis.runs`, grouping
:func:`rsac_rl.analysis.grouping.group_runs`, curve bands :func:`rsac_rl.analysis.report_figures.curve_figure`.

Example (``tests/data/demo_sweep`` is a small real ``+experiment=ablation`` multirun)::

    from rsac_rl.analysis.grouping import group_runs
    from rsac_rl.analysis.runs import find_runs, load_run
    from rsac_rl.analysis.sweeps import curve_endpoints, open_sweep
    sweep = open_sweep("tests/data/demo_sweep")
    sections = group_runs([load_run(p) for p in find_runs(sweep)])
    curve_endpoints(sections, "train/episode_reward")  # [{"arm": "Full", "mean": ..., "ci": ...}, ...]
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from rsac_rl.analysis.grouping import Section
from rsac_rl.analysis.runs import REWARD_METRIC, find_runs
from rsac_rl.analysis.stats import IQM_MIN_RUNS, bootstrap_ci, statistic_for
from rsac_rl.analysis.summary import METRIC_KEYS, summarize_section
from rsac_rl.analysis.tables import format_ci

__all__ = ["curve_endpoints", "describe_sweep", "final_metrics", "open_sweep", "plot_final_metrics", "run_table"]


def open_sweep(sweep_dir: str | Path) -> Path:
    """``sweep_dir`` as a path, checked to hold at least one run (an ``eval.json`` at or below it).

    Raises:
        FileNotFoundError: ``sweep_dir`` is not a directory or holds no run.
    """
    p = Path(sweep_dir).expanduser()
    if not p.is_dir():
        raise FileNotFoundError(f"no sweep dir {p}")
    if not find_runs(p):
        raise FileNotFoundError(f"{p}: no runs found (no eval.json at or below it)")
    return p


def describe_sweep(sections: Sequence[Section]) -> str:
    """Markdown: the number of runs and arms, and per section each arm's label, tags and seeds."""
    runs = [r for s in sections for a in s.arms for r in a.runs]
    if not runs:
        return "_no runs found_"
    lines = [f"**{len(runs)} runs** in {sum(len(s.arms) for s in sections)} arms"]
    for s in sections:
        arms = "; ".join(
            f"{a.label} (`{a.experiment}/{a.tag}`, seeds {', '.join(str(x) for x in a.seeds)})" for a in s.arms
        )
        lines.append(f"- {s.title}: {arms}")
    return "\n".join(lines)


def run_table(sections: Sequence[Section]) -> list[dict[str, Any]]:
    """One row per run: ``section``, ``arm``, ``experiment``, ``seed``, ``run`` (dir name), ``overrides``,
    ``frames`` (``eval.json`` ``env_frames``), ``train_wall_s``, and per evaluated target
    ``success@<target>`` (success rate)."""
    rows = []
    for sec in sections:
        for arm in sec.arms:
            for r in arm.runs:
                row: dict[str, Any] = {
                    "section": sec.slug,
                    "arm": arm.label,
                    "experiment": arm.experiment,
                    "seed": r.seed,
                    "run": r.path.name,
                    "overrides": " ".join(r.overrides),
                    "frames": r.eval.get("env_frames"),
                    "train_wall_s": r.eval.get("train_wall_s"),
                }
                row.update({f"success@{t}": m.get("success_rate") for t, m in r.targets.items()})
                rows.append(row)
    return rows


def final_metrics(
    sections: Sequence[Section],
    metrics: Sequence[str] = ("success_rate", "steps", "path_length", "optimality_ratio", "spl"),
    n_resamples: int = 2000,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """End-of-training evaluation metrics per section x target x arm with rliable 95 % CIs over seeds
    (:func:`rsac_rl.analysis.summary.summarize_section`): rows ``{"section", "target", "arm", "seeds",
    "metric", "mean", "lo", "hi", "n", "stat", "ci", "values"}`` (``mean``: the point estimate, the IQM when
    ``stat`` is ``"iqm"``; ``ci``: ``"mean [lo, hi]"``; ``values``: the
    per-seed numbers, None where a seed had none, e.g. no successful episode for ``steps``)."""
    out = []
    for sec in sections:
        by_label = {a.label: a for a in sec.arms}
        for row in summarize_section(sec, n_resamples=n_resamples, seed=seed):
            arm = by_label[row["arm"]]
            for m in metrics:
                stat = row["metrics"][m]
                values = [r.targets.get(row["target"], {}).get(METRIC_KEYS[m]) for r in arm.runs]
                out.append(
                    {
                        "section": sec.slug,
                        "target": row["target"],
                        "arm": row["arm"],
                        "seeds": row["seeds"],
                        "metric": m,
                        **{k: stat[k] for k in ("mean", "lo", "hi", "n", "stat")},
                        "ci": format_ci(stat["mean"], stat["lo"], stat["hi"]),
                        "values": values,
                    }
                )
    return out


def _tail_mean(c: np.ndarray | None, tail: float) -> float | None:
    """The mean value of curve ``c`` ``[n, 2]`` over the last ``tail`` share of its step range."""
    if c is None or not len(c):
        return None
    c = c[np.isfinite(c).all(axis=1)]
    if not len(c):
        return None
    lo_step = c[-1, 0] - tail * (c[-1, 0] - c[0, 0])
    return float(c[c[:, 0] >= lo_step, 1].mean())


def curve_endpoints(
    sections: Sequence[Section],
    metric: str = REWARD_METRIC,
    tail: float = 0.1,
    n_resamples: int = 2000,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Where each arm's training curve ended: per run the mean of ``metric`` over the last ``tail`` share of
    its logged steps, then the mean (IQM from ``IQM_MIN_RUNS`` seeds on) and rliable's 95 % CI over seeds
    (:func:`~rsac_rl.analysis.stats.bootstrap_ci`). Rows ``{"section", "arm", "metric", "seeds", "mean", "lo",
    "hi", "stat", "ci", "values"}`` (``seeds``: runs that logged the metric).

    Raises:
        ValueError: ``tail`` is not in (0, 1].
    """
    if not 0 < tail <= 1:
        raise ValueError(f"tail must be in (0, 1], got {tail}")
    rows = []
    for sec in sections:
        for arm in sec.arms:
            values = [v for r in arm.runs if (v := _tail_mean(r.curves.get(metric), tail)) is not None]
            m, lo, hi = bootstrap_ci(values, n_resamples=n_resamples, seed=seed)
            rows.append(
                {
                    "section": sec.slug,
                    "arm": arm.label,
                    "metric": metric,
                    "seeds": len(values),
                    "mean": m,
                    "lo": lo,
                    "hi": hi,
                    "stat": statistic_for(len(values)),
                    "ci": format_ci(m, lo, hi),
                    "values": [round(v, 4) for v in values],
                }
            )
    return rows


def plot_final_metrics(
    rows: Sequence[dict[str, Any]],
    metrics: Sequence[str] | None = None,
    title: str | None = None,
) -> Figure:
    """One panel per metric (rows from :func:`final_metrics` or :func:`curve_endpoints`): per arm (and
    target, section) the point estimate (mean, IQM from ``IQM_MIN_RUNS`` seeds on) with its rliable 95 % CI
    as an error bar and the per-seed values as dots."""
    names = list(metrics) if metrics is not None else list(dict.fromkeys(r["metric"] for r in rows))
    n = max(1, len(names))
    fig = Figure(figsize=(min(4.2 * n, 16.0), 3.6), dpi=100, layout="constrained")
    axes = fig.subplots(1, n, squeeze=False)[0]
    for ax, name in zip(axes, names or [""], strict=False):
        sel = [r for r in rows if r["metric"] == name]
        many_targets = len({(r["section"], r.get("target")) for r in sel}) > 1
        labels = []
        for i, r in enumerate(sel):
            m, lo, hi = r["mean"], r["lo"], r["hi"]
            if m is not None and math.isfinite(m):
                err = [[max(m - lo, 0.0)], [max(hi - m, 0.0)]]
                ax.errorbar([i], [m], yerr=err, fmt="o", color=f"C{i % 10}", capsize=4, ms=6)
            vals = [float(v) for v in r.get("values", []) if v is not None and math.isfinite(float(v))]
            ax.plot([i + 0.12] * len(vals), vals, ".", color="0.3", ms=5, alpha=0.8)
            where = f"\n{r['section']} {r.get('target', '')}".rstrip() if many_targets else ""
            labels.append(f"{r['arm']}{where}")
        ax.set_xticks(range(len(sel)), labels, rotation=20, ha="right", fontsize=7)
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3, axis="y")
        if not sel:
            ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes)
    default = f"mean over seeds (IQM from {IQM_MIN_RUNS} on), rliable 95 % CI (dots: seeds)"
    fig.suptitle(title or default, fontsize=9)
    return fig
