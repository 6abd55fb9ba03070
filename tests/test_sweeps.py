"""rsac_rl.analysis.sweeps on the committed real demo sweep (``tests/data/demo_sweep``, a tiny
``+experiment=ablation`` multirun): its layout and tags, tables with rliable CIs, performance profiles, curve
endpoints."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from omegaconf import OmegaConf

from rsac_rl import paper
from rsac_rl.analysis.grouping import group_runs
from rsac_rl.analysis.report import build_report
from rsac_rl.analysis.report_figures import profile_data, td_step_scale
from rsac_rl.analysis.runs import REWARD_METRIC, TD_METRIC, Run, find_runs, load_curves, load_rollouts, load_run
from rsac_rl.analysis.stats import bootstrap_ci
from rsac_rl.analysis.sweeps import (
    curve_endpoints,
    describe_sweep,
    final_metrics,
    open_sweep,
    plot_final_metrics,
    run_table,
)

DEMO = Path(__file__).resolve().parent / "data" / "demo_sweep"
ARMS = {"full": "Full", "no_expert": "w/o Expert Experience", "no_residual": "w/o Residual-like Network"}
ARMS["no_multistep"] = "w/o Multi-step TD-error"


@pytest.fixture(scope="module")
def sections():
    return group_runs([load_run(p) for p in find_runs(DEMO)])


def test_demo_sweep_is_a_small_real_ablation_multirun():
    found = find_runs(DEMO)
    assert [p.name for p in found] == [str(i) for i in range(8)]
    assert (DEMO / "multirun.yaml").is_file() and (DEMO / "README.md").is_file()
    files = [f for f in DEMO.rglob("*") if f.is_file()]
    assert sum(f.stat().st_size for f in files) < 3_000_000
    assert not any(f.name in ("state.pt", "demos.pt") for f in files)
    for p in found:
        run = load_run(p)
        assert run.experiment == "ablation" and run.arm in ARMS
        assert f"+arm={run.arm}" in run.overrides and f"seed={run.seed}" in run.overrides
        assert "demo" not in run.eval and run.eval["env_frames"] > 0 and run.eval["train_wall_s"] > 0
        assert run.rollouts and "eval/success" in run.curves
        # no_expert explores randomly for collector.init_random_frames (2048 > the 1024 frames here): no updates
        learned = run.config.collector.total_frames > run.config.collector.init_random_frames
        assert ({REWARD_METRIC, TD_METRIC} <= set(run.curves)) == learned == (run.arm != "no_expert")


def test_demo_arms_come_from_the_tags(sections):
    (sec,) = sections
    assert not sec.dynamic
    assert [a.label for a in sec.arms] == list(paper.ABLATION)
    assert [ARMS[a.tag] for a in sec.arms] == [a.label for a in sec.arms]
    assert all(a.seeds == [0, 1] and a.experiment == "ablation" for a in sec.arms)
    text = describe_sweep(sections)
    assert text.startswith("**8 runs** in 4 arms") and "Full (`ablation/full`, seeds 0, 1)" in text
    rows = run_table(sections)
    assert [(r["arm"], r["seed"]) for r in rows[:2]] == [("w/o Expert Experience", 0), ("w/o Expert Experience", 1)]
    # the committed eval.json files: only Full, seed 1 (run 1/) reaches (500, 500)
    arrived = [(r["arm"], r["seed"]) for r in rows if r["success@500,500"] == 1.0]
    assert arrived == [("Full", 1)] and all(r["success@500,500"] in (0.0, 1.0) for r in rows)
    assert describe_sweep([]) == "_no runs found_"


def test_demo_eval_rows_agree_with_their_rollouts():
    for p in find_runs(DEMO):
        ev = json.loads((p / "eval.json").read_text())
        rollouts = load_rollouts(p)
        assert set(rollouts) == set(ev["targets"])
        for key, row in ev["targets"].items():
            ro = rollouts[key]
            assert row["episodes"] == ro.batch_size[0]
            assert row["success_rate"] == pytest.approx(float(ro["success"].float().mean()))
            assert row["collision_rate"] == pytest.approx(float(ro["collision"].float().mean()))
            if row["success_rate"] > 0:
                assert row["mean_steps"] == pytest.approx(float(ro["steps"][ro["success"]].float().mean()))
            assert ro["start"][0].tolist() == list(paper.START)
        curves = load_curves(p)
        if TD_METRIC in curves:
            assert (np.diff(curves[REWARD_METRIC][:, 0]) > 0).all() and (curves[TD_METRIC][:, 1] >= 0).all()


def test_final_metrics_are_rliable_cis_over_the_seeds(sections):
    rows = final_metrics(sections, metrics=("success_rate", "steps"))
    targets = {t for a in sections[0].arms for r in a.runs for t in r.targets}
    assert len(rows) == 4 * len(targets) * 2
    for r in rows:
        arm = next(a for a in sections[0].arms if a.label == r["arm"])
        key = {"steps": "mean_steps"}.get(r["metric"], r["metric"])
        vals = [run.targets[r["target"]][key] for run in arm.runs]
        assert r["values"] == vals and r["seeds"] == 2
        m, lo, hi = bootstrap_ci(vals)
        if np.isfinite(m):
            assert (r["mean"], r["lo"], r["hi"]) == pytest.approx((m, lo, hi))
            assert r["lo"] <= r["mean"] <= r["hi"] and r["ci"] != "—"
        else:
            assert r["n"] == 0 and r["ci"] == "—"
    fig = plot_final_metrics(rows)
    assert isinstance(fig, Figure) and [ax.get_title() for ax in fig.axes] == ["success_rate", "steps"]


def test_report_of_the_demo_sweep_compares_with_table7(tmp_path):
    build_report([DEMO], tmp_path, n_resamples=200)
    data = json.loads((tmp_path / "report.json").read_text())
    refs = {r["arm"]: r["paper"] for r in data["rows"] if r["target"] == "500,500"}
    assert {a: (p["steps"], p["path_length"]) for a, p in refs.items() if a != "Full"} == {
        a: v for a, v in paper.ABLATION.items() if a != "Full"
    }
    assert refs["Full"]["source"] == "Tables 3, 4, 7"
    # the rliable additions: profiles, the per-step TD-error curves, the aggregate over the 3 targets
    for name in (
        "paths.png",
        "profiles.png",
        "reward_curves.png",
        "td_error_curves.png",
        "td_error_per_step_curves.png",
    ):
        assert (tmp_path / name).stat().st_size > 1000, name
    assert data["figures"]["train/td_error_per_step"] == "td_error_per_step_curves.png"
    assert data["figures"]["profiles_static"] == "profiles.png" and data["iqm_min_runs"] == 5
    md = (tmp_path / "report.md").read_text()
    assert "![performance profiles](profiles.png)" in md and "![TD error / S_n](td_error_per_step_curves.png)" in md
    agg = {r["arm"]: r["metrics"]["success_rate"] for r in data["aggregates"]}
    assert all(a["n"] == 6 and a["stat"] == "iqm" for a in agg.values())  # 2 seeds x 3 targets
    # Full: of its 6 (run, target) scores only seed 1 at (500, 500) is 1, five are 0: IQM 0, the CI reaches above
    assert agg["Full"]["mean"] == 0.0 and agg["Full"]["hi"] > 0.0


def test_demo_profiles_count_the_runs(sections):
    (sec,) = sections
    success, ratio = profile_data(sec, n_resamples=100)
    by_arm = {s["label"].split(" (")[0]: s for s in success["series"]}
    for arm in sec.arms:
        scores = [r.targets[t]["success_rate"] for r in arm.runs for t in r.targets]
        prof = by_arm[arm.label]
        assert int(prof["n"]) == len(scores) == 6
        np.testing.assert_allclose(prof["profile"], [np.mean(np.array(scores) > t) for t in prof["tau"]])
    full = next(s for s in ratio["series"] if s["label"].startswith("Full"))
    # one run x target with a ratio (Full, seed 1, (500, 500)): 1/6 of them at or below it, 0 below
    r = next(
        run.targets["500,500"]["optimality_ratio"]
        for a in sec.arms
        if a.label == "Full"
        for run in a.runs
        if run.targets["500,500"]["optimality_ratio"] is not None
    )
    assert full["profile"][full["tau"] >= r].tolist() == pytest.approx([1 / 6] * int((full["tau"] >= r).sum()))
    assert np.all(full["profile"][full["tau"] < r] == 0.0)
    scales = {a.label: td_step_scale(a.runs[0]) for a in sec.arms}
    assert scales["w/o Multi-step TD-error"] == 1.0 and scales["Full"] == pytest.approx((1 - 0.99**5) / 0.01)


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


def test_open_sweep(tmp_path):
    assert open_sweep(DEMO) == DEMO
    with pytest.raises(FileNotFoundError, match="no sweep dir"):
        open_sweep(tmp_path / "missing")
    with pytest.raises(FileNotFoundError, match="no runs"):
        open_sweep(tmp_path)
