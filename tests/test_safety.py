"""The safety shield: a move into a (grown) obstacle is replaced by the closest safe one, staying put when
nothing is safe; with the shield a random policy never collides among moving obstacles."""

from __future__ import annotations

import json

import torch
from smoke import run_cli
from tensordict import TensorDict

from rsac_rl.envs import FieldEnv, Layout
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.evaluation.policies import UniformRandomPolicy
from rsac_rl.safety import SafetyShield

BOX = Layout(width=200.0, height=200.0, obstacles=((100.0, 50.0, 20.0, 100.0),))


class _Fixed(torch.nn.Module):
    """A policy that always proposes ``action``."""

    in_keys, out_keys = ["observation"], ["action"]

    def __init__(self, action: list[float]) -> None:
        super().__init__()
        self.action = torch.tensor(action)

    def forward(self, td):
        td.set("action", self.action.expand(td.batch_size[0], -1).clone())
        return td


def _td(env: FieldEnv, pos: list[list[float]]) -> TensorDict:
    td = env.reset()
    td.set("position", torch.tensor(pos))
    return td


def test_unsafe_move_replaced_by_the_closest_safe_one():
    env = FieldEnv(num_envs=2, layout=BOX, start=[20, 100], target=[180, 100])
    shield = SafetyShield(_Fixed([1.0, 0.0]), headings=32, fractions=(1.0,))
    shield.bind_env(env)
    # robot 0 is 3 units left of the box's face (x = 100): a full step right would enter it; robot 1 is far
    out = shield(_td(env, [[97.0, 100.0], [20.0, 100.0]]))
    assert out["shield_intervention"].reshape(-1).tolist() == [True, False]
    assert torch.equal(out["action"][1], torch.tensor([1.0, 0.0]))  # a safe proposal is left alone
    move = out["action"][0] * env.step_length
    assert move.norm() > 0 and move[0] < 3.0 + 1e-6  # does not reach x = 100
    # the nearest safe fan direction: the smallest turn away from +x that keeps x < 100
    assert abs(move.norm() - 5.0) < 1e-4 and move[0] > 2.0


def test_nothing_safe_means_staying_put():
    env = FieldEnv(num_envs=1, layout=BOX, start=[20, 100], target=[180, 100], dynamic=True, obstacle_speed=10.0)
    shield = SafetyShield(_Fixed([1.0, 0.0]))
    shield.bind_env(env)
    # with obstacles moving 10 per step, every move from 1 unit left of the (static here) face is unsafe
    out = shield(_td(env, [[99.0, 100.0]]))
    assert bool(out["shield_intervention"]) and torch.equal(out["action"], torch.zeros(1, 2))


def test_random_policy_never_collides_with_the_shield():
    kw = dict(layout="paper", dynamic=True, start="random", target="random", max_steps=150)
    plain = evaluate(UniformRandomPolicy(seed=0), kw, targets=["random"], episodes=128, seed=3)["targets"]["random"]
    shielded = evaluate(SafetyShield(UniformRandomPolicy(seed=0)), kw, targets=["random"], episodes=128, seed=3)
    row = shielded["targets"]["random"]
    assert plain["collision_rate"] > 0.1  # random moves among moving obstacles collide often
    assert row["collision_rate"] == 0.0 and row["shield_interventions"] > 0
    assert row["shield_decisions"] >= row["shield_interventions"]


def test_rsac_eval_with_the_shield_writes_its_counts(tmp_path):
    over = ("policy=random", "eval.shield=true", "env.dynamic=true", "env.max_steps=100", "eval.episodes=16")
    p = run_cli("rsac-eval", tmp_path / "ev", *over, "eval.plots=false")
    assert p.returncode == 0, p.stderr[-2000:]
    ev = json.loads((tmp_path / "ev" / "eval.json").read_text())
    row = ev["targets"]["500,500"]
    assert ev["shield"] is True and ev["policy"] == "random"
    assert row["collision_rate"] == 0.0 and row["shield_decisions"] > 0
