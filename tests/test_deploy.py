"""Exported policies for robots: ONNX / torch.export files give the TorchRL actor's actions (within 1e-5 on
1,000 observations) and run with numpy + onnxruntime only; the numpy observation equals FieldEnv's."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from smoke import ENV, export_onnx
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from rsac_rl.deploy.runtime import displacement, observation
from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.checkpoint import atomic_save
from rsac_rl.models.policy import build_policy, policy_meta

pytest.importorskip("onnxruntime")
DEMO = Path(__file__).resolve().parent / "data" / "demo_run" / "checkpoints" / "best.pt"
MODEL = {"residual": True, "hidden": 32, "depth": 2}


def _checkpoint(tmp_path: Path, algo: str, action: str) -> Path:
    """An (untrained, seeded) checkpoint of ``algo`` in the format rsac-train writes (``rsac_bearing``: the
    continuous R-SAC actor with ``model.target_bearing``)."""
    torch.manual_seed(1)
    model = {**MODEL, "bearing_at": 2} if algo == "rsac_bearing" else MODEL
    algo = "rsac" if algo == "rsac_bearing" else algo
    meta = policy_meta(37, action, 8, model, algo=algo, dueling=algo == "d3qn")
    path = tmp_path / f"{algo}_{action}.pt"
    atomic_save({"policy_meta": meta, "actor": build_policy(meta).state_dict(), "cfg": {"env": {}}}, path)
    return path


def _torchrl_actions(checkpoint: Path, obs: np.ndarray) -> np.ndarray:
    from rsac_rl.evaluation.checkpoint import load_policy

    actor, _ = load_policy(checkpoint)
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        return actor(TensorDict({"observation": torch.from_numpy(obs)}, [len(obs)]))["action"].numpy()


CASES = [
    ("demo", None),
    ("rsac", "discrete"),
    ("dqn", "discrete"),
    ("d3qn", "discrete"),
    ("rsac_bearing", "continuous"),
]


@pytest.mark.parametrize(("algo", "action"), CASES)
def test_exported_onnx_equals_the_torchrl_actor_without_torchrl(tmp_path, algo, action):
    ckpt = DEMO if algo == "demo" else _checkpoint(tmp_path, algo, action)
    out = tmp_path / "policy.onnx"
    export_onnx(ckpt, out)
    obs = (np.random.default_rng(0).random((1000, 37), dtype=np.float32) * 2 - 1).astype(np.float32)
    np.save(tmp_path / "obs.npy", obs)
    code = (
        "import sys, numpy as np\n"
        "from rsac_rl.deploy.runtime import OnnxPolicy\n"
        f"policy = OnnxPolicy({str(out)!r})\n"
        f"np.save({str(tmp_path / 'act.npy')!r}, policy(np.load({str(tmp_path / 'obs.npy')!r})))\n"
        "assert not any(m.split('.')[0] in ('torch', 'torchrl', 'tensordict') for m in sys.modules), 'imported torch'\n"
        "print(policy.constants['step_length'])\n"
    )
    run = subprocess.run([sys.executable, "-c", code], env=ENV, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    got, want = np.load(tmp_path / "act.npy"), _torchrl_actions(ckpt, obs)
    assert got.shape == want.shape
    if want.dtype.kind == "i":  # headings: the same index
        assert np.array_equal(got, want)
    else:
        assert np.abs(got - want).max() <= 1e-5


def test_exported_program_equals_the_torchrl_actor(tmp_path):
    from rsac_rl.deploy.export import export_pt2

    out = export_pt2(DEMO, tmp_path / "policy.pt2")
    obs = np.random.default_rng(1).random((1000, 37), dtype=np.float32) * 2 - 1
    got = torch.export.load(str(out)).module()(torch.from_numpy(obs)).detach().numpy()
    assert np.abs(got - _torchrl_actions(DEMO, obs)).max() <= 1e-5
    assert json.loads(out.with_suffix(".pt2.json").read_text())["lidar_rays"] == 16


def test_numpy_observation_and_move_equal_field_env():
    env = FieldEnv(num_envs=6, dynamic=True, start="random", target="random", seed=4)
    td = env.reset()
    geom = dict(width=600.0, height=600.0, lidar_range=env.lidar_range, step_length=env.step_length)
    prev = td["observation"][:, 5:21].numpy() * env.lidar_range
    td["action"] = torch.rand(6, 2, generator=torch.Generator().manual_seed(0)) * 2.4 - 1.2
    nxt = env.step(td)["next"]
    lidar = nxt["observation"][:, 5:21].numpy() * env.lidar_range
    obs = observation(nxt["position"].numpy(), nxt["target"].numpy(), lidar, prev, **geom)
    np.testing.assert_allclose(obs, nxt["observation"].numpy(), atol=2e-6)
    moved = nxt["position"].numpy() - td["position"].numpy()
    hit = nxt["collision"].numpy()[:, 0] | nxt["out_of_field"].numpy()[:, 0] | nxt["success"].numpy()[:, 0]
    want = displacement(td["action"].numpy(), env.step_length)
    np.testing.assert_allclose(moved[~hit], want[~hit], atol=1e-4)
    assert np.allclose(np.linalg.norm(displacement([[1, 1]], 5.0), axis=-1), 5.0)  # clipped to one step
    assert np.allclose(displacement([2], 5.0, num_headings=8), [[0.0, 5.0]])  # heading 2 of 8: +y


@pytest.mark.parametrize(("algo", "action"), [("rsac", "continuous"), *CASES[1:]])
def test_greedy_net_acts_as_the_deterministic_actor_bit_for_bit(tmp_path, algo, action):
    """GreedyNet (the quick evaluation's policy, and the exported network) shares the live actor's weights
    and gives exactly its DETERMINISTIC actions; after a weight change too."""
    from rsac_rl.evaluation.checkpoint import load_policy
    from rsac_rl.models.policy import GreedyNet

    actor, meta = load_policy(_checkpoint(tmp_path, algo, action))
    greedy = GreedyNet(actor, meta)
    obs = torch.rand(1000, 37, generator=torch.Generator().manual_seed(0)) * 4 - 2
    out = actor.module[0].module[0] if algo == "rsac" and action == "continuous" else None
    if out is not None:  # saturated means (|loc| > 7: tanh rounds to 1, TorchRL clamps)
        out = out.out
        with torch.no_grad():
            out.weight[:2].mul_(200.0)
    if algo == "rsac" and action == "discrete":  # two logits one float step apart: their softmax ties
        last = actor.module[0].module.out
        with torch.no_grad():
            last.weight.zero_()
            last.bias.fill_(-3.0)
            last.bias[0], last.bias[1] = 0.01, torch.nextafter(torch.tensor(0.01), torch.tensor(1.0))
    for _ in range(2):
        with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
            want = actor(TensorDict({"observation": obs}, [1000]))["action"]
        got = greedy.act(TensorDict({"observation": obs}, [1000]))["action"]
        assert got.dtype == want.dtype and torch.equal(got, want)
        if out is not None:
            assert (want.abs() > 0.99999).any()  # the clamp was exercised
        if algo == "rsac" and action == "discrete" and _ == 0:  # the tie was exercised: logits' argmax is 1
            assert (want == 0).all() and (greedy.net(obs).argmax(-1) == 1).all()
        with torch.no_grad():  # training moves the actor's weights: GreedyNet follows (shared parameters)
            for p in actor.parameters():
                p.add_(0.1 * torch.randn_like(p))


def test_onnx_policy_on_a_polygon_field(tmp_path):
    """A policy for a real field (GeoJSON layout): the exported file records the field's size in metres, the
    numpy observation equals the polygon env's (same size, 37) and the ONNX actions the TorchRL actor's."""
    from rsac_rl.deploy.export import export_onnx
    from rsac_rl.deploy.runtime import OnnxPolicy

    layout = str(Path(__file__).resolve().parent.parent / "conf" / "fields" / "f2c_test_parcel.geojson")
    torch.manual_seed(1)
    meta = policy_meta(37, "continuous", 8, MODEL, algo="rsac")
    ckpt = tmp_path / "field.pt"
    atomic_save(
        {"policy_meta": meta, "actor": build_policy(meta).state_dict(), "cfg": {"env": {"layout": layout}}}, ckpt
    )
    policy = OnnxPolicy(export_onnx(ckpt, tmp_path / "policy.onnx"))
    env = FieldEnv(layout=layout, num_envs=8, start="random", target="random", seed=3)
    c = policy.constants
    assert (c["width"], c["height"], c["obs_dim"]) == (
        env.width,
        env.height,
        env.observation_spec["observation"].shape[-1],
    )
    geom = {k: c[k] for k in ("width", "height", "lidar_range", "step_length")}
    td, prev, R = env.reset(), None, c["lidar_rays"]
    for _ in range(5):
        obs = td["observation"].numpy()
        lidar = obs[:, 5 : 5 + R] * c["lidar_range"]
        mine = observation(td["position"].numpy(), td["target"].numpy(), lidar, prev, **geom)
        np.testing.assert_allclose(mine, obs, atol=2e-6)
        act = policy(obs)
        assert np.abs(act - _torchrl_actions(ckpt, obs)).max() <= 1e-5
        td["action"], prev = torch.from_numpy(act), lidar
        td = env.step(td)["next"]
