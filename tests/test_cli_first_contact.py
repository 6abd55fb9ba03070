"""A newcomer's first contact with the console scripts: ``--help`` everywhere (``rsac-train``'s with each key's
YAML comment), one error style (``[rsac_rl] ERROR: ...``, exit 2), answers before torch loads, no schema
entry offered or accepted as a choice, no run dir left by a failed command, and a run dir whose ``state.pt``
belongs to another config refused with one line and nothing changed."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from fixtures.budgets import tiny_overrides
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from smoke import ENV, run_cli

from rsac_rl.cli.common import check_command_line
from rsac_rl.cli.errors import PREFIX
from rsac_rl.cli.plan import main as plan_main
from rsac_rl.cli.train import check_resume
from rsac_rl.configs import ConfigError, conf_dir
from rsac_rl.training.state import RESUME_FREE_KEYS, resume_mismatch

SCRIPTS = ("rsac-train", "rsac-eval", "rsac-plan", "rsac-expert", "rsac-report", "rsac-export")
#: Runs a console script's ``main()`` as its process would and reports, at exit, whether torch was loaded.
_PROBE = """
import atexit, sys
from importlib.metadata import entry_points
atexit.register(lambda: sys.__stderr__.write("\\nTORCH_LOADED=%s\\n" % ("torch" in sys.modules)))
(ep,) = entry_points(group="console_scripts", name=sys.argv[1])
sys.argv = sys.argv[1:]
sys.exit(ep.load()())
"""


def _probe(script: str, *args: str, cwd: Path) -> tuple[int, str, str, bool]:
    """``(exit status, stdout, stderr without the probe's line, whether torch was imported)``."""
    p = subprocess.run(
        [sys.executable, "-c", _PROBE, script, *args], cwd=cwd, env=ENV, capture_output=True, text=True, timeout=120
    )
    err, _, flag = p.stderr.rpartition("TORCH_LOADED=")
    return p.returncode, p.stdout, err.strip(), flag.strip() == "True"


def _one_error_line(text: str) -> str:
    lines = [ln for ln in text.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith(PREFIX), text[-2000:]
    assert "Traceback" not in text and "Config search path" not in text
    return lines[0]


def _files(root: Path) -> dict[str, str]:
    """sha256 of every file below ``root`` (its whole content, by relative path)."""
    return {
        str(f.relative_to(root)): hashlib.sha256(f.read_bytes()).hexdigest() for f in root.rglob("*") if f.is_file()
    }


@pytest.mark.parametrize("script", SCRIPTS)
def test_help_of_every_cli(script, tmp_path):
    code, out, err, torch_loaded = _probe(script, "--help", cwd=tmp_path)
    assert code == 0, err[-2000:]
    assert "usage:" in out and script in out
    assert not torch_loaded  # answers before torch loads
    assert not any(tmp_path.iterdir())  # --help makes no run dir


@pytest.mark.parametrize(
    ("script", "args", "says"),
    [
        ("rsac-plan", ("--target", "500", "500", "--layout", "/nonexistent.yaml"), "does not exist"),
        ("rsac-plan", ("--target", "500"), "--target"),
        ("rsac-plan", (), "--target"),
        ("rsac-eval", ("checkpoint=/nonexistent.pt",), "does not exist"),
        ("rsac-export", ("checkpoint=/nonexistent.pt",), "does not exist"),
        ("rsac-export", ("--format", "onnx"), "unknown argument"),
        ("rsac-report", ("/nonexistent",), "no such directory"),
        ("rsac-train", ("algo=sacc",), "no such option"),
        ("rsac-train", ("algo.lr=-1",), "algo.lr"),
    ],
)
def test_bad_arguments_one_line_exit_2_before_torch(tmp_path, script, args, says):
    code, out, err, torch_loaded = _probe(script, *args, cwd=tmp_path)
    assert code == 2 and out == ""
    assert says in _one_error_line(err)
    assert not torch_loaded
    assert not any(tmp_path.iterdir())  # no run dir (outputs/DATE/TIME) left behind


def test_train_help_shows_each_keys_yaml_comment_and_no_schema(tmp_path):
    p = run_cli("rsac-train", tmp_path / "h", "--help")
    assert p.returncode == 0, p.stderr[-2000:]
    # comments of conf/config.yaml, conf/env/static.yaml and conf/algo/rsac.yaml, beside their keys
    for key, comment in (
        ("seed: 0", "seeds torch, the env generators and the collector"),
        ("goal_radius: 5.0", "the target counts as reached within this distance"),
        ("n_step: 5", "multi-step TD (1 = single-step)"),
    ):
        (line,) = [ln for ln in p.stdout.splitlines() if ln.strip().startswith(key)]
        assert line.endswith("# " + comment), line
    assert "that finished with the same config and code is returned as it is" in p.stdout  # a 2-line comment
    assert "base_" not in p.stdout and "schema" not in p.stdout
    assert "--multirun" in p.stdout  # Hydra's flags
    dqn = run_cli("rsac-train", tmp_path / "h", "algo=dqn", "--help")  # the comments of the chosen options
    assert dqn.returncode == 0 and "double DQN target" in dqn.stdout and "algo (now: dqn)" in dqn.stdout
    assert not (tmp_path / "h").exists()


@pytest.mark.parametrize("override", ["algo=base_sac", "algo=base_dqn", "env=base_env", "model=base_model"])
def test_schema_entries_are_no_choice(override):
    line = check_command_line([override])
    assert line is not None and "no such option" in line
    group = override.split("=")[0]
    assert all(name in line for name in {"algo": ("rsac", "sac", "dqn", "d3qn"), "env": ("static",)}.get(group, ()))
    assert check_command_line(["-m", "algo=sac,base_sac"]) is not None  # every value of a sweep
    assert check_command_line(["algo=sac", "env=dynamic", "model=mlp"]) is None


def test_schema_rejected_with_exit_2(tmp_path):
    p = run_cli("rsac-train", tmp_path / "r", "algo=base_sac")
    assert p.returncode == 2
    assert "d3qn, dqn, rsac, sac" in _one_error_line(p.stderr)


def test_typed_schemas_still_validate_the_yaml_keys():
    assert "unknown config key 'algo.n_stp'" in check_command_line(["algo.n_stp=3"])
    assert "algo.double" in check_command_line(["algo.double=true"])  # a DQN key is no SAC key
    assert check_command_line(["algo=dqn", "algo.double=true"]) is None
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("config", overrides=["algo=dqn"])
    assert OmegaConf.get_type(cfg.algo).__name__ == "DQNConfig" and OmegaConf.get_type(cfg.env).__name__ == "EnvConfig"


def test_one_error_style_for_hydras_errors(tmp_path):
    for args in (("algo=sacc",), ("hydra/launcher=nope",), ("+experiment=nope",), ("~seed",), ("+foo=1",)):
        p = run_cli("rsac-train", tmp_path / "r", *args, cwd=tmp_path)
        assert p.returncode == 2, (args, p.stderr[-2000:])
        _one_error_line(p.stderr)
    assert not any(tmp_path.iterdir())


def test_a_failed_command_leaves_no_run_dir(tmp_path):
    # a new run dir (and its new parents) goes, whether the config or an input (the env) is bad
    for bad in ("algo.gamma=1.5", "env.start=[60,60]"):
        p = run_cli("rsac-train", tmp_path / "new" / "run", bad, cwd=tmp_path)
        assert p.returncode == 2 and not (tmp_path / "new").exists(), p.stderr[-2000:]
    # a run dir that was there keeps every byte (Hydra's .hydra/ and the log included)
    old = tmp_path / "old"
    (old / ".hydra").mkdir(parents=True)
    (old / ".hydra" / "config.yaml").write_text("seed: 7\n")
    (old / "train.log").write_text("an earlier run\n")
    (old / "checkpoints").mkdir()
    (old / "checkpoints" / "last.pt").write_bytes(b"weights")
    before = _files(old)
    p = run_cli("rsac-train", old, "algo.gamma=1.5", cwd=tmp_path)
    assert p.returncode == 2 and _files(old) == before
    # a multirun: a new sweep dir goes; in an old one, only the failed job's own dir is put back
    p = run_in_sweep(tmp_path / "sweep", "algo.gamma=1.5,0.9")
    assert p.returncode == 2 and not (tmp_path / "sweep").exists()
    (tmp_path / "old_sweep" / "0").mkdir(parents=True)
    (tmp_path / "old_sweep" / "1" / "checkpoints").mkdir(parents=True)
    (tmp_path / "old_sweep" / "1" / "checkpoints" / "state.pt").write_bytes(b"state")
    p = run_in_sweep(tmp_path / "old_sweep", "algo.gamma=1.5,0.9")
    assert p.returncode == 2 and not any((tmp_path / "old_sweep" / "0").iterdir())
    assert (tmp_path / "old_sweep" / "1" / "checkpoints" / "state.pt").read_bytes() == b"state"


def run_in_sweep(sweep: Path, *overrides: str):
    from fixtures.inprocess import run_in_process

    return run_in_process("rsac-train", ["-m", *overrides, f"hydra.sweep.dir={sweep}"], cwd=sweep.parent)


# ------------------------------------------------------------------------------------------- resume mismatch
TINY = tiny_overrides(eval__max_steps=100)


def _resolved(*overrides: str) -> dict:
    """The resolved config as a Trainer saves it in ``state.pt`` (``cfg``)."""
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return OmegaConf.to_container(compose("config", overrides=[*TINY, *overrides]), resolve=True)


def _run_dir_with_state(run: Path, *overrides: str) -> Path:
    """A run dir as a crashed ``rsac-train`` leaves it: ``.hydra/``, its log, ``checkpoints/state.pt``."""
    (run / ".hydra").mkdir(parents=True)
    (run / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(_resolved(*overrides)))
    (run / "train.log").write_text("[rsac_rl] INFO: pre-training\n")
    (run / "checkpoints").mkdir()
    torch.save({"cfg": _resolved(*overrides), "frames": 64, "iteration": 1}, run / "checkpoints" / "state.pt")
    return run


@pytest.mark.parametrize(
    ("override", "key", "saved", "now"),
    [
        ("model.hidden=64", "model.hidden", "32", "64"),
        ("collector.total_frames=512", "collector.total_frames", "256", "512"),
    ],
)
def test_resume_mismatch_one_line_exit_2_nothing_changed(tmp_path, override, key, saved, now):
    run = _run_dir_with_state(tmp_path / "run")
    before = _files(run)
    p = run_cli("rsac-train", run, *TINY, override, cwd=tmp_path)
    assert p.returncode == 2, p.stderr[-2000:]
    line = _one_error_line(p.stderr)
    assert f"{key} (saved {saved}, now {now})" in line and "resume=false" in line and "hydra.run.dir" in line
    assert _files(run) == before  # state.pt, .hydra/ and the log as they were


def test_which_keys_may_differ_on_resume(tmp_path):
    saved = _resolved()
    free = ("eval.episodes=5", "threads=2", "logger.backend=tensorboard", "checkpoint_interval=3", "resume=true")
    assert resume_mismatch(saved, {**_resolved(*free), "experiment": "nstep", "arm": "n_step=5"}) == []
    differ = resume_mismatch(saved, _resolved("seed=3", "algo.n_step=1"))
    assert differ == [("algo.n_step", 5, 1), ("seed", 0, 3)]
    assert resume_mismatch({"a": 1}, {"a": 1, "b": {"c": 2}}) == []  # a key older code did not have
    assert {"resume", "eval", "logger", "threads"} <= set(RESUME_FREE_KEYS)
    run = _run_dir_with_state(tmp_path / "run")
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        same, other = (compose("config", overrides=[*TINY, *o]) for o in ((), ("model.hidden=64",)))
        off = compose("config", overrides=[*TINY, "model.hidden=64", "resume=false"])
    check_resume(same, run)  # the same config resumes (or, finished, is returned as it is)
    check_resume(off, run)  # resume=false starts over
    with pytest.raises(ConfigError, match="model.hidden"):
        check_resume(other, run)
    (run / "reused.json").write_text("{}")  # a copy of another run starts over (rsac_rl/training/reuse.py)
    check_resume(other, run)


def test_rsac_plan_names_both_optima(capsys):
    assert plan_main(["--target", "500", "500"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["length"] == pytest.approx(712.92, abs=0.01) == out["length_to_point"]
    assert out["length_to_goal_disk"] == pytest.approx(707.92, abs=0.01) and out["goal_disk_radius"] == 5.0
    assert out["optimal"] == "to the target point: 712.92, to the goal disk (goal_radius 5): 707.92"
