"""The map view (``env.map_observation.kind=raster``, :mod:`rsac_rl.envs.map_view`): raster fractions by hand,
views read at cell centres and beyond the field, turning with a steering robot, the numpy twin equal to the
torch view, the rest of the observation unchanged, generated fields, export and the runtime's observation."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch
from smoke import run_cli, tiny

from rsac_rl.deploy.map_raster import FieldMap, load_map, map_view
from rsac_rl.envs import FieldEnv
from rsac_rl.envs.field_slots import GeneratedFieldEnv
from rsac_rl.envs.map_view import MapSpec, MapView, field_raster
from rsac_rl.fields import Field

#: 10 x 10 field, one 2 x 2 box at (4, 4) and one box covering half a cell column.
FIELD = Field.rectangle(10.0, 10.0, [(4.0, 4.0, 2.0, 2.0), (0.0, 8.0, 0.5, 1.0)], name="unit")
KW = dict(start="random", target="random", step_length=1.0, goal_radius=0.5, lidar_range=5.0, min_target_distance=2)


def test_raster_fractions_by_hand() -> None:
    r = field_raster(FIELD, 0.0, 1.0, samples=4)
    assert r.occupied.shape == (10, 10)
    expect = np.zeros((10, 10), np.float32)
    expect[4:6, 4:6] = 1.0  # rows are y, columns x
    expect[8, 0] = 0.5  # the box covers x in [0, 0.5]: 2 of 4 sub-columns
    np.testing.assert_allclose(r.occupied, expect)
    grown = field_raster(FIELD, 0.5, 1.0, samples=4)  # the box grown to [3.5, 6.5] (mitre: square corners)
    assert grown.occupied[3, 4] == 0.5 and grown.occupied[3, 3] == 0.25 and grown.occupied[4:6, 4:6].min() == 1


def _view(cells: int, steering: bool, kind: str = "raster", rays: int = 8, reach: float = 4.0) -> MapView:
    spec = MapSpec(kind, cells, 1.0, rays=rays, reach=reach).resolved(1.0, 5.0)
    return MapView(spec, field_raster(FIELD, 0.0, 1.0, 4), steering)


def _obs(pos: list[tuple[float, float]], heading: list[float] | None = None) -> torch.Tensor:
    p = torch.tensor(pos, dtype=torch.float32)
    cols = [p / 10.0 * 2 - 1]
    if heading is not None:
        h = torch.tensor(heading)
        cols.append(torch.stack([h.cos(), h.sin()], -1))
    return torch.cat(cols + [torch.zeros(len(pos), 3)], -1)


def test_view_reads_cell_centres_and_beyond_the_field() -> None:
    v = _view(2, steering=False)
    # at (5, 5) the 2 x 2 view's points are (4.5, 4.5), (5.5, 4.5), (4.5, 5.5), (5.5, 5.5): inside the box
    # at (1, 1): the corner cells, free; at (0, 0): three points beyond the field, (0.5, 0.5) a free centre
    out = v.view(_obs([(5.0, 5.0), (1.0, 1.0), (0.0, 0.0)]))
    np.testing.assert_allclose(out.numpy(), [[1, 1, 1, 1], [0, 0, 0, 0], [1, 1, 1, 0]], atol=1e-6)
    # between cell centres: bilinear (0.5 m left of the box's left column centre: half occupied)
    assert abs(float(v.view(_obs([(4.5, 5.0)]))[0, 0]) - 0.5) < 1e-6  # the point (4.0, 4.5)


def test_view_turns_with_the_heading() -> None:
    """A robot at (5, 2.5) facing +y sees the box ahead (3 cells on: its view's far column), facing -y not."""
    v = _view(8, steering=True)
    up, down = v.view(_obs([(5.0, 2.5), (5.0, 2.5)], [math.pi / 2, -math.pi / 2])).reshape(2, 8, 8)
    assert float(up[3:5, 6].min()) == pytest.approx(1.0)  # ahead (columns: behind -> ahead) at 2.0-3.0 m
    assert float(down[3:5, 4:6].max()) == pytest.approx(0.0, abs=1e-6)  # ahead of it: y = 2, 1 (free)
    fixed = _view(8, steering=False).view(_obs([(5.0, 2.5)])).reshape(8, 8)
    assert float(fixed[6, 3:5].min()) == pytest.approx(1.0)  # world-aligned: rows are y


def test_map_rays_by_hand() -> None:
    """From (2, 5): the box (x 4-6) is 2 m ahead along +x; the wall 2 m behind; +y clear for 4 m (the reach)."""
    v = _view(1, steering=False, kind="rays", rays=4, reach=4.0)
    out = v.view(_obs([(2.0, 5.0)]))[0]
    # +x: the box's edge 2 m on (clearance 1.5 at x = 2, then 0.5 at the cell centre 3.5, 0 at 4.0); -x: the
    # field's edge 2 m on, up to half a cell beyond (the raster's edge); +y, -y: clear to the 4 m reach
    assert out[0] == pytest.approx(2.0 / 4, abs=1e-6) and 2.0 / 4 <= out[2] <= 2.5 / 4
    assert out[1] == out[3] == 1.0
    head = _view(1, steering=True, kind="rays", rays=4, reach=4.0).view(_obs([(2.0, 5.0)], [math.pi / 2]))[0]
    np.testing.assert_allclose(head.numpy(), out.roll(-1).numpy(), atol=1e-6)  # facing +y: ray 3 along +x


def test_map_rays_close_gaps_narrower_than_the_robot() -> None:
    """A 0.5-radius robot's ray toward a 0.6 m gap between two boxes stops at the grown boxes (2.5 m on); through
    a 3 m gap it passes to its 8 m reach. (Sphere tracing stalls in gaps only a little wider than the robot:
    there it stops short, never beyond.)"""
    obs = _obs([(2.0, 5.0)])
    spec = MapSpec("rays", cell_size=0.25, samples=4, rays=4, reach=8.0).resolved(1.0, 4.0)
    for gap, expect in ((0.6, 2.5 / 8), (3.0, 1.0)):
        lo, hi = 5.0 - gap / 2, 5.0 + gap / 2
        field = Field.rectangle(10.0, 10.0, [(5.0, 0.0, 1.0, lo), (5.0, hi, 1.0, 10.0 - hi)], name=f"gap{gap}")
        out = MapView(spec, field_raster(field, 0.5, 0.25, 4), False).view(obs)[0]
        assert abs(float(out[0]) - expect) < 0.02, (gap, out)
        # -x: the field's edge (the centre may reach it: contain_body=False), up to half a cell beyond
        assert 2.0 / 8 - 1e-6 <= float(out[2]) <= 2.125 / 8 + 1e-6


def test_more_trace_steps_carry_a_ray_through_a_gate() -> None:
    """Toward a 1.6 m gap in a 1 m thick wall (0.6 m wider than the 0.5-radius robot) 12 sphere-tracing steps
    stall inside the gap (3.83 m on: the clearance there is at most 0.3 m), 24 pass it to the 8 m reach; the
    numpy twin (what an exported policy runs) traces as many steps as its spec records, 12 when it has none."""
    obs = _obs([(2.0, 5.0)])
    field = Field.rectangle(10.0, 10.0, [(5.0, 0.0, 1.0, 4.2), (5.0, 5.8, 1.0, 4.2)], name="gate")
    raster = field_raster(field, 0.5, 0.25, 4)
    fm = FieldMap(raster.occupied, raster.clearance, 0.25, 10.0, 10.0)
    for steps, expect in ((12, 3.83), (24, 8.0)):
        spec = MapSpec("rays", cell_size=0.25, samples=4, rays=4, reach=8.0, trace_steps=steps).resolved(1.0, 4.0)
        assert spec["trace_steps"] == steps
        out = MapView(spec, raster, False).view(obs)[0]
        assert abs(float(out[0]) * 8 - expect) < 0.02, (steps, out)
        np.testing.assert_allclose(map_view(obs.numpy(), fm, spec, False), out[None].numpy(), atol=1e-5)
    old = {k: v for k, v in spec.items() if k != "trace_steps"}  # a spec exported before the key existed
    assert abs(float(map_view(obs.numpy(), fm, old, False)[0, 0]) * 8 - 3.83) < 0.02
    with pytest.raises(ValueError, match="trace_steps"):
        MapSpec("rays", trace_steps=0)


@pytest.mark.parametrize("kind", ["raster", "rays"])
@pytest.mark.parametrize("steering", [False, True])
def test_numpy_twin_equals_the_torch_view(steering: bool, kind: str) -> None:
    g = torch.Generator().manual_seed(0)
    pos = (torch.rand(500, 2, generator=g) * 12 - 1).tolist()  # some beyond the field
    obs = _obs(pos, (torch.rand(500, generator=g) * 7).tolist() if steering else None)
    v = _view(6, steering, kind=kind, rays=12, reach=6.0)
    fm = FieldMap(v.raster.occupied, v.raster.clearance, 1.0, 10.0, 10.0)  # as the runtime loads it
    np.testing.assert_allclose(map_view(obs.numpy(), fm, v.spec, steering), v.view(obs).numpy(), atol=1e-5)


def test_env_appends_the_view_and_keeps_the_rest() -> None:
    layout = "conf/fields/farmyard.geojson"
    kw = dict(KW, robot_radius=0.5, step_length=1.0, lidar_range=20.0, min_target_distance=10.0, dynamic=True)
    plain = FieldEnv(num_envs=32, layout=layout, seed=3, **kw)
    mapped = FieldEnv(num_envs=32, layout=layout, seed=3, map_observation={"kind": "raster", "cells": 8}, **kw)
    assert mapped.obs_dim == plain.obs_dim + 64
    a, b = plain.reset(), mapped.reset()
    g = torch.Generator().manual_seed(1)
    for _ in range(20):
        assert torch.equal(a["observation"], b["observation"][:, : plain.obs_dim])
        expect = mapped.map_view.view(b["observation"][:, : plain.obs_dim])
        assert torch.equal(b["observation"][:, plain.obs_dim :], expect)
        act = torch.rand(32, 2, generator=g) * 2 - 1
        a["action"], b["action"] = act, act.clone()
        a = plain.step_and_maybe_reset(a)[1]
        b = mapped.step_and_maybe_reset(b)[1]


def test_generated_fields_each_slot_its_own_map() -> None:
    kw = dict(KW, robot_radius=0.5, lidar_range=20.0, min_target_distance=10.0)
    spec = {"generator": "fields", "num_obstacles": 320, "field_slots": 4}
    env = GeneratedFieldEnv(num_envs=8, random_layout=spec, map_observation={"kind": "raster", "cells": 8}, **kw)
    td = env.reset()
    assert td["observation"].shape == (8, env.obs_dim) and env.obs_dim == 5 + 2 * 16 + 64
    for f, (a, b) in enumerate(env.slot_bounds):
        slot = env._slots[f]
        base = td["observation"][a:b, : env.obs_dim - 64]
        assert torch.equal(td["observation"][a:b, -64:], slot.map_view.view(base))


def test_rectangle_fields_drawn_per_robot_are_refused() -> None:
    with pytest.raises(ValueError, match="map_observation needs a fixed field"):
        FieldEnv(num_envs=2, layout="random", map_observation={"kind": "raster"}, **KW)
    with pytest.raises(ValueError, match="kind must be one of"):
        MapSpec("edges")


def test_export_and_runtime_build_the_same_observation(tmp_path) -> None:
    """A tiny map-conditioned run on the farmyard field, exported with its raster: the runtime's observation
    (numpy) equals the env's, and its actions the exported network's on that observation."""
    pytest.importorskip("onnxruntime")
    from rsac_rl.cli.export import main as export_main
    from rsac_rl.deploy.runtime import OnnxPolicy, displacement, observation

    run = tmp_path / "run"
    over = tiny(collector__total_frames=128, algo__expert_pretrain="false", eval__episodes=1, eval__max_steps=20)
    field = "conf/fields/farmyard.geojson"
    args = [f"env.layout={Path(field).resolve()}", "env.start=random"]
    args += ["env.target=random", "env.robot_radius=0.5", "env.step_length=1.0", "env.goal_radius=1.0"]
    args += ["env.lidar_range=20.0", "env.min_target_distance=10.0", "env.map_observation.kind=raster"]
    args += ["env.map_observation.cells=8", "eval.targets=[random]"]
    p = run_cli("rsac-train", run, *over, *args, cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-3000:]
    onnx_path = tmp_path / "policy.onnx"
    assert export_main([f"checkpoint={run}/checkpoints/last.pt", f"out={onnx_path}", f"map={field}"]) == 0
    policy = OnnxPolicy(onnx_path, map=f"{onnx_path}.map.npz")
    assert policy.constants["map_observation"] == {"kind": "raster", "cells": 8, "cell_size": 2.0}
    env = FieldEnv(num_envs=16, layout=field, seed=5, robot_radius=0.5, step_length=1.0, goal_radius=1.0,
                   lidar_range=20.0, start="random", target="random", min_target_distance=10.0,
                   map_observation={"kind": "raster", "cells": 8})  # fmt: skip
    td = env.reset()
    fm = load_map(f"{onnx_path}.map.npz")
    geom = dict(width=fm.width, height=fm.height, lidar_range=20.0, step_length=1.0)
    lidar = env._s["lidar"].numpy()
    obs = policy.with_map(observation(td["position"].numpy(), td["target"].numpy(), lidar, **geom))
    np.testing.assert_allclose(obs, td["observation"].numpy(), atol=1e-5)
    moves = policy.act(td["position"].numpy(), td["target"].numpy(), lidar)
    np.testing.assert_allclose(moves, displacement(policy(obs), 1.0), atol=1e-5)
    with pytest.raises(ValueError, match="observes its field's map"):
        OnnxPolicy(onnx_path)
