"""rsac_rl.threads: the intra-op thread rule of the envs and the deploy runtime (one decision per process, the
user's settings kept, overridable), on torch and on onnxruntime sessions. Timings are benchmarks' business
(``benchmarks/first_contact.py``: the busy-core cliff); here only which count is chosen and said."""

from __future__ import annotations

import json
import logging
import os
import subprocess
import sys

import pytest
import torch

from rsac_rl import threads


@pytest.fixture
def fresh(monkeypatch):
    """A process as it starts: no decision yet, none of the thread variables set, torch at its default;
    torch's count and the decision are restored afterwards."""
    saved = torch.get_num_threads()
    for var in ("RSAC_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        monkeypatch.delenv(var, raising=False)
    torch.set_num_threads(threads.physical_cores())
    threads._reset_for_tests()
    yield
    torch.set_num_threads(saved)
    threads._reset_for_tests()


def test_default_is_one_thread_said_once(fresh, caplog):
    if threads.physical_cores() == 1:
        pytest.skip("one core: torch's default is already one thread")
    with caplog.at_level(logging.INFO, logger="rsac_rl.threads"):
        assert threads.configure_torch_threads() == 1
        torch.set_num_threads(3)  # the user's later choice wins: nothing here runs again
        assert threads.configure_torch_threads() == 3
    lines = [r for r in caplog.records if r.name == "rsac_rl.threads"]
    assert len(lines) == 1 and "RSAC_THREADS" in lines[0].getMessage() and lines[0].levelno == logging.INFO


@pytest.mark.parametrize("var", ["OMP_NUM_THREADS", "MKL_NUM_THREADS"])
def test_a_thread_variable_of_the_users_is_kept(fresh, monkeypatch, var):
    monkeypatch.setenv(var, "2")
    assert threads.configure_torch_threads() == threads.physical_cores()


def test_a_torch_setting_of_the_users_is_kept(fresh):
    torch.set_num_threads(threads.physical_cores() + 1)
    assert threads.configure_torch_threads() == threads.physical_cores() + 1


def test_rsac_threads_chooses_or_keeps(fresh, monkeypatch):
    monkeypatch.setenv("RSAC_THREADS", "3")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")  # RSAC_THREADS wins over the generic variables
    assert threads.configure_torch_threads() == 3
    threads._reset_for_tests()
    torch.set_num_threads(threads.physical_cores())
    monkeypatch.setenv("RSAC_THREADS", "keep")
    assert threads.configure_torch_threads() == threads.physical_cores()
    threads._reset_for_tests()
    monkeypatch.setenv("RSAC_THREADS", "many")
    with pytest.raises(ValueError, match="RSAC_THREADS"):
        threads.configure_torch_threads()


def test_an_explicit_count_always_applies(fresh):
    from rsac_rl.envs import FieldEnv

    FieldEnv(num_envs=2)  # the rule, once
    assert torch.get_num_threads() == 1 or threads.physical_cores() == 1
    FieldEnv(num_envs=2, threads=2)  # an argument is applied even after the decision
    assert torch.get_num_threads() == 2
    threads.set_threads(3)  # as the CLIs' ``threads`` key would: the decision, later envs keep it
    FieldEnv(num_envs=2)
    assert torch.get_num_threads() == 3
    with pytest.raises(ValueError, match="threads"):
        threads.configure_torch_threads(0)


def test_onnxruntime_threads_follow_the_same_rule(fresh, monkeypatch):
    assert threads.onnxruntime_threads() == 1
    assert threads.onnxruntime_threads(4) == 4
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    assert threads.onnxruntime_threads() == 2
    monkeypatch.setenv("RSAC_THREADS", "keep")
    assert threads.onnxruntime_threads() is None  # onnxruntime's own default


def test_onnx_policy_sessions_get_the_count(fresh, monkeypatch):
    ort = pytest.importorskip("onnxruntime")
    from rsac_rl.deploy.runtime import OnnxPolicy

    seen = []

    class Session:  # records the options; the metadata of an rsac-export file
        def __init__(self, path, sess_options=None, providers=None):
            seen.append(sess_options)

        def get_modelmeta(self):
            return type("Meta", (), {"custom_metadata_map": {"rsac_rl": json.dumps({"action": "continuous"})}})

    monkeypatch.setattr(ort, "InferenceSession", Session)
    assert OnnxPolicy("x.onnx").threads == 1 and seen[-1].intra_op_num_threads == 1
    assert OnnxPolicy("x.onnx", threads=2).threads == 2 and seen[-1].intra_op_num_threads == 2


def test_a_fresh_process_gets_one_thread_from_the_gym_env():
    """No test fixture in between: torch's real default, gymnasium.make, the one log line."""
    code = (
        "import logging, torch, gymnasium, rsac_rl\n"
        "from rsac_rl.threads import physical_cores\n"
        "logging.basicConfig(level=logging.INFO, format='%(name)s %(message)s')\n"
        "before = torch.get_num_threads()\n"
        "gymnasium.make('rsac_rl/AgriField-v0'); gymnasium.make_vec('rsac_rl/AgriField-v0', num_envs=4)\n"
        "print(before, physical_cores(), torch.get_num_threads())\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "RSAC_THREADS")}
    run = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    before, cores, after = map(int, run.stdout.split())
    assert before == cores  # physical_cores() is torch's default here, so the rule sees no user setting
    assert after == 1
    said = [line for line in run.stderr.splitlines() if line.startswith("rsac_rl.threads")]
    assert len(said) == (1 if before > 1 else 0), run.stderr
