"""The training graph end to end: CLI smoke run, outputs, and a small learnability run."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from smoke import run_cli, score_checkpoint, tiny

from rsac_rl.configs import env_kwargs
from rsac_rl.evaluation.checkpoint import load_policy
from rsac_rl.evaluation.evaluate import evaluate

TINY = tiny(checkpoint_interval=2)


def run_train(tmp_path: Path, *overrides: str) -> subprocess.CompletedProcess:
    return run_cli("rsac-train", tmp_path, *TINY, *overrides, cwd=tmp_path.parent)


def test_cli_smoke_writes_all_outputs(tmp_path):
    run = tmp_path / "run"
    p = run_train(run, "eval.pretrained=true")
    assert p.returncode == 0, p.stderr[-3000:]
    ev = json.loads((run / "eval.json").read_text())
    row = ev["targets"]["500,500"]
    assert row["episodes"] == 1
    outcomes = ("success_rate", "collision_rate", "timeout_rate")  # out_of_field does not end an episode
    assert sum(row[k] for k in outcomes) == pytest_approx(1.0, 1e-6)  # one outcome per episode
    assert (row["mean_path_length"] is None) == (row["success_rate"] == 0.0)
    assert row["optimal_path_length"] == pytest_approx(707.92)
    assert ev["env_frames"] == 256 and ev["train_wall_s"] > 0
    for f in ("checkpoints/last.pt", "checkpoints/best.pt", "plots/path_500_500.png", ".hydra/config.yaml"):
        assert (run / f).is_file(), f
    scalars = run / "logs" / "train" / "scalars"
    for name in ("train/td_error", "train/loss_qvalue", "train/loss_actor", "train/alpha", "eval/success"):
        lines = (scalars / f"{name}.csv").read_text().strip().splitlines()
        assert len(lines) >= 1, name
    ckpt = torch.load(run / "checkpoints" / "last.pt", weights_only=False)
    assert ckpt["frames"] == 256 and ckpt["policy_meta"]["model"]["hidden"] == 32
    # the saved policy is scored by the evaluator alone, on another env config
    overrides = ("env.target=[300,500]", "eval.episodes=4", "env.dynamic=true")
    ev = score_checkpoint(run / "checkpoints" / "last.pt", tmp_path / "eval", *overrides)
    row = ev["targets"]["300,500"]
    assert row["episodes"] == 4 and row["optimal_path_length"] > 0
    # eval.pretrained: the policy before RL, scored like the final one (same env, targets and seed)
    before = json.loads((run / "eval_pretrained.json").read_text())
    cfg = OmegaConf.load(run / ".hydra" / "config.yaml")
    policy, _ = load_policy(run / "checkpoints" / "pretrained.pt")
    again = evaluate(policy, env_kwargs(cfg.env), targets=None, episodes=1, seed=cfg.seed + 7)
    assert before["env_frames"] == 0 and before["targets"] == again["targets"]


def test_tensorboard_backend(tmp_path):
    run = tmp_path / "tb"
    p = run_train(run, "logger.backend=tensorboard", "collector.total_frames=128")
    assert p.returncode == 0, p.stderr[-3000:]
    assert list((run / "logs").rglob("events.out.tfevents.*"))


def pytest_approx(x: float, tol: float = 0.02):
    import pytest

    return pytest.approx(x, abs=tol)


def test_cli_rejects_bad_config_before_work(tmp_path):
    for bad, key in (
        ("algo.n_step=0", "algo.n_step"),
        ("algo.gamma=1.5", "algo.gamma"),
        ("env.action=fly", "env.action"),
    ):
        p = run_train(tmp_path / "bad", bad)
        assert p.returncode == 2, (bad, p.stderr[-2000:])
        assert key in p.stderr + p.stdout
        assert "Traceback" not in p.stderr
        assert not (tmp_path / "bad" / "eval.json").exists()


def test_plain_sac_and_discrete_run(tmp_path):
    p = run_train(tmp_path / "sac", "algo=sac")
    assert p.returncode == 0, p.stderr[-3000:]
    p = run_train(tmp_path / "dsac", "env.action=discrete")
    assert p.returncode == 0, p.stderr[-3000:]
    assert json.loads((tmp_path / "dsac" / "eval.json").read_text())["algo"] == "rsac"


@pytest.mark.slow  # ~65 s: make test-slow
def test_learnability_plain_sac_reaches_target_on_simple_field(tmp_path):
    """Pure RL (no expert, no n-step, no PER): SAC learns to go around one obstacle in < 1 min here."""
    layout = Path(__file__).parent / "data" / "simple_field.yaml"
    overrides = [
        "algo=sac",
        f"env.layout={layout}",
        "env.target=[150,150]",
        "env.max_steps=200",
        "model.hidden=64",
        "collector.num_envs=8",
        "collector.frames_per_batch=128",
        "collector.total_frames=6000",
        "collector.init_random_frames=512",
        "algo.utd_ratio=0.5",
        "algo.alpha_init=0.2",
        "algo.lr=1e-3",
    ]
    p = run_cli("rsac-train", tmp_path / "learn", *overrides)
    assert p.returncode == 0, p.stderr[-3000:]
    row = json.loads((tmp_path / "learn" / "eval.json").read_text())["targets"]["150,150"]
    assert row["success_rate"] == 1.0, row
    assert row["optimality_ratio"] <= 1.3, row  # a random policy essentially never arrives in 200 steps
