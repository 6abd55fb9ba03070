"""rsac_rl.analysis.sweeps: the demo sweep (layout, labels, consistency of its numbers), tables with bootstrap CIs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from omegaconf import OmegaConf

from rsac_rl import paper
from rsac_rl.analysis.report import REWARD_METRIC, TD_METRIC, bootstrap_ci, group_runs
from rsac_rl.analysis.runs import Run, find_runs, load_curves, load_rollouts, load_run
from rsac_rl.analysis.sweeps import (
    DEMO_NOTE,
    curve_endpoints,
    demo_sweep,
    describe_sweep,
    final_metrics,
    open_sweep,
    plot_final_metrics,
    run_table,
    run_tiny_sweep,
)


@pytest.fixture(scope="module")
def nstep_sweep(tmp_path_factory) -> Path:
    return demo_sweep(tmp_path_factory.mktemp("demo") / "nstep", kind="nstep", seeds=(0, 1), episodes=1)


def test_demo_sweep_has_the_multirun_layout_and_arms(nstep_sweep):
    found = find_runs(nstep_sweep)
    assert [p.name for p in found] == [str(i) for i in range(6)]
    assert (nstep_sweep / "multirun.yaml").is_file() and "Demo data" in (nstep_sweep / "DEMO.md").read_text()
    runs = [load_run(p) for p in found]
    assert [r.config.algo.n_step for r in runs] == [1, 1, 5, 5, 10, 10]
    assert [r.seed for r in runs] == [0, 1] * 3
    assert all(r.config.experiment == "nstep" and r.eval["demo"] is True for r in runs)
    assert runs[2].overrides[-2:] == ["algo.n_step=5", "seed=0"]
    sections = group_runs(runs)
    assert len(sections) == 1 and not sections[0].dynamic
    assert [a.label for a in sections[0].arms] == ["algo.n_step=1", "algo.n_step=5", "algo.n_step=10"]
    assert all(a.seeds == [0, 1] for a in sections[0].arms)
    text = describe_sweep(sections)
    assert "**6 runs** in 3 arms" in text and DEMO_NOTE in text
    rows = run_table(sections)
    assert [(r["arm"], r["seed"]) for r in rows][:2] == [("algo.n_step=1", 0), ("algo.n_step=1", 1)]
    assert all(r["demo"] and r["frames"] == 12000 for r in rows)


def test_demo_eval_rows_agree_with_their_rollouts_and_curves_are_sane(nstep_sweep):
    for p in find_runs(nstep_sweep):
        ev = json.loads((p / "eval.json").read_text())
        row = ev["targets"]["500,500"]
        ro = load_rollouts(p)["500,500"]
        assert row["episodes"] == ro.batch_size[0] == 1
        assert row["success_rate"] == pytest.approx(float(ro["success"].float().mean()))
        assert row["collision_rate"] == pytest.approx(float(ro["collision"].float().mean()))
        if row["success_rate"] > 0:
            assert row["mean_steps"] == pytest.approx(float(ro["steps"][ro["success"]].float().mean()))
        assert ro["start"][0].tolist() == list(paper.START)
        curves = load_curves(p)
        assert set(curves) == {REWARD_METRIC, TD_METRIC, "train/success_rate"}
        assert curves[REWARD_METRIC].shape == (12000 // 256, 2)
        assert (curves[TD_METRIC][:, 1] > 0).all()
        assert ((curves["train/success_rate"][:, 1] >= 0) & (curves["train/success_rate"][:, 1] <= 1)).all()


def test_final_metrics_are_bootstrap_cis_over_the_seeds(nstep_sweep):
    sections = group_runs([load_run(p) for p in find_runs(nstep_sweep)])
    rows = final_metrics(sections, metrics=("success_rate", "steps"))
    assert len(rows) == 3 * 2
    for r in rows:
        arm = next(a for a in sections[0].arms if a.label == r["arm"])
        key = {"steps": "mean_steps"}.get(r["metric"], r["metric"])
        vals = [run.targets["500,500"][key] for run in arm.runs]
        assert r["values"] == vals and r["seeds"] == 2
        m, lo, hi = bootstrap_ci(vals)
        if np.isfinite(m):
            assert (r["mean"], r["lo"], r["hi"]) == pytest.approx((m, lo, hi))
            assert r["lo"] <= r["mean"] <= r["hi"] and r["ci"] != "—"
        else:
            assert r["n"] == 0 and r["ci"] == "—"
    fig = plot_final_metrics(rows)
    assert isinstance(fig, Figure) and [ax.get_title() for ax in fig.axes] == ["success_rate", "steps"]


def _run(tmp: Path, name: str, n_step: int, seed: int, reward: np.ndarray) -> Run:
    cfg = OmegaConf.create({"seed": seed, "algo": {"name": "rsac", "n_step": n_step}, "env": {"dynamic": False}})
    steps = np.arange(1, reward.size + 1, dtype=float) * 100
    return Run(tmp / name, cfg, {"targets": {}}, curves={REWARD_METRIC: np.column_stack([steps, reward])})


def test_curve_endpoints_average_the_tail_then_the_seeds(tmp_path):
    runs = [
        _run(tmp_path, "a0", 1, 0, np.arange(10.0)),  # steps 100..1000; last 20 %: steps >= 820 -> 8, 9
        _run(tmp_path, "a1", 1, 1, np.arange(10.0) + 2),
        _run(tmp_path, "b0", 5, 0, np.full(10, 7.0)),
    ]
    rows = curve_endpoints(group_runs(runs), REWARD_METRIC, tail=0.2)
    by = {r["arm"]: r for r in rows}
    assert by["algo.n_step=1"]["values"] == [8.5, 10.5] and by["algo.n_step=1"]["mean"] == pytest.approx(9.5)
    assert by["algo.n_step=1"]["lo"] >= 8.5 and by["algo.n_step=1"]["hi"] <= 10.5
    assert by["algo.n_step=5"]["values"] == [7.0] and by["algo.n_step=5"]["ci"] == "7"
    assert curve_endpoints(group_runs(runs), TD_METRIC)[0]["seeds"] == 0
    with pytest.raises(ValueError):
        curve_endpoints(group_runs(runs), tail=0.0)


def test_ablation_demo_gets_the_papers_labels(tmp_path):
    sweep = demo_sweep(tmp_path / "abl", kind="ablation", seeds=(0,), episodes=1)
    sections = group_runs([load_run(p) for p in find_runs(sweep)])
    labels = {a.label for a in sections[0].arms}
    assert labels == {"Full", "w/o Expert Experience", "w/o Residual-like Network", "w/o Multi-step TD-error"}
    with pytest.raises(ValueError, match="kind"):
        demo_sweep(tmp_path / "x", kind="grid")


def test_open_sweep(tmp_path, nstep_sweep):
    assert open_sweep(nstep_sweep, tmp_path) == nstep_sweep
    with pytest.raises(FileNotFoundError):
        open_sweep(tmp_path / "missing", tmp_path)


@pytest.mark.slow
def test_run_tiny_sweep_runs_a_real_multirun(tmp_path):
    sweep = run_tiny_sweep(tmp_path / "tiny", extra=["expert.frames=256", "eval.max_steps=100"])
    runs = [load_run(p) for p in find_runs(sweep)]
    assert sorted(r.config.algo.n_step for r in runs) == [1, 5]
    assert all(TD_METRIC in r.curves and r.rollouts for r in runs)
    assert not any(r.eval.get("demo") for r in runs)
