"""Exported policies of steering robots (``env.robot.kinematics=unicycle|ackermann``): the ONNX file gives
the TorchRL actor's actions (within 1e-5 on 1,000 observations) in a process without torch, the numpy
observation equals FieldEnv's for the same states (bitwise but for cos / sin and what follows from them,
within 1e-6) and the numpy command equals what the env executes (``kinematics.commands``), bit for bit."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from smoke import ENV, export_onnx, run_cli, tiny
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from rsac_rl.deploy.export import policy_constants, steering_constants
from rsac_rl.deploy.runtime import command, heading_change, observation
from rsac_rl.envs import FieldEnv
from rsac_rl.envs.kinematics import commands
from rsac_rl.evaluation.checkpoint import load_policy, read_checkpoint

pytest.importorskip("onnxruntime")

#: Steering robots with every limit on (reverse, acceleration, turn-rate / steering-rate limits).
ROBOTS = {
    "unicycle": {"kinematics": "unicycle", "v_min": -2.0, "accel": 1.5, "w_accel": 0.2},
    "ackermann": {"kinematics": "ackermann", "v_min": -1.0, "accel": 1.0, "steer_rate": 0.15, "max_steer": 0.5},
}
#: A tiny training with no expert (the steering expert is not needed for an export test).
TINY = tiny(collector__total_frames=128, algo__expert_pretrain="false", eval__episodes=1, eval__max_steps=20)
ENV_KW = {"num_envs": 64, "dynamic": True, "start": "random", "target": "random", "seed": 4}
# columns of [N, 9 + 2R] computed from cos / sin of the heading or a norm: within 1 ulp of torch's, not bitwise
TRIG_COLS = [2, 3, 4, 5, 6]


def _overrides(robot: dict) -> list[str]:
    return [f"env.robot.{k}={v}" for k, v in robot.items()]


@pytest.fixture(scope="module", params=list(ROBOTS))
def trained(request, tmp_path_factory) -> tuple[str, Path]:
    """``(kind, checkpoint)`` of a tiny ``rsac-train`` run of a steering robot."""
    kind = request.param
    run = tmp_path_factory.mktemp(kind) / "run"
    p = run_cli("rsac-train", run, *TINY, *_overrides(ROBOTS[kind]), cwd=run.parent)
    assert p.returncode == 0, p.stderr[-3000:]
    return kind, run / "checkpoints" / "best.pt"


def _env_states(robot: dict, steps: int = 30) -> dict[str, np.ndarray]:
    """Per step of a seeded steering env (random actions, dynamic obstacles): the readings a robot has
    (``position``, ``heading``, ``velocity``, ``target``, true ``lidar``, ``prev_lidar``), the env's
    ``observation``, the ``action`` taken then and the ``executed`` command, each stacked over the steps."""
    env = FieldEnv(**ENV_KW, robot=robot)
    td, g = env.reset(), torch.Generator().manual_seed(0)
    prev = env._lidar.clone()
    rows: dict[str, list] = {}
    for _ in range(steps):
        action = torch.rand(env.num_envs, 2, generator=g) * 2.4 - 1.2  # some outside [-1, 1]: clipped
        state = {"position": td["position"], "heading": td["heading"], "velocity": td["velocity"]}
        state |= {"target": td["target"], "lidar": env._lidar.clone(), "prev_lidar": prev}
        state |= {"observation": td["observation"], "action": action}
        prev = env._lidar.clone()
        td["action"] = action
        nxt = env.step(td)["next"]
        state["executed"] = commands(action, td["velocity"], env.robot.kin)[0]
        state["collided"] = nxt["collision"][:, 0]
        for k, v in state.items():
            rows.setdefault(k, []).append(v.numpy().copy())
        td = nxt
    return {k: np.concatenate(v) for k, v in rows.items()}


def _geom(env_or_constants: dict) -> dict[str, float]:
    return {k: env_or_constants[k] for k in ("width", "height", "lidar_range", "step_length")}


def _torchrl_actions(checkpoint: Path, obs: np.ndarray) -> np.ndarray:
    actor, _ = load_policy(checkpoint)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        return actor(TensorDict({"observation": torch.from_numpy(obs)}, [len(obs)]))["action"].numpy()


@pytest.mark.parametrize("kind", list(ROBOTS))
def test_numpy_observation_equals_field_env(kind):
    robot = ROBOTS[kind]
    kin = steering_constants({"robot": robot, "step_length": 5.0})
    s = _env_states(robot)
    geom = {"width": 600.0, "height": 600.0, "lidar_range": 100.0, "step_length": 5.0}
    mine = observation(
        s["position"], s["target"], s["lidar"], s["prev_lidar"],
        heading=s["heading"], velocity=s["velocity"], kinematics=kin, **geom,
    )  # fmt: skip
    want = s["observation"]
    assert mine.shape == want.shape == (len(want), 9 + 2 * 16) and mine.dtype == np.float32
    assert np.abs(mine - want).max() <= 1e-6
    exact = np.setdiff1d(np.arange(want.shape[1]), TRIG_COLS)
    assert np.array_equal(mine[:, exact], want[:, exact])  # position, speed, turn, lidar and its change
    assert (np.abs(want[:, 7]) > 0.1).mean() > 0.5 and (want[:, 7] < 0).any()  # moving, reversing too
    first = observation(  # one robot, unbatched, at an episode's start (no previous lidar, at rest)
        s["position"][0], s["target"][0], s["lidar"][0], None, heading=s["heading"][0, 0], kinematics=kin, **geom
    )
    assert first.shape == (1, 41) and np.abs(first - want[:1]).max() <= 1e-6  # step 0 is the reset


@pytest.mark.parametrize("kind", list(ROBOTS))
def test_numpy_command_equals_what_the_env_executes(kind):
    robot = ROBOTS[kind]
    kin = steering_constants({"robot": robot, "step_length": 5.0})
    s = _env_states(robot)
    got = command(s["action"], s["velocity"], kin)
    assert got.dtype == np.float32 and np.array_equal(got, s["executed"])
    env = FieldEnv(**ENV_KW, robot=robot)
    vel, turn = commands(torch.from_numpy(s["action"]), torch.from_numpy(s["velocity"]), env.robot.kin)
    np.testing.assert_allclose(heading_change(got, kin), turn.numpy(), rtol=1e-6, atol=1e-9)  # tan: 1 ulp
    nxt_vel = s["velocity"][ENV_KW["num_envs"] :]  # the env's velocity after each step: the command run
    stopped = (nxt_vel == 0).all(-1) & (got[: len(nxt_vel)] != 0).any(-1)  # a step the env cancelled at the wall
    ran = ~s["collided"][: len(nxt_vel)] & ~stopped
    assert np.array_equal(got[: len(nxt_vel)][ran], nxt_vel[ran])
    free = command(s["action"], None, {**kin, "accel": 0.0, "turn_rate": 0.0})
    assert (free != got).any(), "the limits were exercised"
    assert np.array_equal(command(s["action"][0], None, kin), command(s["action"][:1], np.zeros((1, 2)), kin))


def test_exported_steering_policy_equals_the_torchrl_actor_without_torch(trained, tmp_path):
    """rsac-export of a trained steering checkpoint; in a process without torch the file's actions equal the
    actor's on 1,000 observations, and OnnxPolicy.act's commands from the env's readings equal
    ``commands(actor(env observation), velocity)``."""
    kind, ckpt = trained
    out = tmp_path / "policy.onnx"
    export_onnx(ckpt, out)
    s = _env_states(ROBOTS[kind], steps=8)
    obs = (np.random.default_rng(0).random((1000, 41), dtype=np.float32) * 2 - 1).astype(np.float32)
    np.savez(tmp_path / "in.npz", obs=obs, **{k: s[k] for k in s if k != "observation"})
    code = f"""
import sys, json, numpy as np
from rsac_rl.deploy.runtime import OnnxPolicy
policy = OnnxPolicy({str(out)!r})
d = np.load({str(tmp_path / "in.npz")!r})
cmd = policy.act(d["position"], d["target"], d["lidar"], d["prev_lidar"], heading=d["heading"], velocity=d["velocity"])
one = policy.act(d["position"][0], d["target"][0], d["lidar"][0], d["prev_lidar"][0], heading=d["heading"][0, 0],
                 velocity=d["velocity"][0])
assert one.shape == (2,) and np.array_equal(one, cmd[0]), (one, cmd[0])  # one robot, unbatched
try:
    policy.act(d["position"], d["target"], d["lidar"])
    raise AssertionError("a steering policy acted without a heading")
except ValueError as e:
    assert "heading" in str(e)
np.savez({str(tmp_path / "out.npz")!r}, act=policy(d["obs"]), cmd=cmd)
assert not any(m.split('.')[0] in ('torch', 'torchrl', 'tensordict') for m in sys.modules), 'imported torch'
print(json.dumps(policy.constants))
"""
    run = subprocess.run([sys.executable, "-c", code], env=ENV, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    got = np.load(tmp_path / "out.npz")
    assert np.abs(got["act"] - _torchrl_actions(ckpt, obs)).max() <= 1e-5
    constants = json.loads(run.stdout.strip().splitlines()[-1])
    assert constants == policy_constants(read_checkpoint(ckpt)) and constants["kinematics"]["kind"] == kind
    env = FieldEnv(**ENV_KW, robot=ROBOTS[kind])
    actions = torch.from_numpy(_torchrl_actions(ckpt, s["observation"]))
    want = commands(actions, torch.from_numpy(s["velocity"]), env.robot.kin)[0].numpy()
    assert np.abs(got["cmd"] - want).max() <= 1e-5


def test_steering_constants_and_pt2(trained, tmp_path):
    """The pt2 export carries the same constants; they hold the env's kinematics exactly."""
    from rsac_rl.deploy.export import export_pt2

    kind, ckpt = trained
    out = export_pt2(ckpt, tmp_path / "policy.pt2")
    c = json.loads(out.with_suffix(".pt2.json").read_text())
    kin = FieldEnv(**ENV_KW, robot=ROBOTS[kind]).robot.kin
    assert c["kinematics"] == {k: getattr(kin, k) for k in c["kinematics"]} and c["obs_dim"] == 41
    obs = np.random.default_rng(1).random((1000, 41), dtype=np.float32) * 2 - 1
    program = torch.export.load(str(out)).module()
    assert np.abs(program(torch.from_numpy(obs)).detach().numpy() - _torchrl_actions(ckpt, obs)).max() <= 1e-5


def test_holonomic_constants_have_no_kinematics():
    """A holonomic checkpoint's file is as before steering robots (no ``kinematics`` key); a steering
    checkpoint whose observation is holonomic-sized is refused."""
    from rsac_rl.models.policy import policy_meta

    meta = policy_meta(37, "continuous", 8, {"residual": True, "hidden": 8, "depth": 1}, algo="rsac")
    for env in ({}, {"robot": {"kinematics": "holonomic"}}):
        assert "kinematics" not in policy_constants({"policy_meta": meta, "cfg": {"env": env}})
    with pytest.raises(ValueError, match="9 \\+ 2 \\* lidar_rays"):
        policy_constants({"policy_meta": meta, "cfg": {"env": {"robot": {"kinematics": "unicycle"}}}})
