"""Expert policy, expert datasets and the evaluator (``rsac-eval``, ``rsac-expert``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from rsac_rl import paper
from rsac_rl.data.expert_dataset import (
    collect_expert_data,
    dataset_meta,
    load_dataset,
    mc_returns,
    save_dataset,
)
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.planning.expert import EnvBoundExpert, ExpertPolicy

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
ENV = {**os.environ, "RL_WARNINGS": "0", "RL_LOGGING_LEVEL": "WARNING"}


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
    from rsac_rl.envs import FieldEnv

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
    cmd = [str(BIN / "rsac-eval"), "policy=expert", "env.target=[400,400]", f"hydra.run.dir={out}"]
    subprocess.run(cmd, check=True, env=ENV, cwd=tmp_path, capture_output=True)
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
    cmd = [str(BIN / "rsac-eval"), "policy=expert", "env.target=[275,175]", f"hydra.run.dir={tmp_path / 'r'}"]
    p = subprocess.run(cmd, env=ENV, cwd=tmp_path, capture_output=True, text=True)
    assert p.returncode == 2
    assert "env.target" in p.stderr + p.stdout and "Traceback" not in p.stderr


def test_rsac_eval_cli_missing_checkpoint(tmp_path):
    cmd = [str(BIN / "rsac-eval"), f"checkpoint={tmp_path / 'nope.pt'}", f"hydra.run.dir={tmp_path / 'r'}"]
    p = subprocess.run(cmd, env=ENV, cwd=tmp_path, capture_output=True, text=True)
    assert p.returncode == 2
    errors = [line for line in (p.stderr + p.stdout).splitlines() if "ERROR" in line]
    assert len(errors) == 1 and "does not exist" in errors[0] and "Traceback" not in p.stderr
    assert not (tmp_path / "r" / "eval.json").exists()


def test_rsac_expert_cli(tmp_path):
    out = tmp_path / "run"
    cmd = [str(BIN / "rsac-expert"), "expert.frames=512", "expert.num_envs=32", f"hydra.run.dir={out}"]
    subprocess.run(cmd, check=True, env=ENV, cwd=tmp_path, capture_output=True)
    ds = load_dataset(out / "expert_dataset", obs_dim=37, action="continuous")
    assert ds.batch_size == torch.Size([32, 16])
    assert json.loads((out / "expert_dataset" / "dataset.json").read_text())["frames"] == 512
