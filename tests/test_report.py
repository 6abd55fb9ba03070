"""``rsac-report`` and the analysis modules: run dirs with known numbers (written here, like ``rsac-train`` writes
them), the real ``conf/`` tags, and one real tiny ``+experiment=nstep`` multirun."""

from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from fixtures.budgets import run_tiny_sweep
from fixtures.inprocess import run_in_process
from omegaconf import OmegaConf
from tensordict import TensorDict

from rsac_rl import paper
from rsac_rl.analysis.grouping import arm_config, group_runs
from rsac_rl.analysis.paper_refs import ablation_label, paper_reference
from rsac_rl.analysis.report_figures import first_episodes
from rsac_rl.analysis.runs import Run, find_runs, load_rollouts, load_run
from rsac_rl.analysis.stats import (
    IQM_MIN_RUNS,
    aggregate_ci,
    bootstrap_ci,
    curve_band,
    iqm,
    performance_profile,
    statistic_for,
)
from rsac_rl.analysis.tables import markdown_grid, markdown_table
from rsac_rl.cli.report import main

FIGURES = (
    "paths.png",
    "profiles.png",
    "reward_curves.png",
    "td_error_curves.png",
    "td_error_per_step_curves.png",
)


def base_config(seed: int = 0, **over: Any) -> dict[str, Any]:
    """A composed-config-like dict (the keys the report reads); ``over``: dotted keys -> values."""
    cfg = OmegaConf.create(
        {
            "seed": seed,
            "device": "cpu",
            "env": {
                "layout": "paper",
                "start": [0, 0],
                "target": [500, 500],
                "dynamic": False,
                "goal_radius": 5.0,
                "robot_radius": 0.0,
                "action": "continuous",
            },
            "algo": {"name": "rsac", "n_step": 5, "expert_pretrain": True, "prioritized": True, "lr": 5e-4},
            "model": {"residual": True, "hidden": 256, "depth": 3},
            "collector": {"total_frames": 1000},
            "eval": {"episodes": 1, "targets": None, "plots": True},
            "logger": {"backend": "csv"},
        }
    )
    for k, v in over.items():
        OmegaConf.update(cfg, k, v, force_add=True)
    return OmegaConf.to_container(cfg)


def eval_row(steps: float | None, length: float | None, success: float = 1.0, target=(500, 500), **kw) -> dict:
    opt = paper.OPTIMAL_LENGTH.get(paper.target_key(target), 500.0) - 5.0
    return {
        "episodes": 1,
        "success_rate": success,
        "collision_rate": 1.0 - success,
        "out_of_field_rate": 0.0,
        "timeout_rate": 0.0,
        "mean_steps": steps,
        "mean_path_length": length,
        "optimal_path_length": opt,
        "optimality_ratio": None if length is None else length / opt,
        "spl": 0.0 if length is None else success * opt / max(length, opt),
        "unreachable": 0,
        "mean_reward_sum": 1.0,
        "target": [float(v) for v in target],
        **kw,
    }


def fake_rollouts(targets: list[tuple[float, float]], n: int = 2, T: int = 12, dynamic: bool = False) -> dict:
    out = {}
    obs = torch.tensor(paper.OBSTACLES, dtype=torch.float32)
    for tgt in targets:
        tt = torch.tensor(tgt, dtype=torch.float32)
        frac = torch.linspace(0, 1, T + 1)[:, None]
        path = frac * tt  # straight line, never mind the obstacles
        moved = obs + torch.tensor([10.0, 5.0, 0.0, 0.0]) if dynamic else obs
        td = TensorDict(
            {
                "start": torch.zeros(n, 2),
                "target": tt.expand(n, 2).clone(),
                "obstacles_start": obs.expand(n, -1, -1).clone(),
                "obstacles_end": moved.expand(n, -1, -1).clone(),
                "steps": torch.full((n,), T, dtype=torch.long),
                "path_length": torch.full((n,), float(tt.norm())),
                "success": torch.tensor([True] + [False] * (n - 1)),
                "collision": torch.tensor([False] + [True] * (n - 1)),
                "out_of_field": torch.zeros(n, dtype=torch.bool),
                "timeout": torch.zeros(n, dtype=torch.bool),
                "reward_sum": torch.ones(n),
                "positions": path.expand(n, -1, -1).clone(),
                "rewards": torch.ones(n, T),
                "optimal_path_length": torch.full((n,), 700.0),
            },
            batch_size=[n],
        )
        out[paper.target_key(tgt)] = td.to_dict()
    return out


def make_run(
    path: Path,
    cfg: dict[str, Any],
    rows: dict[str, dict],
    curves: dict[str, list] | None = None,
    rollouts: bool = True,
) -> Path:
    """Write a run dir like ``rsac-train`` does (``.hydra/config.yaml``, eval.json, curves.json, rollouts.pt)."""
    (path / ".hydra").mkdir(parents=True, exist_ok=True)
    (path / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(cfg)))
    (path / ".hydra" / "overrides.yaml").write_text(f"- seed={cfg.get('seed', 0)}\n")
    ev = {"targets": rows, "eval_wall_s": 0.1, "train_wall_s": 1.0, "env_frames": 1000, "algo": cfg["algo"]["name"]}
    (path / "eval.json").write_text(json.dumps(ev))
    if curves is None:
        s = int(cfg.get("seed", 0))
        steps = np.arange(1, 11) * 100
        curves = {
            "train/episode_reward": [[int(x), float(np.log(x) + s)] for x in steps],
            "train/td_error": [[int(x), float(1.0 / x + 0.01 * s)] for x in steps],
        }
    if curves:
        (path / "curves.json").write_text(json.dumps(curves))
    if rollouts:
        targets = [tuple(float(v) for v in k.split(",")) for k in rows if k != "random"]
        torch.save(fake_rollouts(targets, dynamic=cfg["env"]["dynamic"]), path / "rollouts.pt")
    return path


def report_json(out: Path) -> dict:
    return json.loads((out / "report.json").read_text())


def report_md(out: Path) -> str:
    return (out / "report.md").read_text()


def rows_of(data: dict, arm: str, target: str = "500,500", section: str | None = None) -> dict:
    found = [
        r
        for r in data["rows"]
        if r["arm"] == arm and r["target"] == target and (section is None or r["section"] == section)
    ]
    assert len(found) == 1, (arm, target, [(r["arm"], r["target"]) for r in data["rows"]])
    return found[0]


def assert_figures(out: Path, names=FIGURES) -> None:
    import matplotlib.image as mpimg

    for name in names:
        p = out / name
        assert p.is_file() and p.stat().st_size > 1000, name
        assert mpimg.imread(p).ndim == 3


# ------------------------------------------------------------------------------------------- rliable stats
def rliable_direct(x: np.ndarray, fn, reps: int, seed: int):
    """rliable called directly on one task ``[runs, 1]``, numpy's global RNG seeded like :mod:`stats` does."""
    from rliable import library as rly

    np.random.seed(seed)
    point, ci = rly.get_interval_estimates({"x": x[:, None]}, lambda s: np.array([fn(s)]), reps=reps)
    return float(point["x"][0]), float(ci["x"][0, 0]), float(ci["x"][1, 0])


def test_bootstrap_ci_is_rliables_interval():
    from rliable import metrics as rlm

    few = np.array([3.0, 1.0, 4.0, 1.5])  # 4 < IQM_MIN_RUNS runs: mean
    many = np.array([3.0, 1.0, 4.0, 1.5, 9.0, 2.6, 5.0])  # 7 runs: IQM
    assert bootstrap_ci(few, n_resamples=500, seed=7) == rliable_direct(few, rlm.aggregate_mean, 500, 7)
    assert bootstrap_ci(many, n_resamples=500, seed=7) == rliable_direct(many, rlm.aggregate_iqm, 500, 7)
    assert bootstrap_ci(many, 500, seed=7, statistic="mean") == rliable_direct(many, rlm.aggregate_mean, 500, 7)
    # deterministic per seed, and the caller's global numpy stream is left where it was
    np.random.seed(123)
    expected = np.random.rand()
    np.random.seed(123)
    assert bootstrap_ci(many, 200, seed=3) == bootstrap_ci(many, 200, seed=3) != bootstrap_ci(many, 200, seed=4)
    assert np.random.rand() == expected


def test_our_iqm_is_rliables_and_scipys_bit_for_bit():
    """``stats.iqm`` replaces ``rliable.metrics.aggregate_iqm`` / ``scipy.stats.trim_mean`` inside the
    bootstraps (a report's cost): the same floats, on whole samples, columns and bootstrap resamples."""
    import scipy.stats
    from rliable import metrics as rlm

    rng = np.random.default_rng(0)
    for n in range(1, 41):
        x = np.round(rng.normal(size=n) * 10.0 ** rng.integers(-3, 4), int(rng.integers(1, 6)))
        assert iqm(x[:, None]) == rlm.aggregate_iqm(x[:, None])
        s = rng.normal(size=(n, int(rng.integers(1, 120))))
        resample = s[rng.integers(0, n, size=n)]
        for a in (s, resample):
            assert np.array_equal(iqm(a, axis=0), scipy.stats.trim_mean(a, 0.25, axis=0))
    assert iqm([1.0, 2.0, 3.0, 4.0, 100.0]) == 3.0  # int(0.25 * 5) = 1 dropped at each end
    with pytest.raises(ValueError, match="axis"):
        iqm(np.ones((3, 2)), axis=1)


def test_bootstrap_ci_hand_cases():
    # resample means of [1, 2, 3] lie in [1, 3]; all-1 / all-3 resamples have p = 1/27 > 2.5 % each
    assert bootstrap_ci([1.0, 2.0, 3.0]) == (2.0, 1.0, 3.0)
    assert bootstrap_ci([7.5]) == (7.5, 7.5, 7.5)
    assert bootstrap_ci([4.0, 4.0, 4.0]) == (4.0, 4.0, 4.0)
    assert bootstrap_ci([2.0, None, float("nan"), 4.0])[0] == 3.0  # non-finite values dropped
    assert all(math.isnan(v) for v in bootstrap_ci([]))
    with pytest.raises(ValueError, match="statistic"):
        bootstrap_ci([1.0, 2.0], statistic="median")
    # large normal sample: the mean's interval is close to mean +- 1.96 sd / sqrt(n)
    x = np.random.default_rng(0).normal(10.0, 2.0, size=400)
    m, lo, hi = bootstrap_ci(x, n_resamples=4000, statistic="mean")
    half = 1.96 * x.std(ddof=1) / math.sqrt(x.size)
    assert m == pytest.approx(x.mean())
    assert lo == pytest.approx(m - half, abs=0.05) and hi == pytest.approx(m + half, abs=0.05)


def test_iqm_from_five_runs_mean_below():
    assert [statistic_for(n) for n in (1, 4, 5, 50)] == ["mean", "mean", "iqm", "iqm"] and IQM_MIN_RUNS == 5
    # 4 runs: the mean (1 + 2 + 3 + 100) / 4; 5 runs: the IQM drops one run at each end, (2 + 3 + 4) / 3
    assert bootstrap_ci([1.0, 2.0, 3.0, 100.0])[0] == pytest.approx(26.5)
    assert bootstrap_ci([1.0, 2.0, 3.0, 4.0, 100.0])[0] == pytest.approx(3.0)
    # 8 runs: trimming int(0.25 * 8) = 2 at each end leaves 2..5
    assert bootstrap_ci([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 70.0])[0] == pytest.approx(3.5)
    # over tasks: below 5 pooled runs the mean of the task means ((0 + 1) / 2 + 1) / 2 ...
    m, lo, hi, stat, n = aggregate_ci([[0.0, 1.0], [1.0, None]])
    assert (m, stat, n) == (pytest.approx(0.75), "mean", 3) and 0.5 <= lo <= m <= hi <= 1.0
    # ... from 5 on the IQM of the pooled runs: sorted 0, 0, .2, .5, 1, 1, 1, 1 -> mean of .2, .5, 1, 1
    m, lo, hi, stat, n = aggregate_ci([[0.0, 1.0, 1.0], [0.5, 0.2], [1.0, 0.0, 1.0]])
    assert (m, stat, n) == (pytest.approx(0.675), "iqm", 8) and lo <= m <= hi
    assert aggregate_ci([[2.0], [2.0, 2.0]])[:3] == (2.0, 2.0, 2.0)
    assert aggregate_ci([[], [None]])[4] == 0


def test_performance_profiles_hand_checked_on_three_runs():
    from rliable import library as rly

    taus = np.array([0.0, 0.4, 0.5, 0.9, 1.0])
    succ = performance_profile([[0.0, 0.5, 1.0]], taus, n_resamples=300)
    np.testing.assert_allclose(succ["profile"], [2 / 3, 2 / 3, 1 / 3, 1 / 3, 0.0])  # runs with success > tau
    assert int(succ["n"]) == 3 and np.all(succ["lo"] <= succ["profile"]) and np.all(succ["profile"] <= succ["hi"])
    # the same point values as rliable's own profile of the [3 runs, 1 task] score matrix
    prof, _ = rly.create_performance_profile({"a": np.array([[0.0], [0.5], [1.0]])}, taus, reps=10)
    np.testing.assert_allclose(succ["profile"], prof["a"])
    # path ratio, lower is better: runs with ratio <= tau; the run with no successful episode never counts
    ratio = performance_profile([[1.0, 1.2, None]], np.array([0.99, 1.0, 1.1, 1.2, 2.0]), lower_is_better=True)
    np.testing.assert_allclose(ratio["profile"], [0.0, 1 / 3, 1 / 3, 2 / 3, 2 / 3])
    # two targets pool their runs: 3 of 4 runs have success > 0.5
    two = performance_profile([[1.0, 0.0], [0.75, 1.0]], np.array([0.5]), n_resamples=300, seed=1)
    assert two["profile"][0] == pytest.approx(0.75) and two["hi"][0] == 1.0
    assert performance_profile([[0.9, 0.1, 0.5]], taus, n_resamples=300, seed=2)["lo"].tolist() == (
        performance_profile([[0.9, 0.1, 0.5]], taus, n_resamples=300, seed=2)["lo"].tolist()
    )


def test_curve_band_interpolates_onto_a_common_grid():
    a = np.array([[0, 0.0], [10, 10.0]])
    b = np.array([[0, 2.0], [5, 7.0], [10, 12.0]])
    band = curve_band([a, b], n_points=11, n_resamples=500)
    assert band["x"][0] == 0 and band["x"][-1] == 10
    np.testing.assert_allclose(band["mean"], band["x"] + 1.0)
    assert np.all(band["lo"] <= band["mean"]) and np.all(band["hi"] >= band["mean"])
    assert np.all(band["n"] == 2) and not band["iqm"].any()
    one = curve_band([a])
    np.testing.assert_allclose(one["lo"], one["mean"])
    assert curve_band([np.zeros((0, 2))])["x"].size == 0


def test_curve_band_is_rliable_per_point():
    from rliable import library as rly
    from scipy.stats import trim_mean

    rng = np.random.default_rng(0)
    steps = np.arange(5.0)
    ys = rng.normal(size=(6, 5))
    band = curve_band([np.column_stack([steps, y]) for y in ys], n_points=5, n_resamples=400, seed=3)
    # 6 runs per point: the IQM (25 % trimmed mean) per point, and rliable's per-point stratified interval
    np.random.seed(3)
    _, ci = rly.get_interval_estimates({"x": ys}, lambda s: trim_mean(s, 0.25, axis=0), reps=400)
    assert band["iqm"].all() and np.all(band["n"] == 6)
    np.testing.assert_allclose(band["mean"], trim_mean(ys, 0.25, axis=0))
    np.testing.assert_allclose(band["lo"], ci["x"][0])
    np.testing.assert_allclose(band["hi"], ci["x"][1])
    # a run that covers only part of the grid: fewer runs (mean) where it is missing
    short = np.column_stack([steps[:3], ys[0, :3]])
    mixed = curve_band([short, *(np.column_stack([steps, y]) for y in ys[1:4])], n_points=5, n_resamples=200)
    assert mixed["n"].tolist() == [4, 4, 4, 3, 3] and not mixed["iqm"].any()
    np.testing.assert_allclose(mixed["mean"][3:], ys[1:4, 3:].mean(axis=0))


def test_td_step_scale_is_the_discount_sum_of_the_n_step_return(tmp_path, monkeypatch):
    import rsac_rl.analysis.figures as figs
    from rsac_rl.analysis.report_figures import curve_figure, td_step_scale

    runs = [
        Run(tmp_path / str(n), OmegaConf.create(base_config(0, **{"algo.n_step": n, "algo.gamma": 0.9})), {})
        for n in (1, 5)
    ]
    assert td_step_scale(runs[0]) == 1.0
    assert td_step_scale(runs[1]) == pytest.approx(1 + 0.9 + 0.81 + 0.729 + 0.6561)
    assert td_step_scale(Run(tmp_path, OmegaConf.create({}), {})) == 1.0  # no config: 1-step
    for r in runs:
        r.curves = {"train/td_error": np.array([[100.0, 4.0], [200.0, 2.0]])}
    seen = {}
    monkeypatch.setattr(figs, "plot_curve_bands", lambda groups, path, *a, **k: seen.update(groups) or path)
    curve_figure(group_runs(runs), "train/td_error", tmp_path / "x.png", "TD", scale=td_step_scale, n_resamples=50)
    means = {s["label"].split(" (")[0]: s["mean"].tolist() for s in seen["Static obstacles"]}
    assert means["algo.n_step=1"] == [4.0, 2.0]
    assert means["algo.n_step=5"] == pytest.approx([4.0 / 4.0951, 2.0 / 4.0951])


# ------------------------------------------------------------------------------------------------ grouping
def runs_of(tmp: Path, *configs: dict[str, Any]) -> list[Run]:
    """In-memory runs (no files) with the given composed configs, one per config."""
    return [Run(tmp / str(i), OmegaConf.create(c), {"targets": {}}) for i, c in enumerate(configs)]


def labels(sections) -> dict[str, list[str]]:
    return {s.slug: [a.label for a in s.arms] for s in sections}


def test_arms_are_the_experiment_and_arm_tags(tmp_path):
    abl = [
        base_config(s, experiment="ablation", arm=a, **over)
        for a, over in (("no_multistep", {"algo.n_step": 1}), ("full", {}), ("no_expert", {}), ("no_residual", {}))
        for s in (1, 0)
    ]
    (sec,) = group_runs(runs_of(tmp_path, *abl))
    assert [a.label for a in sec.arms] == list(paper.ABLATION)  # the paper's Table 7 order
    assert all(a.seeds == [0, 1] for a in sec.arms) and sec.arms[0].tag == "no_expert"
    # compare: algorithm tags, static and dynamic sections; an expert evaluation is its own arm
    cmp = [
        base_config(0, experiment="compare", arm=n, **{"algo.name": n, "env.dynamic": d})
        for n in ("rsac", "dqn", "d3qn")
        for d in (False, True)
    ]
    expert = base_config(0, policy="expert")
    assert labels(group_runs(runs_of(tmp_path, *cmp, expert))) == {
        "static": ["Expert", "DQN", "D3QN", "R-SAC"],
        "dynamic": ["DQN", "D3QN", "R-SAC"],
    }
    # one tag in two experiments: the experiment tells them apart
    static = base_config(0, experiment="paper_static", arm="rsac")
    assert labels(group_runs(runs_of(tmp_path, cmp[0], static))) == {
        "static": ["R-SAC (compare)", "R-SAC (paper_static)"]
    }


def test_untagged_runs_fall_back_to_the_keys_that_differ(tmp_path):
    ns = [base_config(s, **{"algo.n_step": n}) for n in (10, 1, 5) for s in (0, 1)]
    (sec,) = group_runs(runs_of(tmp_path, *ns))
    assert [a.label for a in sec.arms] == ["algo.n_step=1", "algo.n_step=5", "algo.n_step=10"]
    assert [a.tag for a in sec.arms] == [None] * 3 and all(len(a.runs) == 2 for a in sec.arms)
    (one,) = group_runs(runs_of(tmp_path, base_config(0), base_config(1, **{"logger.backend": "tensorboard"})))
    assert [a.label for a in one.arms] == ["R-SAC"]  # seed and logger do not separate arms
    lr = [base_config(0, **{"algo.lr": v, "model.hidden": 64}) for v in (1e-3, 5e-4)]
    assert labels(group_runs(runs_of(tmp_path, *lr))) == {"static": ["algo.lr=0.0005", "algo.lr=0.001"]}
    # --ignore: a key that does not separate untagged runs
    assert labels(group_runs(runs_of(tmp_path, *lr), ignore=["algo.lr"])) == {"static": ["R-SAC"]}


def test_a_tagged_arm_keeps_runs_whose_configs_differ_and_says_so(tmp_path, caplog):
    a = base_config(0, experiment="nstep", arm="n_step=5")
    b = base_config(1, experiment="nstep", arm="n_step=5", **{"model.hidden": 64})
    with caplog.at_level(logging.WARNING):
        (sec,) = group_runs(runs_of(tmp_path, b, a))
    assert [x.label for x in sec.arms] == ["n_step=5"] and sec.arms[0].seeds == [0, 1]
    assert sec.arms[0].config["model.hidden"] == 256  # the arm's config is its lowest seed's
    assert "model.hidden" in caplog.text


def test_tags_of_the_real_conf_resolve_in_the_saved_config(tmp_path):
    """Hydra saves ``.hydra/config.yaml`` unresolved: ``arm: ${algo.name}`` must resolve when loaded."""
    from hydra import compose, initialize_config_dir

    from rsac_rl.configs import conf_dir

    grids = {
        "ablation": [[f"+arm={a}"] for a in ("no_residual", "full", "no_multistep", "no_expert")],
        "compare": [["algo=dqn"], ["algo=d3qn", "env=dynamic"], ["algo=rsac"]],
        "nstep": [["algo.n_step=10"], ["algo.n_step=1"]],
        "paper_static": [["env.target=[600,100]"], ["env.target=[500,500]"]],
    }
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfgs = {g: [compose("config", overrides=[f"+experiment={g}", *o]) for o in over] for g, over in grids.items()}
    runs = {}
    for g, cs in cfgs.items():
        for i, c in enumerate(cs):
            d = tmp_path / g / str(i)
            (d / ".hydra").mkdir(parents=True)
            (d / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(c))  # unresolved, as Hydra writes it
            (d / "eval.json").write_text(json.dumps({"targets": {}}))
        runs[g] = [load_run(p) for p in find_runs(tmp_path / g)]
    assert "${algo.name}" in (tmp_path / "compare" / "0" / ".hydra" / "config.yaml").read_text()
    assert [r.arm for r in runs["compare"]] == ["dqn", "d3qn", "rsac"]
    assert all(r.experiment == g for g, rs in runs.items() for r in rs)
    assert labels(group_runs(runs["ablation"])) == {"static": list(paper.ABLATION)}
    assert labels(group_runs(runs["compare"])) == {"static": ["DQN", "R-SAC"], "dynamic": ["D3QN"]}
    assert labels(group_runs(runs["nstep"])) == {"static": ["n_step=1", "n_step=10"]}
    assert labels(group_runs(runs["paper_static"])) == {"static": ["R-SAC"]}  # targets are rows, not arms
    no_expert = arm_config(runs["ablation"][3])
    ref = paper_reference(no_expert, "500,500", dynamic=False)
    assert (ref.steps, ref.path_length, ref.source) == (192, 967.56, "Table 7")
    assert paper_reference(no_expert, "500,500", dynamic=True) is None  # the paper has no dynamic ablation
    assert paper_reference(arm_config(runs["nstep"][1]), "500,500").source == "Table 7"  # n = 1: w/o multi-step


def test_ablation_label_from_the_mechanisms():
    from rsac_rl.analysis.grouping import flatten_config

    flat = {
        n: flatten_config(base_config(**over))
        for n, over in (("full", {}), ("two_off", {"algo.n_step": 1, "model.residual": False}))
    }
    assert ablation_label(flat["full"]) == "Full"
    assert ablation_label(flat["two_off"]) is None
    assert ablation_label(flatten_config(base_config(**{"algo.expert_pretrain": False}))) == "w/o Expert Experience"
    assert ablation_label(flatten_config(base_config(arm="no_residual"))) == "w/o Residual-like Network"
    assert ablation_label(flatten_config(base_config(**{"algo.name": "dqn"}))) is None


def test_one_markdown_writer():
    assert markdown_grid(["a", "b"], [[1, "x|y"]]) == "| a | b |\n|---|---|\n| 1 | x\\|y |"
    rows = [{"a": 1.5, "b": None, "c": [1, 2], "d": "p|q"}]
    assert markdown_table(rows) == "| a | b | c | d |\n|---|---|---|---|\n| 1.5 | — | (1, 2) | p\\|q |"
    assert markdown_table(rows, ["d", "a"]).splitlines()[-1] == "| p\\|q | 1.5 |"
    assert markdown_table([]) == "_no rows_"


# ----------------------------------------------------------------------------------------------- tables
def test_table_values_mean_ci_and_paper_column(tmp_path):
    steps = [170.0, 172.0, 180.0]
    lengths = [855.0, 861.0, 900.0]
    for s, (st, pl) in enumerate(zip(steps, lengths, strict=True)):
        rows = {"500,500": eval_row(st, pl), "200,400": eval_row(130.0 + s, 650.0 + s, target=(200, 400))}
        make_run(tmp_path / "sweep" / str(s), base_config(seed=s), rows)
    out = tmp_path / "out"
    assert main([str(tmp_path / "sweep"), "--out", str(out)]) == 0
    data = report_json(out)
    assert [a["label"] for a in data["arms"]] == ["R-SAC"] and data["arms"][0]["seeds"] == [0, 1, 2]
    row = rows_of(data, "R-SAC")
    st, pl = row["metrics"]["steps"], row["metrics"]["path_length"]
    assert st["mean"] == pytest.approx(np.mean(steps)) and st["n"] == 3
    assert pl["mean"] == pytest.approx(np.mean(lengths))
    assert st["lo"] <= st["mean"] <= st["hi"] and st["lo"] >= min(steps) and st["hi"] <= max(steps)
    assert pl["lo"] < pl["mean"] < pl["hi"]
    assert row["paper"] == {"steps": 171, "path_length": 860.87, "source": "Tables 3, 4, 7"}
    assert row["optimum"] == paper.OPTIMAL_LENGTH["500,500"]
    row2 = rows_of(data, "R-SAC", "200,400")
    assert row2["paper"]["steps"] == paper.RSAC_STATIC["200,400"][0] and row2["paper"]["source"] == "Table 3"
    md = (out / "report.md").read_text()
    assert f"| (500, 500) | R-SAC | 3 | mean | {np.mean(steps):.1f} [" in md
    assert "| 171 | 860.87 | Tables 3, 4, 7 | 712.92 |" in md
    assert "| (200, 400) | R-SAC | 3 | mean | 131.0 [" in md
    assert md.index("(500, 500) | R-SAC") < md.index("(200, 400) | R-SAC")  # the paper's target order
    assert "optimum − `env.goal_radius`" in md  # the goal-disk note
    assert_figures(out)


def test_five_seeds_report_the_iqm_and_aggregate_over_targets(tmp_path):
    steps = [170.0, 400.0, 172.0, 180.0, 171.0]  # IQM: sorted, drop one at each end: (171 + 172 + 180) / 3
    for s, st in enumerate(steps):
        rows = {"500,500": eval_row(st, 5.0 * st), "200,400": eval_row(None, None, 0.0, target=(200, 400))}
        if s == 4:
            rows["200,400"] = eval_row(130.0, 650.0, target=(200, 400))
        make_run(tmp_path / "s" / str(s), base_config(seed=s), rows)
    out = tmp_path / "o"
    assert main([str(tmp_path / "s"), "--out", str(out), "--resamples", "300"]) == 0
    data = report_json(out)
    cell = rows_of(data, "R-SAC")["metrics"]["steps"]
    assert cell["stat"] == "iqm" and cell["n"] == 5 and cell["mean"] == pytest.approx((171 + 172 + 180) / 3)
    one = rows_of(data, "R-SAC", "200,400")["metrics"]
    assert one["steps"]["stat"] == "mean" and one["steps"]["n"] == 1 and one["success_rate"]["stat"] == "iqm"
    md = (out / "report.md").read_text()
    assert f"| (500, 500) | R-SAC | 5 | IQM | {(171 + 172 + 180) / 3:.1f} [" in md
    assert "| (200, 400) | R-SAC | 5 | IQM | 130.0 (1/5) (mean) |" in md
    # aggregate over the 2 targets: 10 (run, target) success scores (five 1s, four 0s, one 1) -> IQM
    (agg,) = data["aggregates"]
    succ, ratio = agg["metrics"]["success_rate"], agg["metrics"]["optimality_ratio"]
    assert (agg["targets"], agg["runs"], succ["stat"], succ["n"]) == (2, 10, "iqm", 10)
    from scipy.stats import trim_mean

    assert succ["mean"] == pytest.approx(trim_mean([1.0] * 6 + [0.0] * 4, 0.25))
    ratios = [5.0 * st / (paper.OPTIMAL_LENGTH["500,500"] - 5.0) for st in steps]
    ratios.append(650.0 / (paper.OPTIMAL_LENGTH["200,400"] - 5.0))
    assert ratio["n"] == 6 and ratio["mean"] == pytest.approx(trim_mean(ratios, 0.25))
    assert "### Aggregate over targets" in md and f"| R-SAC | 2 | 10 | IQM {succ['mean']:.2f} [" in md
    assert "IQM** (interquartile mean" in md and "from 5 values on" in md  # the rule, stated
    assert "(profiles.png)" in md and "(td_error_per_step_curves.png)" in md
    assert_figures(out)


def test_one_seed_prints_plain_values_and_missing_success(tmp_path):
    make_run(tmp_path / "a", base_config(seed=0), {"500,500": eval_row(150.0, 760.5)})
    make_run(tmp_path / "b", base_config(seed=0, **{"algo.n_step": 1}), {"500,500": eval_row(None, None, 0.0)})
    assert main([str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "o")]) == 0
    md = (tmp_path / "o" / "report.md").read_text()
    assert "| (500, 500) | algo.n_step=5 | 1 | mean | 150.0 | 760.50 | 171 | 860.87 |" in md
    assert "| (500, 500) | algo.n_step=1 | 1 | mean | — | — | 174 | 876.42 | Table 7 |" in md


def test_ablation_report_uses_paper_labels_and_table7(tmp_path):
    arms = {
        "w/o Expert Experience": ("no_expert", {"algo.expert_pretrain": False}),
        "w/o Residual-like Network": ("no_residual", {"model.residual": False}),
        "w/o Multi-step TD-error": ("no_multistep", {"algo.n_step": 1}),
        "Full": ("full", {}),
    }
    job = 0
    for tag, over in arms.values():
        for seed in (0, 1):
            cfg = base_config(seed, experiment="ablation", arm=tag, **over)
            make_run(tmp_path / "m" / str(job), cfg, {"500,500": eval_row(175.0 + seed, 880.0)})
            job += 1
    assert main([str(tmp_path / "m")]) == 0  # OUT defaults to the first DIR
    data = report_json(tmp_path / "m")
    assert [a["label"] for a in data["arms"]] == list(arms)
    assert [(a["experiment"], a["arm"]) for a in data["arms"]] == [("ablation", t) for t, _ in arms.values()]
    for label, (s, p) in paper.ABLATION.items():
        row = rows_of(data, label)
        assert (row["paper"]["steps"], row["paper"]["path_length"]) == (s, p)
        assert row["metrics"]["steps"]["mean"] == pytest.approx(175.5)
    md = (tmp_path / "m" / "report.md").read_text()
    assert "| (500, 500) | w/o Expert Experience | 2 | mean | 175.5 [175.0, 176.0] |" in md
    assert_figures(tmp_path / "m")


def test_compare_static_and_dynamic_sections(tmp_path):
    job = 0
    for dyn in (False, True):
        for name in ("dqn", "d3qn", "rsac"):
            cfg = base_config(0, experiment="compare", arm=name, **{"algo.name": name, "env.dynamic": dyn})
            make_run(tmp_path / "c" / str(job), cfg, {"500,500": eval_row(200.0, 1000.0)})
            job += 1
    out = tmp_path / "out"
    assert main([str(tmp_path / "c"), "--out", str(out)]) == 0
    data = report_json(out)
    assert rows_of(data, "DQN", section="static")["paper"]["steps"] == 195
    assert rows_of(data, "DQN", section="dynamic")["paper"] == {
        "steps": 218,
        "path_length": 1097.56,
        "source": "Table 6",
    }
    assert rows_of(data, "R-SAC", section="dynamic")["paper"]["source"] == "Tables 5, 6"
    md = (out / "report.md").read_text()
    assert md.index("## Static obstacles") < md.index("## Dynamic obstacles")
    per_section = [f"{k}_{s}.png" for k in ("paths", "profiles") for s in ("static", "dynamic")]
    assert_figures(out, (*per_section, "reward_curves.png", "td_error_curves.png", "td_error_per_step_curves.png"))
    assert not (out / "paths.png").exists() and not (out / "profiles.png").exists()
    assert md.index("(profiles_static.png)") < md.index("## Dynamic obstacles") < md.index("(profiles_dynamic.png)")


def test_several_experiments_get_a_report_each_and_one_that_holds_them(tmp_path):
    """make paper's case: runs of two grids. Each grid's report (out/<experiment>/) is the one that grid alone
    gives; out/report.md indexes them in the paper's order (compare before ablation) and inlines their tables
    and figures; with --one-report all arms share one set of tables, labels suffixed by grid."""
    job = 0
    for name in ("dqn", "rsac"):
        cfg = base_config(0, experiment="compare", arm=name, **{"algo.name": name})
        make_run(tmp_path / "grids" / "compare" / str(job), cfg, {"500,500": eval_row(200.0, 1000.0)})
        job += 1
    for tag in ("full", "no_residual"):
        for seed in (0, 1):
            cfg = base_config(seed, experiment="ablation", arm=tag, **{"model.residual": tag == "full"})
            make_run(tmp_path / "grids" / "ablation" / str(job), cfg, {"500,500": eval_row(171.0 + seed, 860.0)})
            job += 1
    grids = tmp_path / "grids"
    (tmp_path / "all").mkdir()
    (tmp_path / "all" / "before_after_ablation.md").write_text("| arm | ratio |\n|---|---|\n| full | 1.01 |\n")
    assert main([str(grids), "--out", str(tmp_path / "all")]) == 0
    assert main([str(grids / "ablation"), "--out", str(tmp_path / "alone")]) == 0
    alone, sub = report_json(tmp_path / "alone"), report_json(tmp_path / "all" / "ablation")
    assert sub["rows"] == alone["rows"] and sub["aggregates"] == alone["aggregates"]
    assert [a["label"] for a in sub["arms"]] == ["w/o Residual-like Network", "Full"]  # no grid suffix
    assert_figures(tmp_path / "all" / "ablation", ("paths.png", "profiles.png", "reward_curves.png"))
    top = report_json(tmp_path / "all")
    assert list(top["experiments"]) == ["compare", "ablation"]
    assert {r["experiment"] for r in top["rows"]} == {"compare", "ablation"} and len(top["rows"]) == 4
    md = (tmp_path / "all" / "report.md").read_text()
    assert "| `ablation` | Ablation (Table 7, Figs. 15-16) | 4 | 2 | [ablation/report.md](ablation/report.md) |" in md
    assert md.index("## compare:") < md.index("## ablation:") and "](ablation/paths.png)" in md
    assert (
        md.index("## ablation:")
        < md.index("### Before and after RL (`before_after_ablation.md`")
        < md.index("| full | 1.01 |")
    )
    assert "\n### Static obstacles" in md and "\n## Runs" not in md  # one level down; runs in the sub-reports
    assert "Wall time" not in md  # no grid_times.json beside it
    times_file = tmp_path / "all" / "grid_times.json"
    times_file.write_text("")  # what a failed grid_times.py leaves: ignored
    assert main([str(grids), "--out", str(tmp_path / "all")]) == 0 and "Wall time" not in report_md(tmp_path / "all")
    ablation = {"dir": str((grids / "ablation").resolve()), "runs": 4, "reused": 1, "wall_min": 3.5}
    elsewhere = {"dir": str(tmp_path / "elsewhere"), "runs": 2, "wall_min": 1.2}
    times = {"grids": {"ablation": ablation, "compare": elsewhere}}
    times_file.write_text(json.dumps(times))
    assert main([str(grids / "compare"), str(grids / "ablation"), "--out", str(tmp_path / "all")]) == 0
    md = report_md(tmp_path / "all")
    row = "| `ablation` | Ablation (Table 7, Figs. 15-16) | 4 | 2 | 3.5 min (1 of 4 runs copied) | [ablation/report.md]"
    assert row in md and "| — | [compare/report.md]" in md  # compare's time is of another dir: not shown
    assert main([str(grids), "--out", str(tmp_path / "one"), "--one-report"]) == 0
    assert not (tmp_path / "one" / "ablation").exists()
    assert "Full" in {a["label"] for a in report_json(tmp_path / "one")["arms"]}


def test_target_sweep_is_one_arm_with_a_row_per_target(tmp_path):
    # +experiment=paper_static sweeps env.target: each run trains and evaluates one target
    job = 0
    for tgt in ((500, 500), (600, 100), (300, 500)):
        for seed in (0, 1):
            cfg = base_config(seed, experiment="paper_static", arm="rsac", **{"env.target": list(tgt)})
            make_run(tmp_path / "p" / str(job), cfg, {paper.target_key(tgt): eval_row(150.0 + seed, 700.0, target=tgt)})
            job += 1
    assert main([str(tmp_path / "p")]) == 0
    data = report_json(tmp_path / "p")
    assert [a["label"] for a in data["arms"]] == ["R-SAC"]
    assert [r["target"] for r in data["rows"]] == ["500,500", "600,100", "300,500"]  # the paper's order
    for r in data["rows"]:
        assert r["seeds"] == 2 and r["metrics"]["steps"]["mean"] == pytest.approx(150.5)
        assert (r["paper"]["steps"], r["paper"]["path_length"]) == paper.RSAC_STATIC[r["target"]]
    (sec,) = group_runs([load_run(p, rollouts=False) for p in find_runs(tmp_path / "p")])
    eps = first_episodes(sec.arms[0])
    assert sorted(eps) == ["300,500", "500,500", "600,100"]
    assert all(run.seed == 0 and td.batch_size[0] == 1 for run, td in eps.values())


def test_random_rows_and_eval_start(tmp_path):
    # +experiment=generalist: random training targets, evaluation from (0, 0) on fixed targets and "random"
    cfg = base_config(0, **{"env.start": "random", "env.target": "random", "eval.start": [0, 0]})
    rows = {"random": eval_row(80.0, 400.0, target=(0, 0)), "500,500": eval_row(150.0, 720.0)}
    rows["random"]["target"] = "random"
    make_run(tmp_path / "g", cfg, rows)
    assert main([str(tmp_path / "g")]) == 0
    data = report_json(tmp_path / "g")
    assert [r["target"] for r in data["rows"]] == ["500,500", "random"]
    assert data["rows"][0]["paper"]["steps"] == 171 and data["rows"][1]["paper"] is None
    assert data["rows"][1]["optimum"] is None
    assert_figures(tmp_path / "g")


def test_runs_without_curves_or_rollouts_still_count(tmp_path):
    make_run(tmp_path / "r" / "0", base_config(0), {"500,500": eval_row(170.0, 850.0)})
    make_run(tmp_path / "r" / "1", base_config(1), {"500,500": eval_row(180.0, 870.0)}, curves={}, rollouts=False)
    make_run(tmp_path / "r" / "2", base_config(2, **{"algo.n_step": 1}), {"500,500": eval_row(190.0, 950.0)}, {}, False)
    out = tmp_path / "o"
    assert main([str(tmp_path / "r"), "--out", str(out)]) == 0
    data = report_json(out)
    assert rows_of(data, "algo.n_step=5")["metrics"]["steps"]["mean"] == pytest.approx(175.0)
    assert rows_of(data, "algo.n_step=1")["metrics"]["path_length"]["mean"] == pytest.approx(950.0)
    md = (out / "report.md").read_text()
    assert "No `train/episode_reward` logged by: static/algo.n_step=1" in md
    assert_figures(out)


def test_no_runs_is_an_error(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main([str(tmp_path / "empty")]) == 2
    err = capsys.readouterr().err
    assert "[rsac_rl] ERROR: rsac-report:" in err and "no runs found" in err
    assert main([str(tmp_path / "missing")]) == 2
    assert "no such directory" in capsys.readouterr().err
    make_run(tmp_path / "ok", base_config(0), {"500,500": eval_row(170.0, 850.0)})
    assert main([str(tmp_path / "ok"), str(tmp_path / "empty")]) == 2  # every DIR must hold runs


# ---------------------------------------------------------------------------------------------- run helpers
def test_runs_helpers(tmp_path):
    for j in (10, 2, 0):
        make_run(tmp_path / "m" / str(j), base_config(j), {"500,500": eval_row(170.0, 850.0)})
    (tmp_path / "m" / "multirun.yaml").write_text("hydra: {}\n")
    found = find_runs(tmp_path / "m")
    assert [p.name for p in found] == ["0", "2", "10"]
    assert find_runs(tmp_path / "m" / "2", tmp_path / "m") == [found[1], found[0], found[2]]
    run = load_run(found[2])
    assert run.seed == 10 and run.config.algo.name == "rsac" and run.overrides == ["seed=10"]
    assert run.eval["targets"]["500,500"]["mean_steps"] == 170.0
    assert run.curves["train/td_error"].shape == (10, 2)
    td = run.rollouts["500,500"]
    assert isinstance(td, TensorDict) and td.batch_size == torch.Size([2])
    assert td["positions"].shape == (2, 13, 2) and td["success"].dtype == torch.bool
    assert load_rollouts(found[0] / "rollouts.pt").keys() == run.rollouts.keys()
    assert load_run(found[0], rollouts=False).rollouts is None
    with pytest.raises(FileNotFoundError):
        load_run(tmp_path)


# ------------------------------------------------------------------------------------------ real multirun
def test_report_from_a_real_tiny_multirun(tmp_path):
    sweep = run_tiny_sweep(tmp_path / "sweep", "+experiment=nstep", "seed=0", "algo.n_step=1,5")
    assert len(find_runs(sweep)) == 2
    assert "arm: n_step=${algo.n_step}" in (sweep / "0" / ".hydra" / "config.yaml").read_text()  # unresolved
    proc = run_in_process("rsac-report", [str(sweep)], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.strip().endswith("report.md")
    data = report_json(sweep)
    assert [(a["label"], a["experiment"]) for a in data["arms"]] == [("n_step=1", "nstep"), ("n_step=5", "nstep")]
    assert {r["arm"] for r in data["rows"]} == {"n_step=1", "n_step=5"}
    assert rows_of(data, "n_step=5")["paper"]["steps"] == 171
    md = (sweep / "report.md").read_text()
    assert "### Steps and path length" in md and "| (500, 500) | n_step=1 | 1 |" in md
    assert_figures(sweep)
