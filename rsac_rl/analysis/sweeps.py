"""Sweep exploration (for ``notebooks/sweep_results.ipynb``): demo sweeps, per-run and end-of-training tables
with bootstrap CIs over seeds, and a final-metric figure. Loading and grouping are :mod:`rsac_rl.analysis.runs` and
:func:`rsac_rl.analysis.report.group_runs`; curve bands are :func:`rsac_rl.analysis.report.curve_figure`.

Demo data: :func:`demo_sweep` writes a small multirun dir in the exact layout ``rsac-train -m`` writes (job
dirs with ``.hydra/config.yaml`` composed from ``conf/``, ``eval.json``, ``curves.json``, ``rollouts.pt``)
in a few seconds, without training. Its training curves are synthetic (a noisy saturating reward and a
decaying TD error per arm, seeded), and its evaluation episodes are real ``FieldEnv`` episodes of the
expert with DART heading noise standing in for each arm's policy (noisier for the weaker arms), scored by
the project's evaluator. Every ``eval.json`` says ``"demo": true``. It exercises the loaders, tables and
figures; it says nothing about R-SAC. :func:`run_tiny_sweep` runs a real, tiny 2-job multirun (under a minute).

Example::

    from rsac_rl.analysis.runs import find_runs, load_run
    from rsac_rl.analysis.report import group_runs
    from rsac_rl.analysis.sweeps import demo_sweep, curve_endpoints
    sweep = demo_sweep("/tmp/demo", kind="nstep")      # 3 arms (algo.n_step=1,5,10) x 3 seeds
    sections = group_runs([load_run(p) for p in find_runs(sweep)])
    curve_endpoints(sections, "train/episode_reward")  # [{"arm": "algo.n_step=1", "mean": ..., ...}, ...]
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure
from omegaconf import OmegaConf

from rsac_rl.analysis.report import REWARD_METRIC, TD_METRIC, Section, bootstrap_ci, summarize_section

__all__ = [
    "DEMO_KINDS",
    "DEMO_NOTE",
    "curve_endpoints",
    "demo_sweep",
    "describe_sweep",
    "final_metrics",
    "plot_final_metrics",
    "run_table",
    "open_sweep",
    "run_tiny_sweep",
    "tiny_overrides",
    "TINY_BUDGET",
]

#: Arms of the demo sweeps: ``{kind: {override: profile}}``. A profile sets the synthetic curves (``tau``:
#: frames to saturate, ``r_end``: final episode reward, ``td``: TD-error scale) and ``noise``, the expert's
#: heading noise (radians) in the evaluation episodes that stand in for the arm's policy.
DEMO_KINDS: dict[str, dict[str, dict[str, float]]] = {
    "nstep": {
        "algo.n_step=1": {"tau": 6000.0, "r_end": 120.0, "td": 0.8, "noise": 0.5},
        "algo.n_step=5": {"tau": 2500.0, "r_end": 150.0, "td": 1.5, "noise": 0.25},
        "algo.n_step=10": {"tau": 3500.0, "r_end": 140.0, "td": 2.2, "noise": 0.35},
    },
    "ablation": {
        "+arm=full": {"tau": 2500.0, "r_end": 150.0, "td": 1.5, "noise": 0.25},
        "+arm=no_expert": {"tau": 9000.0, "r_end": 60.0, "td": 2.5, "noise": 0.9},
        "+arm=no_residual": {"tau": 4000.0, "r_end": 130.0, "td": 1.7, "noise": 0.4},
        "+arm=no_multistep": {"tau": 6000.0, "r_end": 120.0, "td": 0.8, "noise": 0.5},
    },
}
_EXPERIMENT = {"nstep": "nstep", "ablation": "ablation"}
DEMO_NOTE = (
    "Demo data (rsac_rl.analysis.sweeps.demo_sweep): synthetic training curves; evaluation episodes of the expert with "
    "heading noise standing in for each arm's policy. Not results of any training run."
)


def _compose(overrides: list[str]) -> Any:
    """The composed config of ``rsac-train`` with ``overrides`` (Hydra's compose API over ``conf/``)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from rsac_rl.configs import conf_dir

    if GlobalHydra.instance().is_initialized():  # inside a Hydra app: compose with the app's search path
        return compose("config", overrides=overrides)
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return compose("config", overrides=overrides)


def _synthetic_curves(profile: dict[str, float], total: int, fpb: int, rng: np.random.Generator) -> dict[str, list]:
    """``curves.json`` content: ``train/episode_reward``, ``train/td_error``, ``train/success_rate``."""
    x = np.arange(fpb, total + 1, fpb, dtype=float)
    tau = profile["tau"] * float(np.exp(rng.normal(0, 0.15)))
    sat = 1.0 - np.exp(-x / tau)
    r0, r1 = 20.0, profile["r_end"] + rng.normal(0, 8.0)
    reward = r0 + (r1 - r0) * sat + rng.normal(0, 12.0, x.size)
    td = profile["td"] * (0.25 + 0.75 * np.exp(-x / (0.8 * tau))) * np.exp(rng.normal(0, 0.12, x.size))
    success = np.clip(sat * (r1 / 160.0) + rng.normal(0, 0.05, x.size), 0.0, 1.0)
    pairs = lambda y: [[int(a), round(float(b), 5)] for a, b in zip(x, y, strict=True)]  # noqa: E731
    return {REWARD_METRIC: pairs(reward), TD_METRIC: pairs(td), "train/success_rate": pairs(success)}


def demo_sweep(
    sweep_dir: str | Path,
    kind: str = "nstep",
    seeds: Sequence[int] = (0, 1, 2),
    episodes: int = 2,
    total_frames: int = 12000,
    frames_per_batch: int = 256,
) -> Path:
    """Write a small synthetic multirun sweep (demo data, see the module docstring) and return its dir.

    Args:
        sweep_dir: where to write (created; job dirs ``0/``, ``1/``, ... one per arm x seed, arms outer).
        kind: ``"nstep"`` (``algo.n_step=1,5,10``, like ``+experiment=nstep``) or ``"ablation"``
            (``+arm=full,no_expert,no_residual,no_multistep``, like ``+experiment=ablation``).
        seeds: the seeds of every arm (two or more give confidence intervals).
        episodes: evaluation episodes per run (at the env's target (500, 500) from (0, 0)).
        total_frames, frames_per_batch: the curves' step grid (``collector.*`` in the configs).

    Job dirs hold ``.hydra/config.yaml`` and ``.hydra/overrides.yaml``, ``eval.json`` (with ``"demo":
    true``), ``curves.json`` and ``rollouts.pt``; the sweep dir holds ``multirun.yaml`` and ``DEMO.md``.
    """
    import torch

    from rsac_rl.configs import env_kwargs, to_plain
    from rsac_rl.evaluation.evaluate import evaluate, write_eval_json
    from rsac_rl.planning.expert import EnvBoundExpert

    if kind not in DEMO_KINDS:
        raise ValueError(f"kind must be one of {sorted(DEMO_KINDS)}, got {kind!r}")
    if not seeds:
        raise ValueError("seeds must not be empty")
    root = Path(sweep_dir).expanduser()
    root.mkdir(parents=True, exist_ok=True)
    common = [
        f"+experiment={_EXPERIMENT[kind]}",
        f"collector.total_frames={int(total_frames)}",
        f"collector.frames_per_batch={int(frames_per_batch)}",
        f"eval.episodes={int(episodes)}",
    ]
    job = 0
    for arm, profile in DEMO_KINDS[kind].items():
        for seed in seeds:
            overrides = [arm, f"seed={int(seed)}"]
            cfg = _compose([*common, *overrides])
            d = root / str(job)
            (d / ".hydra").mkdir(parents=True, exist_ok=True)
            (d / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
            (d / ".hydra" / "overrides.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create([*common, *overrides])))
            rng = np.random.default_rng([job, int(seed), 12345])
            curves = _synthetic_curves(profile, int(total_frames), int(frames_per_batch), rng)
            (d / "curves.json").write_text(json.dumps(curves))
            policy = EnvBoundExpert(clearance=float(cfg.expert.clearance), noise=profile["noise"], seed=int(seed))
            result = evaluate(
                policy,
                env_kwargs(cfg.env),
                targets=to_plain(cfg.eval.targets),
                episodes=int(episodes),
                seed=int(seed) + 7,
                keep_rollouts=True,
            )
            wall = round(float(total_frames) / 60.0 * float(np.exp(rng.normal(0, 0.1))), 2)
            write_eval_json(
                result,
                d / "eval.json",
                train_wall_s=wall,
                env_frames=int(total_frames),
                algo=str(cfg.algo.name),
                demo=True,
            )
            torch.save({k: v.to_dict() for k, v in result["rollouts"].items()}, d / "rollouts.pt")
            job += 1
    sweep_params = {
        "nstep": {"algo.n_step": "1,5,10"},
        "ablation": {"+arm": "full,no_expert,no_residual,no_multistep"},
    }[kind]
    meta = {
        "hydra": {
            "mode": "MULTIRUN",
            "sweep": {"dir": str(root)},
            "sweeper": {"params": {**sweep_params, "seed": ",".join(str(int(s)) for s in seeds)}},
            "overrides": {"task": common},
        },
        "demo": True,
    }
    (root / "multirun.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(meta)))
    (root / "DEMO.md").write_text(f"# Demo sweep ({kind})\n\n{DEMO_NOTE}\n")
    return root


#: The smallest budget that runs every phase of ``rsac-train`` (expert demos, pre-training, RL, evaluation)
#: in a few seconds; far too short to learn anything. Shared by :func:`run_tiny_sweep` and the smoke tests.
TINY_BUDGET: dict[str, object] = {
    "collector.num_envs": 8,
    "collector.frames_per_batch": 64,
    "collector.total_frames": 256,
    "algo.pretrain_steps": 20,
    "algo.batch_size": 32,
    "algo.utd_ratio": 0.1,
    "expert.frames": 512,
    "expert.episodes": 32,
    "model.hidden": 32,
}


def tiny_overrides(**changes: object) -> list[str]:
    """:data:`TINY_BUDGET` as Hydra overrides; ``tiny_overrides(collector__total_frames=640)`` changes or adds
    one key (``__`` stands for ``.``)."""
    cfg = {**TINY_BUDGET, **{k.replace("__", "."): v for k, v in changes.items()}}
    return [f"{k}={v}" for k, v in cfg.items()]


def run_tiny_sweep(
    sweep_dir: str | Path,
    n_steps: Sequence[int] = (1, 5),
    seed: int = 0,
    extra: Sequence[str] = (),
    timeout: float = 900.0,
) -> Path:
    """Run a real, tiny ``rsac-train -m algo.n_step=...`` multirun (about 10-40 s per job on 2 CPU cores) into
    ``sweep_dir`` and return it: 256 RL frames after 20 pre-training steps on 512 expert frames, hidden size
    32. ``extra``: more Hydra overrides. Far too short to learn the task; it shows real curves and files.

    Raises:
        RuntimeError: ``rsac-train`` failed (its stderr tail in the message).
    """
    sweep = Path(sweep_dir).expanduser().resolve()
    cmd = [
        sys.executable,
        "-c",
        "from rsac_rl.training.trainer import main; main()",
        "-m",
        f"seed={int(seed)}",
        f"algo.n_step={','.join(str(int(n)) for n in n_steps)}",
        *tiny_overrides(eval__max_steps=300),
        *extra,
        f"hydra.sweep.dir={sweep}",
    ]
    env = {**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")}
    proc = subprocess.run(cmd, cwd=sweep.parent, env=env, capture_output=True, text=True, timeout=timeout)
    if proc.returncode != 0:
        raise RuntimeError(f"rsac-train -m failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return sweep


def open_sweep(
    sweep_dir: str | Path | None,
    work_dir: str | Path,
    demo_kind: str = "nstep",
    real: bool = False,
) -> Path:
    """The sweep to look at: ``sweep_dir`` when given (it must exist), else a demo written under
    ``work_dir``: :func:`demo_sweep` of ``demo_kind`` (``work_dir/demo_<kind>``), or with ``real`` a real tiny
    multirun (:func:`run_tiny_sweep`, ``work_dir/tiny_sweep``, about a minute).

    Raises:
        FileNotFoundError: ``sweep_dir`` is not a directory.
    """
    if sweep_dir is not None:
        p = Path(sweep_dir).expanduser()
        if not p.is_dir():
            raise FileNotFoundError(f"no sweep dir {p}")
        return p
    work = Path(work_dir).expanduser()
    if real:
        return run_tiny_sweep(work / "tiny_sweep")
    return demo_sweep(work / f"demo_{demo_kind}", kind=demo_kind)


def _ci(m: float, lo: float, hi: float) -> str:
    if m is None or not math.isfinite(m):
        return "—"
    return f"{m:.4g}" if lo == hi else f"{m:.4g} [{lo:.4g}, {hi:.4g}]"


def describe_sweep(sections: Sequence[Section]) -> str:
    """Markdown lines: runs, arms (label and seeds) per section, and the demo-data note when any run's
    ``eval.json`` says ``"demo": true``."""
    runs = [r for s in sections for a in s.arms for r in a.runs]
    if not runs:
        return "_no runs found_"
    lines = [f"**{len(runs)} runs** in {sum(len(s.arms) for s in sections)} arms"]
    for s in sections:
        arms = "; ".join(f"{a.label} (seeds {', '.join(str(x) for x in a.seeds)})" for a in s.arms)
        lines.append(f"- {s.title}: {arms}")
    if any(r.eval.get("demo", False) for r in runs):
        lines.append(f"\n> **{DEMO_NOTE}**")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------- tables
def run_table(sections: Sequence[Section]) -> list[dict[str, Any]]:
    """One row per run: ``section``, ``arm``, ``seed``, ``run`` (dir name), ``overrides``, ``frames``
    (``eval.json`` ``env_frames``), ``train_wall_s``, ``demo``, and per evaluated target
    ``success@<target>`` (success rate)."""
    rows = []
    for sec in sections:
        for arm in sec.arms:
            for r in arm.runs:
                row: dict[str, Any] = {
                    "section": sec.slug,
                    "arm": arm.label,
                    "seed": r.seed,
                    "run": r.path.name,
                    "overrides": " ".join(r.overrides),
                    "frames": r.eval.get("env_frames"),
                    "train_wall_s": r.eval.get("train_wall_s"),
                    "demo": bool(r.eval.get("demo", False)),
                }
                for t, m in r.targets.items():
                    row[f"success@{t}"] = m.get("success_rate")
                rows.append(row)
    return rows


def final_metrics(
    sections: Sequence[Section],
    metrics: Sequence[str] = ("success_rate", "steps", "path_length", "optimality_ratio", "spl"),
    n_resamples: int = 2000,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """End-of-training evaluation metrics per section x target x arm with 95 % bootstrap CIs over seeds
    (:func:`rsac_rl.analysis.report.summarize_section`): rows ``{"section", "target", "arm", "seeds", "metric",
    "mean", "lo", "hi", "n", "ci", "values"}`` (``ci``: ``"mean [lo, hi]"``; ``values``: the per-seed
    numbers, None where a seed had none, e.g. no successful episode for ``steps``)."""
    key_of = {
        "steps": "mean_steps",
        "path_length": "mean_path_length",
    }
    out = []
    for sec in sections:
        by_label = {a.label: a for a in sec.arms}
        for row in summarize_section(sec, n_resamples=n_resamples, seed=seed):
            arm = by_label[row["arm"]]
            for m in metrics:
                stat = row["metrics"][m]
                values = [r.targets.get(row["target"], {}).get(key_of.get(m, m)) for r in arm.runs]
                out.append(
                    {
                        "section": sec.slug,
                        "target": row["target"],
                        "arm": row["arm"],
                        "seeds": row["seeds"],
                        "metric": m,
                        "mean": stat["mean"],
                        "lo": stat["lo"],
                        "hi": stat["hi"],
                        "n": stat["n"],
                        "ci": _ci(stat["mean"], stat["lo"], stat["hi"]),
                        "values": values,
                    }
                )
    return out


def curve_endpoints(
    sections: Sequence[Section],
    metric: str = REWARD_METRIC,
    tail: float = 0.1,
    n_resamples: int = 2000,
    seed: int = 0,
) -> list[dict[str, Any]]:
    """Where each arm's training curve ended: per run the mean of ``metric`` over the last ``tail`` share of
    its logged steps, then mean and 95 % bootstrap CI over seeds. Rows ``{"section", "arm", "metric",
    "seeds", "mean", "lo", "hi", "ci", "values"}`` (``seeds``: runs that logged the metric)."""
    if not 0 < tail <= 1:
        raise ValueError(f"tail must be in (0, 1], got {tail}")
    rows = []
    for sec in sections:
        for arm in sec.arms:
            values = []
            for r in arm.runs:
                c = r.curves.get(metric)
                if c is None or not len(c):
                    continue
                c = c[np.isfinite(c).all(axis=1)]
                if not len(c):
                    continue
                lo_step = c[-1, 0] - tail * (c[-1, 0] - c[0, 0])
                values.append(float(c[c[:, 0] >= lo_step, 1].mean()))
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
                    "ci": _ci(m, lo, hi),
                    "values": [round(v, 4) for v in values],
                }
            )
    return rows


# --------------------------------------------------------------------------------------------------- figures
def plot_final_metrics(
    rows: Sequence[dict[str, Any]],
    metrics: Sequence[str] | None = None,
    title: str | None = None,
) -> Figure:
    """One panel per metric (rows from :func:`final_metrics` or :func:`curve_endpoints`): per arm (and
    target, section) the mean with its 95 % CI as an error bar and the per-seed values as dots."""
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
    fig.suptitle(title or "mean over seeds, 95 % bootstrap CI (dots: seeds)", fontsize=9)
    return fig
