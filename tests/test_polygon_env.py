"""FieldEnv on polygon fields (issue 27): swept collisions, out-of-field and lidar on polygon edges and circles.

The property test draws random non-convex fields (star-shaped boundaries with polygon and circle obstacles),
static and moving, point and round robots, and checks after every step that no robot is inside an obstacle
or outside the boundary (a round robot: its disk) and that the lidar equals a brute-force float64
ray-segment / ray-circle reference written here.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import shapely
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rsac_rl.envs import FieldEnv
from rsac_rl.fields import Field, FieldError

ROOT = Path(__file__).resolve().parents[1]
FIELDS = sorted((ROOT / "conf" / "fields").glob("*.geojson"))


def _star(rng: np.random.Generator, cx: float, cy: float, r: float, n: int, dent: float) -> np.ndarray:
    """A star-shaped ring ``[n, 2]`` around ``(cx, cy)``: radii in ``[r (1 - dent), r]`` (non-convex)."""
    a = np.sort(rng.uniform(0, 2 * math.pi, n))
    rad = r * (1 - dent * rng.uniform(0, 1, n))
    return np.stack([cx + rad * np.cos(a), cy + rad * np.sin(a)], -1)


def random_field(seed: int) -> Field | None:
    """A random non-convex field of about 100 x 80 units with polygon and circle obstacles (None: invalid draw)."""
    rng = np.random.default_rng(seed)
    ring = _star(rng, 0, 0, 60, int(rng.integers(6, 12)), 0.6) * [1.0, 0.7]
    ring -= ring.min(0)
    shape = shapely.Polygon(ring)
    if not shape.is_valid:
        return None
    polys, circles, placed = [], [], []
    for i in range(int(rng.integers(2, 9))):
        c = np.asarray(shape.representative_point().coords[0]) + rng.normal(0, 15, 2)
        r = rng.uniform(3, 10)
        if i % 2:
            cand = shapely.Point(c).buffer(r)
            item = ("c", (float(c[0]), float(c[1]), float(r)))
        else:
            poly = _star(rng, c[0], c[1], r, int(rng.integers(4, 8)), 0.5)
            cand = shapely.Polygon(poly)
            item = ("p", tuple(map(tuple, poly)))
        if not cand.is_valid or not shape.buffer(-2).contains(cand) or any(cand.distance(o) < 2 for o in placed):
            continue
        placed.append(cand)
        (polys if item[0] == "p" else circles).append(item[1])
    try:
        return Field(tuple(map(tuple, ring)), polygons=tuple(polys), discs=tuple(circles), name=f"random{seed}")
    except FieldError:
        return None


def _shapes(env: FieldEnv, row: int) -> tuple[list[shapely.Geometry], list[tuple[float, float, float]]]:
    """Robot ``row``'s obstacles where they are now: polygons/rectangles (shapely) and circles ``(cx, cy, r)``."""
    field = env.layout.field
    off = (env._s["obstacles"][row, :, :2] - env._tables.poly.base[:, :2]).double().numpy()
    rings = [shapely.Polygon(p) for p in field.polygons]
    rings += [shapely.box(x, y, x + w, y + h) for x, y, w, h in field.rectangles]
    polys = [shapely.affinity.translate(p, *off[i]) for i, p in enumerate(rings)]
    k = len(polys)
    circles = [(cx + off[k + i, 0], cy + off[k + i, 1], r) for i, (cx, cy, r) in enumerate(field.discs)]
    return polys, circles


def _segments(field: Field, polys: list[shapely.Geometry]) -> np.ndarray:
    """Every boundary and obstacle edge ``[E, 4]`` (x0, y0, x1, y1), float64."""
    rings = [np.asarray(field.boundary)] + [np.asarray(p.exterior.coords)[:-1] for p in polys]
    return np.concatenate([np.concatenate([r, np.roll(r, -1, 0)], 1) for r in rings])


def reference_lidar(p: np.ndarray, rays: np.ndarray, segs: np.ndarray, circles: list, rng: float) -> np.ndarray:
    """Brute force: for each ray ``[R, 2]`` from ``p`` ``[2]`` the nearest hit on any segment or circle."""
    out = np.full(len(rays), rng)
    for j, u in enumerate(rays):
        for x0, y0, x1, y1 in segs:
            e = np.array([x1 - x0, y1 - y0])
            den = u[0] * e[1] - u[1] * e[0]
            if abs(den) < 1e-12:
                continue
            q = np.array([x0, y0]) - p
            t, s = (q[0] * e[1] - q[1] * e[0]) / den, (q[0] * u[1] - q[1] * u[0]) / den
            if t >= 0 and 0 <= s <= 1:
                out[j] = min(out[j], t)
        for cx, cy, r in circles:
            f = p - (cx, cy)
            b, c = f @ u, f @ f - r * r
            if b * b - c >= 0 and -b - math.sqrt(b * b - c) >= 0:
                out[j] = min(out[j], -b - math.sqrt(b * b - c))
    return out


def _check_robots(env: FieldEnv, tol: float = 1e-3) -> None:
    """No robot inside an obstacle or outside the boundary (for a round robot: its disk); lidar = reference."""
    field, r = env.layout.field, env.robot_radius
    pos = env._pos.double().numpy()
    rays = env._ray_dirs.double().numpy()
    wall = r if field.contain_body else 0.0
    for i, p in enumerate(pos):
        pt = shapely.Point(p)
        assert field.shape.buffer(tol).contains(pt), f"robot {i} at {p} is outside the field"
        assert field.shape.exterior.distance(pt) >= wall - tol, f"robot {i} at {p}: its body leaves the field"
        polys, circles = _shapes(env, i)
        for k, poly in enumerate(polys):
            assert poly.distance(pt) >= r - tol and not poly.buffer(-tol).contains(pt), f"robot {i} in polygon {k}"
        for cx, cy, cr in circles:
            assert math.dist(p, (cx, cy)) >= cr + r - tol, f"robot {i} at {p} in circle {(cx, cy, cr)}"
        clear = min([field.shape.exterior.distance(pt)] + [o.distance(pt) for o in polys])
        clear = min([clear] + [math.dist(p, c[:2]) - c[2] for c in circles])
        if clear > tol:
            want = reference_lidar(p, rays, _segments(field, polys), circles, env.lidar_range)
            np.testing.assert_allclose(env._lidar[i].double().numpy(), want, atol=2e-3, rtol=1e-5)


@settings(max_examples=16, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(
    seed=st.integers(0, 10_000),
    dynamic=st.booleans(),
    radius=st.sampled_from([0.0, 0.8]),
    act_seed=st.integers(0, 1000),
)
def test_random_polygon_fields_robots_stay_free_and_lidar_matches(seed, dynamic, radius, act_seed):
    field = random_field(seed)
    if field is None or field.grown(radius + 1.0).area < 200:
        return
    kw = dict(step_length=4.0, goal_radius=2.0, lidar_range=40.0, obstacle_speed=1.5, min_target_distance=10.0)
    env = FieldEnv(num_envs=8, layout=field, start="random", target="random", dynamic=dynamic, robot_radius=radius,
                   lidar_rays=8, max_steps=25, seed=seed, **kw)  # fmt: skip
    g = torch.Generator().manual_seed(act_seed)
    td = env.reset()
    _check_robots(env)
    for _ in range(20):
        td.set("action", (torch.rand(8, 2, generator=g) * 3 - 1.5).clamp(-1, 1))  # many full steps at walls
        _, td = env.step_and_maybe_reset(td)
        _check_robots(env)


def test_nonconvex_corner_is_not_cut():
    """A U-shaped field: a step from one arm to the other across the notch is held at the boundary."""
    u = ((0, 0), (30, 0), (30, 30), (20, 30), (20, 10), (10, 10), (10, 30), (0, 30))
    env = FieldEnv(num_envs=1, layout=Field(u, name="U"), start=(8.0, 20.0), target=(25.0, 25.0), step_length=5.0)
    env.reset()
    out = env.step(env.reset().set("action", torch.tensor([[1.0, 0.0]])))["next"]
    x, y = out["position"][0].tolist()
    assert bool(out["out_of_field"]) and x <= 10.0 and 9.99 < x and y == 20.0  # held just before the notch
    assert float(out["reward"]) < 0


def test_circle_is_a_disk_for_round_robots():
    """A robot of radius 1 stops before a tree of radius 2 (swept, exact disk), not at its bounding box."""
    f = Field(((0, 0), (40, 0), (40, 40), (0, 40)), discs=((20.0, 20.0, 2.0),), name="tree")
    env = FieldEnv(num_envs=2, layout=f, start=(10.0, 20.0), target=(35.0, 35.0), robot_radius=1.0, step_length=10)
    td = env.reset().set("action", torch.tensor([[1.0, 0.0], [1.0, 0.0]]))
    td["next"] = env.step(td)["next"]
    assert bool(td["next", "collision"][0])  # 10 -> 20 passes x = 17 (touch distance 3)
    env2 = FieldEnv(num_envs=1, layout=f, start=(10.0, 23.0), target=(35.0, 35.0), robot_radius=1.0, step_length=10)
    out = env2.step(env2.reset().set("action", torch.tensor([[1.0, 0.0]])))["next"]
    assert not bool(out["collision"]) and out["position"][0].tolist() == [20.0, 23.0]  # tangent: touching is allowed


@pytest.mark.parametrize("path", FIELDS, ids=lambda p: p.stem)
def test_shipped_fields_step_and_pass_check_env_specs(path):
    from torchrl.envs.utils import check_env_specs

    kw = dict(step_length=1.0, goal_radius=1.0, lidar_range=20.0, robot_radius=0.5, min_target_distance=5.0)
    env = FieldEnv(num_envs=4, layout=str(path), start="random", target="random", dynamic=True, **kw)
    assert env._cfg.poly is not None and env.width > 40
    check_env_specs(env)
    td = env.reset()
    obs = td["observation"]
    assert obs.abs().max() <= 1.0 + 1e-6 and obs.shape == (4, 5 + 2 * env.lidar_rays)
    _check_robots(env)


def test_yaml_fields_and_rectangle_yaml(tmp_path):
    """The YAML keys boundary/polygons/circles give a polygon field; plain rectangle YAML keeps the rectangle step."""
    poly = tmp_path / "f.yaml"
    poly.write_text(
        "boundary: [[0, 0], [80, 0], [80, 300], [40, 250], [0, 300]]\n"
        "polygons: [[[20, 20], [30, 20], [25, 35]]]\ncircles: [[60, 100, 2]]\nobstacles: [[10, 100, 5, 5]]\n"
    )
    env = FieldEnv(num_envs=3, layout=str(poly), start="random", target="random")
    assert env._cfg.poly is not None and (env.width, env.height) == (80.0, 300.0) and env.num_obstacles == 3
    env.rollout(5)
    rect = tmp_path / "r.yaml"
    rect.write_text("width: 100\nheight: 50\nobstacles: [[10, 10, 5, 5]]\n")
    assert FieldEnv(layout=str(rect), target=(90.0, 40.0))._cfg.poly is None


def test_gym_env_steps_polygon_fields_with_torch():
    from rsac_rl.envs.gym_env import AgriFieldGymEnv as AgriFieldEnv

    path = str(FIELDS[0])
    env = AgriFieldEnv(layout=path, start="random", target="random", step_length=1.0, goal_radius=1.0)
    assert env.backend == "torch"
    env.reset(seed=0)
    env.step(np.array([1.0, 0.0], dtype=np.float32))
    with pytest.raises(ValueError, match="rectangle fields only"):
        AgriFieldEnv(layout=path, start="random", target="random", backend="numpy")


def test_bad_field_through_rsac_train_is_one_line_exit_2(tmp_path):
    bad = tmp_path / "bad.geojson"
    bad.write_text('{"type": "FeatureCollection", "features": []}')
    p = subprocess.run(
        [str(Path(sys.executable).parent / "rsac-train"), f"env.layout={bad}", f"hydra.run.dir={tmp_path / 'run'}"],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
    )  # fmt: skip
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2 and len(lines) == 1 and "bad.geojson" in lines[0], p.stderr


@pytest.mark.slow
@pytest.mark.parametrize("dynamic", [False, True])
def test_compiled_polygon_step_equals_eager(dynamic):
    kw = dict(num_envs=64, layout=str(FIELDS[0]), start="random", target="random", dynamic=dynamic, seed=1)
    kw |= dict(step_length=2.0, goal_radius=1.0, lidar_range=30.0, robot_radius=0.5)
    eager, compiled = FieldEnv(**kw), FieldEnv(**kw, compile=True)
    g = torch.Generator().manual_seed(0)
    a, b = eager.reset(), compiled.reset()
    for _ in range(30):
        act = torch.rand(64, 2, generator=g) * 2 - 1
        sa, a = eager.step_and_maybe_reset(a.set("action", act))
        sb, b = compiled.step_and_maybe_reset(b.set("action", act.clone()))
        for k in ("position", "observation", "reward", "obstacles", "done"):
            torch.testing.assert_close(sa["next", k], sb["next", k], atol=1e-4, rtol=1e-5)


def test_near_pair_forms_equal_the_dense_step(monkeypatch):
    """The eager CPU step computes only near pairs (rsac_rl.envs.polygon_near); the dense form (what the
    compiled step runs) gives the same numbers."""
    from rsac_rl.envs import polygon_physics

    field = random_field(7)
    kw = dict(num_envs=32, layout=field, start="random", target="random", dynamic=True, robot_radius=0.5, seed=2)
    kw |= dict(step_length=4.0, goal_radius=2.0, lidar_range=40.0, obstacle_speed=1.5, min_target_distance=10.0)
    outs = []
    for dense in (False, True):
        if dense:
            monkeypatch.setattr(polygon_physics, "_eager_cpu", lambda x: False)
        env, g = FieldEnv(**kw), torch.Generator().manual_seed(0)
        td, rows = env.reset(), []
        for _ in range(15):
            cur, td = env.step_and_maybe_reset(td.set("action", torch.rand(32, 2, generator=g) * 2 - 1))
            rows.append(cur["next"].select("position", "observation", "obstacles", "reward", "done").clone())
        outs.append(torch.stack(rows))
    torch.testing.assert_close(outs[0], outs[1], atol=1e-5, rtol=1e-6)
