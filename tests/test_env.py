"""FieldEnv: hand-computed rewards and geometry, batching, resets, seeding, specs, input validation."""

from __future__ import annotations

import math

import gymnasium
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from torchrl.envs.utils import check_env_specs

import rsac_rl  # noqa: F401  (registers the gymnasium id)
from rsac_rl.envs import FieldEnv, Layout, RandomLayoutSpec, layout_from_yaml, random_layout
from rsac_rl.envs.geometry import points_in_boxes

EMPTY = Layout(600.0, 600.0, (), name="empty")
ONE_BOX = Layout(600.0, 600.0, ((150.0, 90.0, 20.0, 20.0),), name="one-box")


def step(env: FieldEnv, td, action):
    td["action"] = torch.as_tensor(action)
    out = env.step(td)
    return out["next"].exclude("reward", "done", "terminated", "truncated"), out["next"]


def test_reward_and_path_length_by_hand():
    env = FieldEnv(layout=EMPTY, start=[0, 0], target=[500, 500], lidar_rays=0)
    rc = env.reward_cfg
    td = env.reset()
    # +x full step: distance sqrt(500^2+500^2) -> sqrt(495^2+500^2), closer
    td, nxt = step(env, td, [[1.0, 0.0]])
    d0, d1 = math.hypot(500, 500), math.hypot(495, 500)
    assert nxt["reward"].item() == pytest.approx(rc.progress * (d0 - d1) / 5 + rc.closer + rc.step, abs=1e-5)
    assert nxt["path_length"].item() == pytest.approx(5.0)
    # a half step back (-x, action 0.5): 2.5 units, farther
    td, nxt = step(env, td, [[-0.5, 0.0]])
    d2 = math.hypot(497.5, 500)
    assert nxt["reward"].item() == pytest.approx(rc.progress * (d1 - d2) / 5 + rc.farther + rc.step, abs=1e-5)
    assert nxt["path_length"].item() == pytest.approx(7.5)
    # an action longer than one step is clipped to step_length along its direction
    td, nxt = step(env, td, [[1.0, 1.0]])
    assert nxt["position"][0].tolist() == pytest.approx([2.5 + 5 / math.sqrt(2), 5 / math.sqrt(2)], abs=1e-5)
    assert nxt["path_length"].item() == pytest.approx(12.5)
    assert nxt["steps"].item() == 3


def test_corner_cut_collides():
    # both ends lie outside obstacle (50, 50, 100, 30), whose corner is (50, 80); the segment cuts it
    env = FieldEnv(start=[49, 78], target=[500, 500])
    td = env.reset()
    td, nxt = step(env, td, [[1.0 / math.sqrt(2), 1.0 / math.sqrt(2)]])
    assert nxt["collision"].item() and nxt["terminated"].item() and nxt["done"].item()
    assert nxt["reward"].item() == env.reward_cfg.collision
    assert nxt["position"][0].tolist() == [49.0, 78.0]  # left where the step started
    # the same step along the edge x = 50 (touching is allowed) does not collide
    env = FieldEnv(start=[50, 10], target=[500, 500])
    td, nxt = step(env, env.reset(), [[0.0, 1.0]])
    assert not nxt["collision"].item()


def test_discrete_headings_and_goal():
    env = FieldEnv(layout=EMPTY, action="discrete", num_headings=8, start=[0, 0], target=[0, 12], goal_radius=5)
    td = env.reset()
    td, nxt = step(env, td, [2])  # heading 2 of 8 = +y
    assert nxt["position"][0].tolist() == pytest.approx([0.0, 5.0])
    assert not nxt["done"].item()
    td, nxt = step(env, td, [2])  # reaches the goal disk at y = 7 on the way to y = 10
    assert nxt["success"].item() and nxt["terminated"].item()
    assert nxt["position"][0].tolist() == pytest.approx([0.0, 7.0], abs=1e-5)
    assert nxt["path_length"].item() == pytest.approx(7.0, abs=1e-5)
    assert nxt["reward"].item() == pytest.approx(2 / 5 + env.reward_cfg.goal + env.reward_cfg.closer, abs=1e-5)


def test_leaving_the_field_holds_robot_at_boundary():
    env = FieldEnv(layout=EMPTY, start=[2, 100], target=[500, 500])
    td, nxt = step(env, env.reset(), [[-1.0, 0.0]])
    assert nxt["position"][0].tolist() == pytest.approx([0.0, 100.0])
    assert nxt["out_of_field"].item() and not nxt["done"].item()
    d0, d1 = math.hypot(498, 400), math.hypot(500, 400)
    rc = env.reward_cfg
    expected = rc.progress * (d0 - d1) / 5 + rc.farther + rc.out_of_field
    assert nxt["reward"].item() == pytest.approx(expected, abs=1e-5)


def test_lidar_hand_made():
    env = FieldEnv(layout=ONE_BOX, start=[30, 100], target=[500, 500], lidar_rays=4, lidar_range=100)
    td = env.reset()
    lidar = td["observation"][0, 5:9] * 100
    # rays +x, +y, -x, -y: box face at x=150 (120 away), nothing within 100 up, wall at 30, wall at 100
    assert lidar.tolist() == pytest.approx([100.0, 100.0, 30.0, 100.0], abs=1e-4)
    env = FieldEnv(layout=ONE_BOX, start=[100, 100], target=[500, 500], lidar_rays=8, lidar_range=100)
    lidar = env.reset()["observation"][0, 5:13] * 100
    assert lidar[0].item() == pytest.approx(50.0, abs=1e-4)  # +x hits the face x = 150
    assert lidar[5].item() == pytest.approx(100.0)  # -x-y: the corner (0, 0) is 141 away, capped at 100
    assert lidar[4].item() == pytest.approx(100.0)  # -x: wall at 100
    assert lidar[6].item() == pytest.approx(100.0)  # -y: wall at 100
    # the change of the readings is in the observation after a step: moving +x by 5 shortens ray 0 by 5
    td, nxt = step(env, env.reset(), [[1.0, 0.0]])
    assert nxt["observation"][0, 5].item() * 100 == pytest.approx(45.0, abs=1e-4)
    assert nxt["observation"][0, 13].item() == pytest.approx(-5 / 10, abs=1e-5)


def test_batched_equals_per_robot_loop():
    """N robots stepped together equal N one-robot envs started at the same points with the same actions."""
    g = torch.Generator().manual_seed(3)
    N, T = 6, 60
    batched = FieldEnv(num_envs=N, start="random", target="random", seed=5)
    td = batched.reset()
    starts, targets = td["position"].clone(), td["target"].clone()
    actions = torch.rand(T, N, 2, generator=g) * 2 - 1
    traj = []
    for t in range(T):
        td["action"] = actions[t]
        out = batched.step(td)
        traj.append(out["next"].clone())
        td = out["next"].exclude("reward", "done", "terminated", "truncated")
    for i in range(N):
        env = FieldEnv(num_envs=1, start=starts[i].tolist(), target=targets[i].tolist())
        tdi = env.reset()
        for t in range(T):
            if t and traj[t - 1]["done"][i].item():
                break
            tdi["action"] = actions[t, i : i + 1]
            nxt = env.step(tdi)["next"]
            for k in ("position", "reward", "path_length", "observation", "done", "collision"):
                assert torch.allclose(nxt[k][0].float(), traj[t][k][i].float(), atol=1e-4), (i, t, k)
            tdi = nxt.exclude("reward", "done", "terminated", "truncated")


def test_partial_reset_changes_only_masked_robots():
    env = FieldEnv(num_envs=4, start="random", target="random", dynamic=True, seed=1)
    td = env.reset()
    for _ in range(5):
        td["action"] = env.action_spec.rand()
        td = env.step(td)["next"].exclude("reward")
    before = td.clone()
    td["_reset"] = torch.tensor([[False], [True], [False], [True]])
    after = env.reset(td)
    for k in ("position", "target", "obstacles", "path_length"):
        assert torch.equal(after[k][[0, 2]], before[k][[0, 2]]), k
        assert not torch.equal(after[k][[1, 3]], before[k][[1, 3]]), k
    assert (after["path_length"][[1, 3]] == 0).all()
    assert torch.equal(env._pos[[0, 2]], before["position"][[0, 2]])


def test_seeding_is_reproducible_and_leaves_global_rng():
    def run(seed):
        env = FieldEnv(num_envs=8, start="random", target="random", dynamic=True, seed=seed)
        env.set_seed(seed)
        g = torch.Generator().manual_seed(0)
        td = env.reset()
        for _ in range(20):
            td["action"] = torch.rand(8, 2, generator=g) * 2 - 1
            _, td = env.step_and_maybe_reset(td)
        return td["position"], td["obstacles"]

    torch.manual_seed(123)
    state = torch.get_rng_state()
    a, b = run(7), run(7)
    assert torch.equal(torch.get_rng_state(), state)
    assert torch.equal(a[0], b[0]) and torch.equal(a[1], b[1])
    c = run(8)
    assert not torch.equal(a[0], c[0])


@pytest.mark.parametrize("dynamic", [False, True])
@pytest.mark.parametrize("action", ["continuous", "discrete"])
def test_check_env_specs(dynamic, action):
    check_env_specs(FieldEnv(num_envs=3, dynamic=dynamic, action=action))
    check_env_specs(FieldEnv(num_envs=3, dynamic=dynamic, action=action, layout="random", target="random"))


def test_dynamic_obstacles_move_and_stay_in_field():
    env = FieldEnv(num_envs=16, dynamic=True, obstacle_speed=3.0, start="random", target="random")
    td = env.reset()
    moved = []
    for _ in range(30):
        td["action"] = env.action_spec.rand()
        out, td = env.step_and_maybe_reset(td)
        before, ob = out["obstacles"], out["next", "obstacles"]
        moved.append((ob[..., :2] - before[..., :2]).norm(dim=-1))
        assert (ob[..., :2] >= 0).all() and (ob[..., 0] + ob[..., 2] <= 600 + 1e-3).all()
        assert (ob[..., 1] + ob[..., 3] <= 600 + 1e-3).all()
        assert torch.equal(ob[..., 2:], before[..., 2:])
    moved = torch.cat([m.flatten() for m in moved])
    assert (moved <= 3.0 + 1e-4).all()
    assert (moved > 2.9).float().mean() > 0.5  # most moves are full moves (some clipped or cancelled)


def _bad(**kw):
    with pytest.raises(ValueError) as e:
        FieldEnv(**kw)
    return str(e.value)


def test_bad_input_names_the_argument(tmp_path):
    assert "num_envs" in _bad(num_envs=0)
    assert "env.action" in _bad(action="teleport")
    assert "env.target" in _bad(target=[275, 175])  # inside obstacle (250, 150, 50, 50)
    assert "env.start" in _bad(start=[100, 60])
    assert "env.target" in _bad(target=[700, 10])
    assert "step_length" in _bad(step_length=0)
    bad = tmp_path / "bad.yaml"
    bad.write_text("width: 100\nheight: 100\nobstacles: [[10, 10, -5, 5]]\n")
    assert "positive width" in _bad(layout=str(bad))
    assert "does not exist" in _bad(layout=str(tmp_path / "missing.yaml"))
    env = FieldEnv()
    td = env.reset()
    td["action"] = torch.tensor([[float("nan"), 0.0]])
    with pytest.raises(ValueError, match="action"):
        env.step(td)


def test_yaml_and_random_layouts(tmp_path):
    p = tmp_path / "field.yaml"
    p.write_text("width: 300\nheight: 200\nobstacles:\n  - [10, 20, 30, 40]\n  - [100, 100, 50, 20]\n")
    lay = layout_from_yaml(p)
    assert lay.width == 300 and lay.obstacles[1] == (100.0, 100.0, 50.0, 20.0)
    env = FieldEnv(layout=str(p), start=[0, 0], target=[290, 190])
    assert env.reset()["obstacles"].shape == (1, 2, 4)
    spec = RandomLayoutSpec(num_obstacles=5)
    assert random_layout(11, spec) == random_layout(11, spec)
    assert random_layout(11, spec) != random_layout(12, spec)


def test_gymnasium_env_passes_checker():
    for action in ("continuous", "discrete"):
        env = gymnasium.make("rsac_rl/AgriField-v0", action=action, target=[500, 500])
        check_env(env.unwrapped, skip_render_check=True)
        obs, info = env.reset(seed=0)
        assert obs.shape == (37,) and info["position"].tolist() == [0.0, 0.0]
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert {"position", "path_length", "success", "collision"} <= set(info)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 10_000),
    dynamic=st.booleans(),
    speed=st.floats(0.5, 8.0),
    radius=st.sampled_from([0.0, 3.0]),
    action=st.sampled_from(["continuous", "discrete"]),
)
def test_property_no_robot_inside_obstacle_or_outside_field(seed, dynamic, speed, radius, action):
    N = 32
    env = FieldEnv(
        num_envs=N,
        action=action,
        layout="random",
        start="random",
        target="random",
        dynamic=dynamic,
        obstacle_speed=speed,
        robot_radius=radius,
        seed=seed,
        max_steps=25,
    )
    g = torch.Generator().manual_seed(seed)
    td = env.reset()
    path = torch.zeros(N)
    for _ in range(60):
        # biased random walks push robots into walls and obstacles often
        if action == "continuous":
            td["action"] = (torch.rand(N, 2, generator=g) * 2 - 1) * 1.5
        else:
            td["action"] = torch.randint(0, 8, (N,), generator=g)
        prev = td["position"].clone()
        out, td = env.step_and_maybe_reset(td)
        nxt = out["next"]
        pos, boxes = nxt["position"], nxt["obstacles"]
        shrunk = torch.cat([boxes[..., :2] + 1e-3, boxes[..., 2:] - 2e-3], -1)  # float32 round-off
        inflated = torch.cat([shrunk[..., :2] - radius, shrunk[..., 2:] + 2 * radius], -1)
        assert not points_in_boxes(pos, inflated).any()
        assert (pos >= 0).all() and (pos <= 600).all()
        path = path + (pos - prev).norm(dim=-1)
        assert torch.allclose(nxt["path_length"].squeeze(-1), path, atol=1e-2)
        assert torch.isfinite(nxt["reward"]).all()
        assert torch.equal(nxt["done"], nxt["terminated"] | nxt["truncated"])
        path = torch.where(nxt["done"].squeeze(-1), torch.zeros_like(path), path)


@pytest.mark.slow  # an AOTInductor build from a cold cache (~35 s): make test-slow
def test_compiled_step_equals_the_eager_step():
    """FieldEnv(compile=True) (the whole pure step compiled by AOTInductor, COMPILE_OPTIONS) steps like the
    eager env: same flags and resets, states within float32 round-off, over moving obstacles and partial resets."""
    kw = dict(num_envs=64, dynamic=True, start="random", target="random", lidar_rays=16, max_steps=40, seed=3)
    envs = [FieldEnv(**kw), FieldEnv(**kw, compile=True)]
    tds = [env.reset() for env in envs]
    g = torch.Generator().manual_seed(0)
    for _ in range(60):  # max_steps 40: every robot resets at least once
        action = torch.rand(64, 2, generator=g) * 2 - 1
        outs = []
        for i, env in enumerate(envs):
            tds[i]["action"] = action.clone()
            out, tds[i] = env.step_and_maybe_reset(tds[i])
            outs.append(out["next"])
        a, b = outs
        for key in ("done", "terminated", "truncated", "success", "collision", "steps"):
            assert torch.equal(a[key], b[key]), key
        for key in ("observation", "reward", "position", "obstacles", "path_length"):
            torch.testing.assert_close(a[key], b[key], rtol=1e-5, atol=1e-4)
        torch.testing.assert_close(tds[0]["observation"], tds[1]["observation"], rtol=1e-5, atol=1e-4)
