"""The steering robots' expert (:mod:`rsac_rl.planning.steering_expert`): pure pursuit of the holonomic path.

Measured (seed 0, benchmarks/results/steering_expert_a88214e.json, paper map): the unicycle (random start
heading) reaches all seven paper targets from (0, 0) with no collision (path within 0.2 % of the holonomic
optimum static, 1.3 % moving) and 200/200 random pairs; the ackermann car facing the target, with reverse at
half speed (``+experiment=ackermann``), all seven static and moving (within 0.4 % / 10 %), 96-100 % of the random
pairs; without reverse five of seven (the other two need a reverse turn); no collision anywhere.
"""

from __future__ import annotations

import math

import pytest
import torch

from rsac_rl import paper
from rsac_rl.envs import FieldEnv
from rsac_rl.envs.kinematics import stop_action
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.planning.expert import EnvBoundExpert, make_expert
from rsac_rl.planning.steering_expert import SteeringExpert


def _rows(robot: dict, targets, episodes: int = 1, dynamic: bool = False) -> dict:
    res = evaluate(EnvBoundExpert("exact"), {"robot": robot, "dynamic": dynamic}, targets=targets, episodes=episodes)
    return res["targets"]


def test_unicycle_reaches_all_paper_targets_without_collision():
    rows = _rows({"kinematics": "unicycle"}, paper.TARGETS)
    assert all(r["success_rate"] == 1.0 and r["collision_rate"] == 0.0 for r in rows.values()), rows
    assert all(r["optimality_ratio"] < 1.01 for r in rows.values()), rows


@pytest.mark.slow  # an AOT compile / seven car episodes: ~25-50 s; make test-slow
def test_ackermann_reaches_the_paper_targets_without_collision():
    """With reverse (``+experiment=ackermann``'s car) all seven; without, the two that need a reverse turn
    ((600, 100), (600, 300)) are not reached. Starting in the (0, 0) corner facing the target: a car facing out
    of the corner cannot move at all (every arc leaves the field; the env cancels such steps)."""
    car = {"kinematics": "ackermann", "start_heading": "target", "min_turn_radius": 20.0}
    rows = _rows({**car, "v_min": -2.5}, paper.TARGETS)
    assert all(r["success_rate"] == 1.0 and r["collision_rate"] == 0.0 for r in rows.values()), rows
    assert all(r["optimality_ratio"] < 1.01 for r in rows.values()), rows  # measured: <= 1.004
    rows = _rows(car, paper.TARGETS)
    assert sum(r["success_rate"] == 1.0 for r in rows.values()) >= 5, rows  # measured: 5
    assert all(r["collision_rate"] == 0.0 for r in rows.values()), rows


@pytest.mark.parametrize(
    ("robot", "min_success"),
    [({"kinematics": "unicycle"}, 0.9), ({"kinematics": "ackermann", "v_min": -2.5, "start_heading": "target"}, 0.9)],
)
def test_moving_obstacles_success_and_no_collisions(robot, min_success):
    rows = _rows(robot, [(200, 400)], episodes=8, dynamic=True)  # measured: 1.0, 0 collisions
    for r in rows.values():
        assert r["success_rate"] >= min_success, rows
        assert r["collision_rate"] <= 0.1, rows


def test_make_expert_routes_steering_envs_and_rejects_other_kinds():
    env = FieldEnv(robot={"kinematics": "unicycle"}, num_envs=2)
    assert isinstance(make_expert("exact", env), SteeringExpert)
    assert isinstance(make_expert("noisy", env, kind_noise=0.3), SteeringExpert)
    for kind in ("headings", "bug"):
        with pytest.raises(ValueError, match="steering"):
            make_expert(kind, env)
    assert not isinstance(make_expert("exact", FieldEnv(num_envs=2)), SteeringExpert)


def test_labels_clean_actions_noisy_and_in_range():
    env = FieldEnv(robot={"kinematics": "ackermann"}, num_envs=16, target="random", start="random", seed=3)
    td = env.reset()
    make_expert("exact", env, noise=0.3, seed=1)(td)
    a, label = td["action"], td["expert_action"]
    assert a.shape == label.shape == (16, 2) and td["expert_cost_to_go"].shape == (16,)
    assert (a.abs() <= 1).all() and (label.abs() <= 1).all()
    assert not torch.equal(a, label)  # DART noise on the executed turn command only
    torch.testing.assert_close(a[:, 0], label[:, 0])
    clean = make_expert("exact", env)(td.clone())
    torch.testing.assert_close(clean["action"], clean["expert_action"])


def test_unicycle_turns_in_place_then_drives_straight():
    env = FieldEnv(robot={"kinematics": "unicycle", "start_heading": math.pi}, start=(300, 20), target=(400, 20))
    expert = make_expert("exact", env)
    td = expert(env.reset())
    assert td["action"][0, 0].item() == pytest.approx(stop_action(env.robot.kin)[0])  # v = 0: turn in place
    assert td["action"][0, 1].abs().item() == pytest.approx(1.0)  # at the turn-rate limit
    td["heading"] = torch.zeros(1, 1)  # facing the target: a full step straight on
    td = expert(td)
    torch.testing.assert_close(td["action"], torch.tensor([[1.0, 0.0]]))


def test_dagger_labels_read_the_pose():
    from omegaconf import OmegaConf

    from rsac_rl.training.online_labels import OnlineExpertLabels

    env = FieldEnv(robot={"kinematics": "unicycle"}, num_envs=4, target="random", start="random", seed=0)
    data = env.rollout(3, auto_reset=True, break_when_any_done=False)  # random actions: [4, 3]
    cfg = OmegaConf.create({"kind": "exact", "clearance": 0.0, "kind_noise": 0.0, "headings": 8})
    labelled = OnlineExpertLabels(cfg, env, seed=0)(data.clone())
    direct = make_expert("exact", env)(data.reshape(-1).clone()).get("expert_action").reshape(4, 3, 2)
    torch.testing.assert_close(labelled["expert_action"], direct)


def test_config_check_rejects_kinds_without_steering_version():
    from rsac_rl.compose import compose_config
    from rsac_rl.config_checks import validate
    from rsac_rl.configs import ConfigError

    validate(compose_config(["env.robot.kinematics=ackermann", "expert.kind=noisy"]))
    with pytest.raises(ConfigError, match="steering"):
        validate(compose_config(["env.robot.kinematics=unicycle", "expert.kind=headings"]))
