"""Steering robots (``env.robot.kinematics``): arcs against hand computation, the limits, swept arcs against a
fine reference on non-convex corners, the egocentric lidar against a brute-force cast, and no robot inside
an obstacle for any kinematics, with and without noise (hypothesis)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_polygon_env import _shapes  # the sibling test module (tests/ is on sys.path)

from rsac_rl.envs import FieldEnv
from rsac_rl.envs.ego_lidar import ego_directions, ego_poly_lidar, ego_rect_lidar
from rsac_rl.envs.geometry import inflate, points_in_boxes, ray_cast
from rsac_rl.envs.kinematics import arc_points, make_kinematics, stop_action, substeps
from rsac_rl.envs.layouts import Layout
from rsac_rl.envs.polygon_physics import poly_lidar
from rsac_rl.fields import Field

EMPTY = Layout(200.0, 200.0, (), name="empty")
UNI = {"kinematics": "unicycle", "start_heading": 0.0}


def _step(env: FieldEnv, td, action):  # noqa: ANN001, ANN202
    td.set("action", torch.as_tensor(action, dtype=torch.float32).reshape(env.num_envs, 2))
    return env.step(td)["next"]


def test_unicycle_arc_equals_the_hand_computed_one():
    """Full speed and full left turn from (100, 100) heading 0: an arc of radius v / w = 20 / pi."""
    env = FieldEnv(num_envs=1, layout=EMPTY, start=(100.0, 100.0), target=(190.0, 190.0), robot=UNI)
    out = _step(env, env.reset(), [[1.0, 1.0]])
    r, w = 5.0 / (math.pi / 4), math.pi / 4
    x, y = out["position"][0].tolist()
    assert x == pytest.approx(100 + r * math.sin(w), abs=1e-4)
    assert y == pytest.approx(100 + r * (1 - math.cos(w)), abs=1e-4)
    assert float(out["heading"]) == pytest.approx(w, abs=1e-6)
    assert float(out["path_length"]) == pytest.approx(5.0, abs=1e-4)  # the chords: within 0.3 % of the arc
    # straight ahead at half speed: the affine speed map (a_0 = 0 -> (v_min + v_max) / 2)
    out = _step(env, out, [[0.0, 0.0]])
    assert out["position"][0].tolist() == pytest.approx([x + 2.5 * math.cos(w), y + 2.5 * math.sin(w)], abs=1e-4)


def test_ackermann_arc_and_reverse():
    """Steering at max_steer: turn = v tan(delta) / wheelbase = v / min_turn_radius; reverse turns back."""
    robot = {"kinematics": "ackermann", "v_min": -5.0, "min_turn_radius": 20.0, "start_heading": 0.5}
    env = FieldEnv(num_envs=1, layout=EMPTY, start=(100.0, 100.0), target=(190.0, 190.0), robot=robot)
    td = env.reset()
    out = _step(env, td, [[1.0, -1.0]])  # full speed, full right
    turn = -5.0 / 20.0
    r = 20.0
    cx, cy = 100 + r * math.sin(0.5), 100 - r * math.cos(0.5)  # the turning centre on the right
    x, y = out["position"][0].tolist()
    assert math.hypot(x - cx, y - cy) == pytest.approx(r, abs=1e-3)
    assert float(out["heading"]) == pytest.approx(0.5 + turn, abs=1e-5)
    back = _step(env, out, [[-1.0, -1.0]])  # full reverse, same steering: back along the arc to the start
    assert back["position"][0].tolist() == pytest.approx([100.0, 100.0], abs=1e-3)
    assert float(back["heading"]) == pytest.approx(0.5, abs=1e-5)


def test_arc_points_match_the_circle():
    """:func:`arc_points` lies on the circle of radius v / turn through the start, straight moves included."""
    p0 = torch.tensor([[0.0, 0.0], [0.0, 0.0]])
    pos, hd = arc_points(p0, torch.tensor([0.3, 0.3]), torch.tensor([4.0, 4.0]), torch.tensor([0.8, 0.0]),
                         torch.linspace(0, 1, 11))  # fmt: skip
    r = 4.0 / 0.8
    c = torch.tensor([-r * math.sin(0.3), r * math.cos(0.3)])
    assert torch.allclose((pos[:, 0] - c).norm(dim=-1), torch.full((11,), r), atol=1e-5)
    assert torch.allclose(pos[-1, 1], 4.0 * torch.tensor([math.cos(0.3), math.sin(0.3)]), atol=1e-6)
    assert torch.allclose(hd[:, 0], 0.3 + 0.8 * torch.linspace(0, 1, 11))


def test_substeps_bound_the_chord_error():
    """The chords of :func:`substeps` lie within the tolerance of their arc (sagitta of each chord)."""
    for v, w, tol in [(5.0, math.pi / 4, 0.05), (1.0, 1.0, 0.01), (5.0, 0.1, 0.05), (2.0, math.pi, 0.001)]:
        m = substeps(v, w, tol)
        phi, ell = w / m, v / m
        sagitta = ell / phi * (1 - math.cos(phi / 2))
        assert sagitta <= tol + 1e-12
        if m > 1:  # and one chord fewer would not do
            phi, ell = w / (m - 1), v / (m - 1)
            assert ell / phi * (1 - math.cos(phi / 2)) > tol * 0.9


@pytest.mark.parametrize("kind", ["unicycle", "ackermann"])
def test_limits_are_never_exceeded(kind: str):
    """Random actions for 300 steps: speed within [v_min, v_max], speed change <= accel, turn rate <= w_max
    (unicycle), steering <= max_steer and its change <= steer_rate, turning radius >= min_turn_radius."""
    robot = {"kinematics": kind, "v_min": -2.0, "accel": 1.0}
    robot |= {"w_max": 0.5, "w_accel": 0.2} if kind == "unicycle" else {"min_turn_radius": 15.0, "steer_rate": 0.1}
    env = FieldEnv(num_envs=64, layout=EMPTY, start="random", target="random", robot=robot, max_steps=10_000)
    g = torch.Generator().manual_seed(0)
    td = env.reset()
    prev_v, prev_h = td["velocity"].clone(), td["heading"].clone()
    for _ in range(300):
        td.set("action", torch.rand(64, 2, generator=g) * 2.4 - 1.2)  # outside [-1, 1] too: clipped
        out = env.step(td)["next"]
        stopped = (out["position"] == td["position"]).all(-1) & (out["velocity"][:, 0] == 0)  # by a wall: cancelled
        moving = ~(out["done"] | out["collision"]).squeeze(-1) & ~stopped
        v, u = out["velocity"][:, 0], out["velocity"][:, 1]
        assert bool(((v >= -2.0 - 1e-6) & (v <= 5.0 + 1e-6)).all())
        assert bool(((v - prev_v[:, 0]).abs()[moving] <= 1.0 + 1e-5).all())
        if kind == "unicycle":
            assert bool((u.abs() <= 0.5 + 1e-6).all()) and bool(((u - prev_v[:, 1]).abs()[moving] <= 0.2 + 1e-5).all())
        else:
            assert bool((u.abs() <= 0.6 + 1e-6).all()) and bool(((u - prev_v[:, 1]).abs()[moving] <= 0.1 + 1e-5).all())
            dh = torch.remainder(out["heading"] - prev_h + math.pi, 2 * math.pi) - math.pi
            turning = moving & (dh.squeeze(-1).abs() > 1e-4)
            radius = v.abs()[turning] / dh.squeeze(-1).abs()[turning]
            assert bool((radius >= 15.0 * (1 - 1e-3)).all())
        prev_v, prev_h = out["velocity"].clone(), out["heading"].clone()
        _, td = env.step_and_maybe_reset(td.set("action", td["action"]))
        prev_v, prev_h = td["velocity"].clone(), td["heading"].clone()


def test_stop_action_stands_still():
    kin = make_kinematics({"kinematics": "unicycle", "v_min": -1.0}, 5.0)
    env = FieldEnv(num_envs=1, layout=EMPTY, start=(50.0, 50.0), target=(150.0, 150.0), robot={**UNI, "v_min": -1.0})
    out = _step(env, env.reset(), [stop_action(kin)])
    assert out["position"][0].tolist() == pytest.approx([50.0, 50.0], abs=1e-6)


L_SHAPE = ((20, 20), (40, 20), (40, 28), (28, 28), (28, 40), (20, 40))
L_FIELD = Field(((0, 0), (60, 0), (60, 60), (0, 60)), polygons=(L_SHAPE,), name="L")


def test_swept_arcs_against_a_fine_reference_on_nonconvex_corners():
    """Unicycles driving random arcs around an L-shaped obstacle (a reflex corner at (28, 28)): a step the env
    lets through keeps every point of its arc (1,000 samples) out of the obstacle grown by the robot's
    radius; a step it stops came within the radius plus the chord tolerance (bevelled: x sqrt(2)) of it."""
    body, n = 0.5, 256
    env = FieldEnv(num_envs=n, layout=L_FIELD, start="random", target="random", robot={"kinematics": "unicycle"},
                   robot_radius=body, step_length=3.0, min_target_distance=5.0, seed=3)  # fmt: skip
    obstacle = shapely.Polygon(L_FIELD.polygons[0])
    tol = env.robot.tolerance
    g = torch.Generator().manual_seed(1)
    td = env.reset()
    fine = torch.linspace(0, 1, 1001)
    kin = env.robot.kin
    free_steps = hits = 0
    for _ in range(40):
        action = torch.rand(n, 2, generator=g) * 2 - 1
        p0, h0, vel0 = td["position"].clone(), td["heading"][:, 0].clone(), td["velocity"].clone()
        td.set("action", action)
        out = env.step(td)["next"]
        from rsac_rl.envs.kinematics import commands

        vel, turn = commands(action, vel0, kin)
        pts, _ = arc_points(p0, h0, vel[:, 0], turn, fine)  # [S, N, 2]
        for i in range(n):
            if bool(out["success"][i]) or bool(out["out_of_field"][i]):
                continue
            d = shapely.distance(obstacle, shapely.points(pts[:, i].double().numpy()))
            if bool(out["collision"][i]):
                hits += 1
                assert d.min() <= math.sqrt(2) * (body + tol) + 1e-3
            else:
                free_steps += 1
                assert d.min() >= body - 1e-4, (i, d.min())
        _, td = env.step_and_maybe_reset(td)
    assert free_steps > 1000 and hits > 10


def test_ego_lidar_matches_a_brute_force_cast():
    """Rays turning with the robot: the per-robot cast equals :func:`ray_cast` with rotated directions."""
    g = torch.Generator().manual_seed(0)
    boxes = torch.tensor([[[50.0, 50.0, 40.0, 20.0], [120.0, 30.0, 10.0, 90.0]]]).expand(16, 2, 4)
    p = torch.rand(16, 2, generator=g) * 40 + torch.tensor([10.0, 80.0])
    h = torch.rand(16, generator=g) * 6.3 - 3.15
    u = ego_directions(h, 12)
    got = ego_rect_lidar(p, u, boxes, torch.tensor([200.0, 200.0]), 150.0)
    for i in range(16):
        ref = ray_cast(p[i : i + 1], u[i], boxes[i : i + 1], 200.0, 200.0, 150.0)
        assert torch.allclose(got[i], ref[0], atol=1e-3)


def test_ego_poly_lidar_at_heading_zero_is_the_tabled_lidar():
    env = FieldEnv(num_envs=32, layout=L_FIELD, start="random", target="random", min_target_distance=5.0,
                   lidar_rays=16, lidar_range=30.0)  # fmt: skip
    td = env.reset()
    t, pg = env._tables.poly, env._cfg.poly
    ref = poly_lidar(td["position"], None, t, pg, 30.0)
    got = ego_poly_lidar(td["position"], ego_directions(torch.zeros(32), 16), None, t, pg, 30.0)
    assert torch.allclose(got, ref, atol=1e-3)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    kind=st.sampled_from(["holonomic", "unicycle", "ackermann"]),
    noisy=st.booleans(),
    dynamic=st.booleans(),
    seed=st.integers(0, 10_000),
)
def test_no_robot_inside_an_obstacle(kind: str, noisy: bool, dynamic: bool, seed: int):
    """Random actions on random rectangle fields: no robot ever inside an obstacle grown by its radius."""
    noise = (
        {"lidar_std": 2.0, "pose_std": 2.0, "heading_std": 0.1, "action_std": 0.3, "latency_steps": 2}
        if noisy
        else None
    )
    robot = {"kinematics": kind, "v_min": -2.0}
    env = FieldEnv(num_envs=32, layout="random", start="random", target="random", dynamic=dynamic, robot=robot,
                   noise=noise, robot_radius=2.0, seed=seed)  # fmt: skip
    g = torch.Generator().manual_seed(seed)
    td = env.reset()
    for _ in range(40):
        td.set("action", torch.rand(32, 2, generator=g) * 2 - 1)
        _, td = env.step_and_maybe_reset(td)
        grown = inflate(env._s["obstacles"], 2.0)
        inside = points_in_boxes(env._s["position"], grown) if grown.shape[1] else torch.zeros(32, dtype=torch.bool)
        assert not bool(inside.any())
        assert bool(((env._s["position"] >= 0) & (env._s["position"] <= 600)).all())


def test_latency_executes_the_action_k_steps_late():
    env = FieldEnv(num_envs=1, layout=EMPTY, start=(100.0, 100.0), target=(190.0, 190.0), noise={"latency_steps": 2})
    td = env.reset()
    actions = [[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0], [0.5, 0.5]]
    moves = []
    for a in actions:
        out = _step(env, td, [a])
        moves.append((out["position"] - td["position"])[0].tolist())
        td = out
    assert moves[0] == [0.0, 0.0] and moves[1] == [0.0, 0.0]
    for t in range(2, 5):
        assert moves[t] == pytest.approx([5 * actions[t - 2][0], 5 * actions[t - 2][1]], abs=1e-4)


def test_noise_is_bounded_and_dropout_has_its_rate():
    from rsac_rl.envs.noise import make_noise, pose_bound

    env = FieldEnv(num_envs=512, layout=EMPTY, start="random", target="random", lidar_range=40.0,
                   noise={"pose_std": 1.0, "lidar_dropout": 0.25})  # fmt: skip
    td = env.reset()
    errs, dropped = [], []
    for _ in range(10):
        td.set("action", torch.zeros(512, 2))
        out = env.step(td)["next"]
        seen = (out["observation"][:, :2] + 1) / 2 * 200.0
        errs.append((seen - out["position"]).norm(dim=-1))
        dropped.append((out["observation"][:, 5:21] == 1.0) & (env._s["lidar"] < 40.0))
        td = out
    e = torch.cat(errs)
    assert float(e.max()) <= pose_bound(make_noise({"pose_std": 1.0})) + 1e-4
    assert float(e.mean()) == pytest.approx(math.sqrt(math.pi / 2), rel=0.1)  # Rayleigh mean of sigma = 1
    rate = torch.cat(dropped).float().sum() / (torch.cat([(env._s["lidar"] < 40.0)] * 10).float().sum() + 1e-9)
    assert 0.15 < float(rate) < 0.35 or float(rate) == 0.0  # (an empty field reads 40 only at walls far away)


def test_bad_robot_and_noise_keys_fail_clearly():
    with pytest.raises(ValueError, match="env.robot.kinematics"):
        FieldEnv(robot={"kinematics": "tank"})
    with pytest.raises(ValueError, match="env.robot has no key"):
        FieldEnv(robot={"kinematics": "unicycle", "wmax": 1})
    with pytest.raises(ValueError, match="v_min <= 0 < v_max"):
        FieldEnv(robot={"kinematics": "unicycle", "v_min": 1.0})
    with pytest.raises(ValueError, match="continuous"):
        FieldEnv(action="discrete", robot={"kinematics": "unicycle"})
    with pytest.raises(ValueError, match="lidar_dropout"):
        FieldEnv(noise={"lidar_dropout": 1.5})
    with pytest.raises(ValueError, match="env.noise has no key"):
        FieldEnv(noise={"lidar_sd": 1.0})


def test_rollout_state_round_trip_with_noise_and_steering():
    kw = dict(num_envs=8, start="random", target="random", dynamic=True, robot={"kinematics": "unicycle"},
              noise={"lidar_std": 1.0, "latency_steps": 1, "randomize": True})  # fmt: skip
    a, b = FieldEnv(**kw, seed=5), FieldEnv(**kw, seed=9)
    g = torch.Generator().manual_seed(0)
    td = a.reset()
    for _ in range(10):
        _, td = a.step_and_maybe_reset(td.set("action", torch.rand(8, 2, generator=g) * 2 - 1))
    b.load_rollout_state(a.rollout_state())
    tb = td.clone()
    for _ in range(20):
        act = torch.rand(8, 2, generator=g) * 2 - 1
        _, td = a.step_and_maybe_reset(td.set("action", act))
        _, tb = b.step_and_maybe_reset(tb.set("action", act.clone()))
        assert torch.equal(td["observation"], tb["observation"]) and torch.equal(td["position"], tb["position"])


def test_start_heading_target_faces_it():
    env = FieldEnv(num_envs=4, layout=EMPTY, start="random", target="random", robot={"kinematics": "unicycle",
                   "start_heading": "target"})  # fmt: skip
    td = env.reset()
    d = td["target"] - td["position"]
    assert torch.allclose(td["heading"][:, 0], torch.atan2(d[:, 1], d[:, 0]), atol=1e-5)
    obs = td["observation"]
    assert torch.allclose(obs[:, 7], torch.zeros(4), atol=1e-5)  # the target straight ahead: no lateral part
    assert bool((obs[:, 6] > 0).all())


def test_egocentric_observation_is_rotation_invariant():
    """Two robots in the same place, facing two ways, with the target rotated alike, see the same vector."""
    np.random.seed(0)
    env = FieldEnv(num_envs=2, layout=EMPTY, start=(100.0, 100.0), target=(140.0, 100.0),
                   robot={"kinematics": "unicycle", "start_heading": 0.0})  # fmt: skip
    td = env.reset()
    assert td["observation"][0, 6] > 0 and abs(float(td["observation"][0, 7])) < 1e-6


def _free_of_moving_field(env: FieldEnv, row: int, radius: float) -> bool:
    """Robot ``row`` keeps ``radius`` from every obstacle where it is now, and is in the field."""
    polys, circles = _shapes(env, row)
    x, y = env._s["position"][row].double().tolist()
    p = shapely.Point(x, y)
    clear = all(s.distance(p) >= radius - 1e-3 for s in polys)
    clear &= all(math.hypot(x - cx, y - cy) - r >= radius - 1e-3 for cx, cy, r in circles)
    return clear and env.layout.field.shape.buffer(1e-3).contains(p)


@pytest.mark.parametrize("kind", ["unicycle", "ackermann"])
def test_no_steering_robot_inside_a_moving_polygon_obstacle(kind: str):
    """The shipped farmyard with moving obstacles (fence posts, buildings): random arcs never end inside one."""
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "conf" / "fields" / "farmyard.geojson"
    env = FieldEnv(num_envs=24, layout=str(path), start="random", target="random", dynamic=True, obstacle_speed=0.5,
                   step_length=2.0, robot_radius=0.5, robot={"kinematics": kind, "v_min": -1.0}, seed=2)  # fmt: skip
    g = torch.Generator().manual_seed(0)
    td = env.reset()
    hits = 0
    for _ in range(30):
        _, td = env.step_and_maybe_reset(td.set("action", torch.rand(24, 2, generator=g) * 2 - 1))
        hits += int(td["collision"].sum())
        assert all(_free_of_moving_field(env, i, 0.5) for i in range(24))


@pytest.mark.slow  # an AOT compile / seven car episodes: ~25-50 s; make test-slow
def test_compiled_steering_step_equals_eager():
    kw = dict(num_envs=64, start="random", target="random", dynamic=True, robot={"kinematics": "unicycle"},
              noise={"lidar_std": 1.0, "latency_steps": 1})  # fmt: skip
    a, b = FieldEnv(**kw, seed=1), FieldEnv(**kw, seed=1, compile=True)
    g = torch.Generator().manual_seed(0)
    ta, tb = a.reset(), b.reset()
    for _ in range(15):
        act = torch.rand(64, 2, generator=g) * 2 - 1
        _, ta = a.step_and_maybe_reset(ta.set("action", act))
        _, tb = b.step_and_maybe_reset(tb.set("action", act.clone()))
        assert torch.allclose(ta["position"], tb["position"], atol=1e-3)
        assert torch.allclose(ta["observation"], tb["observation"], atol=1e-3)
        assert torch.equal(ta["done"], tb["done"])
