"""Crash-safe resume (SIGKILL mid-run, re-run the same command) and determinism (same seed, same numbers)."""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import pytest
from smoke import BIN, ENV, run_cli, tiny

from rsac_rl.training.state import truncate_csv_logs

TINY = tiny(collector__total_frames=640, checkpoint_interval=1)


def _csv_steps(run: Path, name: str) -> list[int]:
    text = (run / "logs" / "train" / "scalars" / f"{name}.csv").read_text()
    return [int(float(line.split(",")[0])) for line in text.splitlines()]


def _numbers(run: Path) -> tuple[dict, dict]:
    """A run's eval.json without its wall times and its curves without the ``time/*`` ones."""
    ev = json.loads((run / "eval.json").read_text())
    ev.pop("train_wall_s"), ev.pop("eval_wall_s")
    curves = json.loads((run / "curves.json").read_text())
    return ev, {k: v for k, v in curves.items() if not k.startswith("time/")}


def test_sigkill_then_resume_continues_counters(tmp_path):
    run = tmp_path / "run"
    cmd = [str(BIN / "rsac-train"), *TINY, f"hydra.run.dir={run}"]
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    eval_csv = run / "logs" / "train" / "scalars" / "eval" / "success.csv"
    deadline = time.time() + 240
    while time.time() < deadline:  # wait for two RL checkpoints (frame 0 is the pre-trained policy)
        if eval_csv.is_file() and len(eval_csv.read_text().splitlines()) >= 3:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not (run / "eval.json").exists(), "the run finished before it could be killed"
    killed_at = [int(float(x.split(",")[0])) for x in eval_csv.read_text().splitlines()][-1]
    assert 0 < killed_at < 640
    # the same command again, in this process (a second process start costs ~8 s; what the kill left on disk
    # is all the resume reads)
    p = run_cli("rsac-train", run, *TINY)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "resumed from" in p.stderr + p.stdout
    ev = json.loads((run / "eval.json").read_text())
    assert ev["env_frames"] == 640
    # curves continue from the checkpoint: strictly increasing steps, no gap, no duplicate
    for name in ("train/loss", "eval/success"):
        steps = _csv_steps(run, name)
        assert steps == sorted(set(steps)), (name, steps)
    assert _csv_steps(run, "train/loss") == list(range(64, 641, 64))
    # the replay buffer came back too: the resumed run sampled from the start (no warm-up gap)
    curves = json.loads((run / "curves.json").read_text())
    assert [s for s, _ in curves["train/loss"]] == list(range(64, 641, 64))
    # and it continued the robots' episodes where they were: the numbers of the run never killed, bit for bit
    whole = tmp_path / "whole"  # in this process too: a process and main() give the same numbers
    p = run_cli("rsac-train", whole, *TINY)  # (test_same_seed_same_numbers)
    assert p.returncode == 0, p.stderr[-3000:]
    assert _numbers(run) == _numbers(whole)


class _Crash(Exception):
    pass


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        # random starts and targets, the expert labelling online states; a small DAgger and evaluation
        [
            "+experiment=generalist",
            "expert.dagger_steps=10",
            "algo.pretrain_batch_size=32",
            "algo.buffer_size=4096",
            "eval.random_episodes=16",
            "eval.targets=[[500,500],random]",
        ],  # fmt: skip
        ["env=dynamic", "algo.shield=true"],
        ["algo=dqn", "env.action=discrete", "algo.hard_update_interval=5"],  # 24 updates by the crash: 4 since a copy
    ],
    ids=["static", "generalist", "dynamic_shield", "dqn"],
)
def test_a_crash_mid_episode_resumes_bit_for_bit(tmp_path, monkeypatch, overrides):
    """A run that dies after its 4th collector batch (robots mid-episode, n-step windows open) and is resumed
    ends with the numbers of the same run never interrupted: eval.json and every curve. The env's robots and
    obstacles, its episode pool and generator, the collector's carrier, the n-step transform's held-back steps
    and the online expert's generator come back from state.pt (rsac_rl/training/rollout_state.py)."""
    from hydra import compose, initialize_config_dir

    from rsac_rl.configs import conf_dir
    from rsac_rl.training.trainer import Trainer

    budget = tiny(collector__total_frames=384, checkpoint_interval=1, eval__max_steps=100)  # 6 batches, dies after 4
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("config", overrides=[*budget, "logger.backend=''", "eval.plots=false", *overrides])
    Trainer(cfg, tmp_path / "whole").run()
    iteration = Trainer._learner_iteration

    def dies_after_4(self, data):
        iteration(self, data)
        if self.state.iteration == 4:
            raise _Crash

    monkeypatch.setattr(Trainer, "_learner_iteration", dies_after_4)
    with pytest.raises(_Crash):
        Trainer(cfg, tmp_path / "resumed").run()
    monkeypatch.setattr(Trainer, "_learner_iteration", iteration)
    Trainer(cfg, tmp_path / "resumed").run()
    assert _numbers(tmp_path / "resumed") == _numbers(tmp_path / "whole")


def test_same_seed_same_numbers(tmp_path):
    """A ``rsac-train`` process and the same command run in this process (its ``main()``, after whatever
    this test process ran before) give the same eval.json and curves."""
    overrides = [*TINY, "collector.total_frames=256"]
    cmd = [str(BIN / "rsac-train"), *overrides, f"hydra.run.dir={tmp_path / 'a'}"]
    p = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    p = run_cli("rsac-train", tmp_path / "b", *overrides)
    assert p.returncode == 0, p.stderr[-3000:]
    assert _numbers(tmp_path / "a") == _numbers(tmp_path / "b")


def test_truncate_csv_logs(tmp_path):
    f = tmp_path / "scalars" / "train" / "x.csv"
    f.parent.mkdir(parents=True)
    f.write_text("0,1.0\n64,2.0\n128,3.0\n192,4.0\n")
    assert truncate_csv_logs(tmp_path, 128) == 1
    assert f.read_text() == "0,1.0\n64,2.0\n128,3.0\n"


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("algo.lr=-1", "algo.lr"),
        ("algo.batch_size=0", "algo.batch_size"),
        ("algo.per_alpha=2", "algo.per_alpha"),
        ("algo.alpha=0.5", "algo.per_alpha"),  # a renamed key names its new name
        ("algo.n_stp=3", "algo.n_step"),  # a misspelt key names the nearest key
        ("algo.n_step=abc", "algo.n_step"),  # a mistyped value
        ("env.num_headings=0", "env.num_headings"),
        ("logger.backend=paper", "logger.backend"),
        ("env.layout=/nonexistent.yaml", "env.layout"),
        ("env.start=[700,0]", "env.start"),
        ("expert.dataset=/nonexistent_ds", "expert.dataset"),
    ],
)
def test_bad_values_rejected_with_exit_2(tmp_path, override, key):
    run = tmp_path / "bad"
    p = run_cli("rsac-train", run, override)
    assert p.returncode == 2, (override, p.stderr[-2000:])
    assert key in p.stderr + p.stdout and "Traceback" not in p.stderr
    assert not (run / "eval.json").exists() and not (run / "checkpoints").exists()


def test_overrides_before_hydra_flags_still_parse(tmp_path):
    """``rsac-train KEY=VALUE --cfg job``: the job-name override the CLI adds must not split the overrides."""
    p = subprocess.run(
        [str(BIN / "rsac-train"), "algo=sac", "seed=3", "--cfg", "job"], env=ENV, capture_output=True, text=True
    )
    assert p.returncode == 0, p.stderr[-2000:]
    assert "seed: 3" in p.stdout and "name: sac" in p.stdout
