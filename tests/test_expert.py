"""Expert policy, expert datasets and the evaluator (``rsac-eval``, ``rsac-expert``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from smoke import run_cli

from rsac_rl import paper
from rsac_rl.config_checks import validate
from rsac_rl.configs import ConfigError, conf_dir
from rsac_rl.data.expert_dataset import (
    collect_expert_data,
    dataset_meta,
    load_dataset,
    mc_returns,
    save_dataset,
)
from rsac_rl.envs import FieldEnv
from rsac_rl.envs.layouts import Layout
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.evaluation.rollout import rollout
from rsac_rl.planning.expert import EXPERT_KINDS, EnvBoundExpert, ExpertPolicy, make_expert, unit_headings
from rsac_rl.planning.reactive import BugExpert

ROOT = Path(__file__).resolve().parents[1]


def test_continuous_expert_reaches_all_paper_targets_near_optimally():
    res = evaluate(EnvBoundExpert(clearance=5.0), {}, targets=paper.TARGETS, episodes=1)
    for key, row in res["targets"].items():
        assert row["success_rate"] == 1.0, key
        assert row["optimality_ratio"] <= 1.01, (key, row)
        # the optimum to the goal disk is the point-robot optimum minus the goal radius
        assert row["optimal_path_length"] == pytest.approx(paper.OPTIMAL_LENGTH[key] - 5.0, abs=0.02)


def test_discrete_expert_reaches_targets():
    res = evaluate(EnvBoundExpert(clearance=5.0), {"action": "discrete"}, targets=paper.TARGETS[:3], episodes=1)
    for row in res["targets"].values():
        assert row["success_rate"] == 1.0
        assert 1.0 <= row["optimality_ratio"] <= 1.0824  # 8 headings: at most 1/cos(22.5 deg) longer


def test_dynamic_expert_small():
    res = evaluate(EnvBoundExpert(clearance=5.0), {"dynamic": True}, targets=[(600, 600)], episodes=24, seed=3)
    assert res["targets"]["600,600"]["success_rate"] >= 0.95


def test_dart_noise_labels_clean_action():
    env = FieldEnv(num_envs=64, start="random", target="random")
    td = env.reset()
    ExpertPolicy.for_env(env, clearance=5.0, noise=0.3, seed=0)(td)
    clean, noisy = td["expert_action"], td["action"]
    assert torch.allclose(clean.norm(dim=-1), noisy.norm(dim=-1), atol=1e-5)  # a rotation of the clean step
    assert (clean - noisy).abs().max() > 0.01
    td2 = env.reset()
    ExpertPolicy.for_env(env, clearance=5.0, noise=0.0)(td2)
    assert torch.equal(td2["action"], td2["expert_action"])


def test_dataset_roundtrip_and_validation(tmp_path):
    kw = {"target": [500, 500]}
    data = collect_expert_data(kw, frames=640, num_envs=32, progress=False)
    assert data.batch_size == torch.Size([32, 20])
    path = save_dataset(data, tmp_path / "ds", dataset_meta(data, kw))
    back = load_dataset(path, obs_dim=37, action="continuous")
    assert torch.equal(back["observation"], data["observation"])
    with pytest.raises(ValueError, match="observations of size"):
        load_dataset(path, obs_dim=41)
    with pytest.raises(ValueError, match="actions"):
        load_dataset(path, action="discrete")
    # Monte-Carlo returns by hand on one robot's first steps: G_t = r_t + gamma * G_{t+1} inside an episode
    g = mc_returns(data, 0.9)
    r, d = data["next", "reward"][0, :, 0], data["next", "done"][0, :, 0]
    t = 3
    assert g[0, t] == pytest.approx(float(r[t] + 0.9 * g[0, t + 1] * (~d[t]).float()), abs=1e-4)


def test_rsac_eval_cli_expert(tmp_path):
    out = tmp_path / "run"
    p = run_cli("rsac-eval", out, "policy=expert", "env.target=[400,400]", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-3000:]
    data = json.loads((out / "eval.json").read_text())
    row = data["targets"]["400,400"]
    for key in (
        "episodes",
        "success_rate",
        "collision_rate",
        "mean_steps",
        "mean_path_length",
        "optimal_path_length",
        "optimality_ratio",
        "spl",
    ):
        assert key in row
    assert row["success_rate"] == 1.0 and row["optimality_ratio"] <= 1.01
    assert (out / "plots" / "path_400_400.png").is_file()


def test_rsac_eval_cli_bad_input(tmp_path):
    p = run_cli("rsac-eval", tmp_path / "r", "policy=expert", "env.target=[275,175]", cwd=tmp_path)
    assert p.returncode == 2
    assert "env.target" in p.stderr + p.stdout and "Traceback" not in p.stderr


def test_rsac_eval_cli_missing_checkpoint(tmp_path):
    p = run_cli("rsac-eval", tmp_path / "r", f"checkpoint={tmp_path / 'nope.pt'}", cwd=tmp_path)
    assert p.returncode == 2
    errors = [line for line in (p.stderr + p.stdout).splitlines() if "ERROR" in line]
    assert len(errors) == 1 and "does not exist" in errors[0] and "Traceback" not in p.stderr
    assert not (tmp_path / "r" / "eval.json").exists()


def test_rsac_expert_cli(tmp_path):
    out = tmp_path / "run"
    p = run_cli("rsac-expert", out, "expert.frames=512", "expert.num_envs=32", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-3000:]
    ds = load_dataset(out / "expert_dataset", obs_dim=37, action="continuous")
    assert ds.batch_size == torch.Size([32, 16])
    assert json.loads((out / "expert_dataset" / "dataset.json").read_text())["frames"] == 512


# ------------------------------------------------------------------ expert.kind (issue 15)
def _angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Signed angle ``[B]`` from ``a`` to ``b`` (both ``[B, 2]``)."""
    return torch.atan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], (a * b).sum(-1))


def _four_steps(env: FieldEnv, expert) -> tuple[torch.Tensor, torch.Tensor]:
    td = env.reset()
    acts, labels = [], []
    for _ in range(4):
        expert(td)
        acts.append(td["action"].clone())
        labels.append(td["expert_action"].clone())
        _, td = env.step_and_maybe_reset(td)
    return torch.stack(acts), torch.stack(labels)


def test_exact_kind_is_the_old_expert():
    # recorded with the expert before expert.kind existed (6 random pairs, env seed 7, DART 0.3, seed 3)
    kw = dict(num_envs=6, start="random", target="random", seed=7)
    env = FieldEnv(**kw)
    acts, _ = _four_steps(env, make_expert("exact", env, clearance=5.0, noise=0.3, seed=3))
    second = [[-0.01452, 0.99989], [-0.40568, 0.91401], [-0.3251, -0.94568], [-0.56773, 0.82321]]
    second += [[0.98102, -0.1939], [-0.99479, -0.10195]]
    assert torch.allclose(acts[1], torch.tensor(second), atol=1e-5)
    env = FieldEnv(**kw, action="discrete")
    acts, labels = _four_steps(env, make_expert("exact", env, clearance=5.0, noise=0.3, seed=3))
    assert acts.tolist() == [[0, 5, 5, 3, 0, 3], [0, 2, 4, 2, 7, 4], [2, 7, 4, 2, 3, 2], [2, 3, 6, 2, 0, 4]]
    assert labels.tolist() == [[2, 2, 6, 2, 0, 4]] * 4
    # the evaluator's default kind is the same expert: the same paper-map numbers as before expert.kind
    row = evaluate(EnvBoundExpert(clearance=5.0), {}, targets=[(500, 500)])["targets"]["500,500"]
    assert row["mean_path_length"] == pytest.approx(712.3815, abs=1e-3)


def test_noisy_kind_heading_error_matches_kind_noise():
    # an empty field: no planned step is changed for safety, so the label's heading error is exactly N(0, s)
    env = FieldEnv(num_envs=4000, layout=Layout(600.0, 600.0, ()), start="random", target="random", seed=1)
    td = env.reset()
    exact = make_expert("exact", env, clearance=5.0)(td.clone())["action"]
    p = td["position"]
    keep = ((p > 5) & (p < 595)).all(-1)  # a rotated step near a wall may be kept straight (field edge)
    for dart_noise in (0.0, 0.3):
        out = make_expert("noisy", env, clearance=5.0, noise=dart_noise, seed=2, kind_noise=0.4)(td.clone())
        err = _angle(exact, out["expert_action"])[keep]
        n = int(keep.sum())
        assert n > 3500
        assert float(err.std()) == pytest.approx(0.4, rel=0.05)  # sd of a sample sd: 0.4 / sqrt(2n) ~ 1.2 %
        assert abs(float(err.mean())) < 3 * 0.4 / n**0.5
        assert torch.allclose(out["expert_action"].norm(dim=-1), exact.norm(dim=-1), atol=1e-5)  # a rotation
        dart_err = _angle(out["expert_action"], out["action"])[keep]
        assert float(dart_err.std()) == pytest.approx(dart_noise, abs=0.02)  # DART on top of the noisy label
    # the same seed, the same noisy teacher
    a = make_expert("noisy", env, clearance=5.0, seed=5, kind_noise=0.4)(td.clone())["action"]
    b = make_expert("noisy", env, clearance=5.0, seed=5, kind_noise=0.4)(td.clone())["action"]
    assert torch.equal(a, b)


def test_headings_kind_snaps_to_8_directions():
    env = FieldEnv(num_envs=256, start="random", target="random", seed=4)
    td = env.reset()
    out = make_expert("headings", env, clearance=5.0, headings=8)(td.clone())
    exact = make_expert("exact", env, clearance=5.0)(td.clone())["action"]
    dirs = unit_headings(8)
    match = (out["action"].unsqueeze(1) == dirs.unsqueeze(0)).all(-1)  # [B, 8]: bit-exact heading vectors
    assert bool((match.sum(-1) == 1).all())
    # robots far from obstacles take the heading nearest the planner's direction: within 22.5 degrees
    err = _angle(exact, out["action"]).abs()
    assert float(err.quantile(0.9)) <= math.pi / 8 + 1e-6
    # a full step along a heading is the discrete 8-heading expert's path (the same rule, other action format)
    snapped = evaluate(EnvBoundExpert("headings", clearance=5.0), {}, targets=[(500, 500)])["targets"]["500,500"]
    discrete = evaluate(EnvBoundExpert(clearance=5.0), {"action": "discrete"}, targets=[(500, 500)])
    assert snapped["mean_path_length"] == pytest.approx(discrete["targets"]["500,500"]["mean_path_length"], abs=1e-3)
    with pytest.raises(ValueError, match="expert.kind=headings"):
        make_expert("headings", FieldEnv(action="discrete"))


def test_bug_expert_goes_around_a_wall():
    # wall x 90..110, y 40..160; start (50, 100), target (150, 100); follow margin 5 (box x 85..115, y 35..165)
    wall = Layout(200.0, 200.0, ((90.0, 40.0, 20.0, 120.0),))
    res = evaluate(
        EnvBoundExpert("bug", clearance=5.0),
        {"layout": wall, "start": [50, 100]},
        targets=[(150, 100)],
        keep_rollouts=True,
    )
    row, ro = res["targets"]["150,100"], res["rollouts"]["150,100"]
    assert row["success_rate"] == 1.0 and row["collision_rate"] == 0.0 and row["out_of_field_rate"] == 0.0
    # by hand: 35 east to the margin, turn left: 65 north along x=85, 30 east along y=165, 15 south along x=115
    # to (115, 150), the first edge point closer than the hit point (65), then straight to the goal disk
    assert row["mean_path_length"] == pytest.approx(35 + 65 + 30 + 15 + math.hypot(35, 50) - 5, abs=0.01)
    assert row["optimal_path_length"] == pytest.approx(2 * math.hypot(40, 60) + 20 - 5, abs=0.01)
    assert row["optimality_ratio"] > 1.2  # longer than the exact optimum
    pos = ro["positions"][0, : int(ro["steps"][0]) + 1]
    assert float(pos[:, 1].max()) == pytest.approx(165.0)  # over the top: it turned left (obstacle on its right)
    gap = torch.maximum(torch.tensor([90.0, 40.0]) - pos, pos - torch.tensor([110.0, 160.0])).amax(-1)
    assert float(gap.min()) >= 5.0 - 1e-4  # it kept the follow margin (L-inf distance to the wall)


def test_bug_expert_batched_equals_one_robot_at_a_time():
    env = FieldEnv(num_envs=6, start="random", target="random", seed=11)
    batch = rollout(env, BugExpert.for_env(env, clearance=5.0))
    assert bool(batch["success"].all())
    for i in range(6):
        start, tgt = batch["start"][i].tolist(), batch["target"][i].tolist()
        one_env = FieldEnv(num_envs=1, start=start, target=tgt)
        one = rollout(one_env, BugExpert.for_env(one_env, clearance=5.0))
        assert int(one["steps"][0]) == int(batch["steps"][i])
        assert float(one["path_length"][0]) == pytest.approx(float(batch["path_length"][i]), abs=1e-3)


def test_bug_demonstrations_and_eval_cli(tmp_path):
    kw = {"target": [500, 500]}
    data = collect_expert_data(kw, frames=32 * 8, num_envs=32, noise=0.0, progress=False, kind="bug")
    env = FieldEnv(num_envs=32, start="random", seed=0, **kw)
    bug = BugExpert.for_env(env, clearance=5.0)
    td = env.reset()
    assert torch.equal(bug(td)["expert_action"], data["expert_action"][:, 0])  # the labels are the bug expert's
    assert torch.equal(data["action"], data["expert_action"])  # no DART noise: executed = label
    out = tmp_path / "run"
    p = run_cli("rsac-eval", out, "policy=expert", "expert.kind=bug", "env.target=[400,400]", "eval.plots=false")
    assert p.returncode == 0, p.stderr[-3000:]
    ev = json.loads((out / "eval.json").read_text())
    assert ev["policy"] == "expert:bug"
    assert ev["targets"]["400,400"]["optimality_ratio"] == pytest.approx(
        1.1272, abs=1e-3
    )  # benchmarks/expert_quality.py


def test_expert_kind_schema():
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("config", overrides=["+experiment=expert_quality", "expert.kind=bug"])
        validate(cfg)
        assert (cfg.experiment, cfg.arm, list(cfg.env.target)) == ("expert_quality", "expert=bug", [500, 500])
        assert compose("config").expert.kind == "exact"  # the default: today's expert
        with pytest.raises(ConfigError, match=r"expert\.kind"):
            validate(compose("config", overrides=["expert.kind=zigzag"]))
        with pytest.raises(ConfigError, match=r"expert\.kind_noise"):
            validate(compose("config", overrides=["expert.kind_noise=-0.1"]))
    with pytest.raises(ValueError, match="expert.kind"):
        EnvBoundExpert("zigzag")
    assert set(EXPERT_KINDS) == {"exact", "noisy", "headings", "bug"}
