"""The compiled polygon step's forms (rsac_rl.envs.polygon_dense): their cell lists are conservative (no
boundary edge within lidar range, no outside piece a step can reach is left out: brute force), and run
eagerly they give the numbers of the dense forms of rsac_rl.envs.polygon_physics; compiled (AOTInductor)
the whole step equals the eager one on random polygon fields (non-convex corners, circles, moving)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
import torch
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from test_polygon_env import random_field

from rsac_rl.envs import FieldEnv, polygon_physics
from rsac_rl.envs.polygon_dense import (
    dense_lidar,
    dense_obstacle_hit,
    dense_out_entry,
    dense_tables,
    grid_cells,
    out_reach,
)

_KW = dict(start="random", target="random", robot_radius=0.5, step_length=4.0, goal_radius=2.0)
_KW |= dict(lidar_range=25.0, obstacle_speed=1.5, min_target_distance=10.0)
_SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


def _env(seed: int, dynamic: bool, n: int = 64, **kw) -> FieldEnv:  # noqa: ANN003
    field = random_field(seed)
    assume(field is not None and bool(field.polygons or field.discs))
    return FieldEnv(num_envs=n, layout=field, dynamic=dynamic, seed=seed, **_KW | kw)


def _points(env: FieldEnv, m: int, seed: int) -> torch.Tensor:
    """``m`` points ``[m, 2]`` over the field's bounding box, half of them within 3 units of the boundary."""
    g = torch.Generator().manual_seed(seed)
    pts = torch.rand(m, 2, generator=g) * env._field
    ring = env.layout.field.shape.exterior
    near = [ring.interpolate(float(u), normalized=True) for u in torch.rand(m // 2, generator=g)]
    jitter = (torch.rand(m // 2, 2, generator=g) * 2 - 1) * 3.0
    pts[: m // 2] = torch.tensor([[p.x, p.y] for p in near], dtype=torch.float32) + jitter
    return pts.clamp(min=torch.zeros(2), max=env._field)


@settings(max_examples=12, **_SETTINGS)
@given(seed=st.integers(0, 10_000))
def test_cell_lists_are_conservative(seed):
    """Every boundary edge within lidar range + 1 of a point is in its cell's list, and every outside piece
    whose box is within the near-pair reach of a step start is in the start's cell's list."""
    env = _env(seed, dynamic=False, n=2)
    t, g, pg = env._tables.poly, env._cfg.geometry, env._cfg.poly
    d = dense_tables(t, g, pg)
    pts = _points(env, 400, seed)
    cells = grid_cells(pts, d)
    we = t.wall_edges.double().numpy()
    lines = shapely.linestrings(np.stack([we[:, :2], we[:, :2] + we[:, 2:]], 1))
    dist = shapely.distance(shapely.points(pts.double().numpy())[:, None], lines[None, :])  # [M, Eb]
    listed = torch.stack([d.wall_ax[cells], d.wall_ay[cells], d.wall_ex[cells], d.wall_ey[cells]], -1)
    for i in range(len(pts)):
        have = {tuple(r) for r in listed[i].tolist()}  # the padding (zeros) is no real edge
        for j in np.flatnonzero(dist[i] <= g.lidar_range + 1.0):
            assert tuple(t.wall_edges[j].tolist()) in have, f"edge {j} missing for point {pts[i].tolist()}"
    box = t.out_box
    gap = torch.maximum(torch.maximum(box[:, 0] - pts[:, :1], pts[:, :1] - box[:, 2]),
                        torch.maximum(box[:, 1] - pts[:, 1:], pts[:, 1:] - box[:, 3]))  # fmt: skip
    for i, c in enumerate(cells.tolist()):
        have = {tuple(p.flatten().tolist()) for p in d.out_planes[:, c].permute(1, 0, 2)}
        for j in (gap[i] < out_reach(g, pg)).nonzero().flatten().tolist():
            assert tuple(t.out_planes[:, j].flatten().tolist()) in have, f"piece {j} missing at {pts[i].tolist()}"


@settings(max_examples=10, **_SETTINGS)
@given(seed=st.integers(0, 10_000), dynamic=st.booleans())
def test_dense_forms_equal_the_dense_step(seed, dynamic):
    """Run eagerly, the compiled step's forms give the numbers of polygon_physics's dense forms (lidar with
    obstacles moved; steps from near the boundary; obstacle hits in the obstacles' frames)."""
    env = _env(seed, dynamic)
    t, g, pg = env._tables.poly, env._cfg.geometry, env._cfg.poly
    d = dense_tables(t, g, pg)
    gen = torch.Generator().manual_seed(seed)
    pos = _points(env, 256, seed)
    k = env.num_obstacles
    off = (torch.rand(256, k, 2, generator=gen) * (t.hi - t.lo) + t.lo) if dynamic else None
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(polygon_physics, "_eager_cpu", lambda x: False)
        want = polygon_physics.poly_lidar(pos, off, t, pg, g.lidar_range)
        got = dense_lidar(pos, off, t, d, pg, g.lidar_range)
        torch.testing.assert_close(got, want, atol=1e-4, rtol=1e-5)
        disp = (torch.rand(256, 2, generator=gen) * 2 - 1) * g.step_length / math.sqrt(2)
        ox, oy, dx, dy = (v[:, None, None] for v in (*pos.unbind(-1), *disp.unbind(-1)))
        want = polygon_physics.convex_entry(ox, oy, dx, dy, t.out_planes, pg.wall_growth).amin(-1)
        torch.testing.assert_close(dense_out_entry(pos, disp, d, pg.wall_growth), want, atol=1e-5, rtol=1e-5)
        o = torch.zeros(256, k, 2) if off is None else off
        sx, sy = pos[:, :1] - o[..., 0], pos[:, 1:] - o[..., 1]
        rx, ry = disp[:, :1].expand(-1, k), disp[:, 1:].expand(-1, k)
        want = polygon_physics._obstacle_hits(sx, sy, rx, ry, t, pg, g.robot_radius).amin(-1)
        torch.testing.assert_close(dense_obstacle_hit(sx, sy, rx, ry, t, d, pg, g.robot_radius), want)


@pytest.mark.slow
@pytest.mark.parametrize(("seed", "dynamic"), [(4, True), (10, False), (39, True)])
def test_compiled_random_polygon_field_equals_eager(seed, dynamic):
    """The AOTInductor-compiled step (polygon_dense's forms) equals the eager one (near pairs) on random
    polygon fields: the same positions, flags and obstacles; lidar (observation) within float32 rounding."""
    eager, compiled = _env(seed, dynamic), _env(seed, dynamic, compile=True)
    assert compiled.compiled
    g = torch.Generator().manual_seed(seed)
    a, b = eager.reset(), compiled.reset()
    for _ in range(40):
        act = torch.rand(64, 2, generator=g) * 2 - 1
        sa, a = eager.step_and_maybe_reset(a.set("action", act))
        sb, b = compiled.step_and_maybe_reset(b.set("action", act.clone()))
        for key in ("position", "obstacles", "done", "terminated", "reward", "observation"):
            torch.testing.assert_close(sa["next", key], sb["next", key], atol=1e-4, rtol=1e-5)
