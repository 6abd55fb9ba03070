"""The eager env's fast paths (near-pair culling of the lidar and of the moving obstacles, branch-free slab
times) give the readings and moves of the all-pairs form bit for bit, on cases built to touch faces and
corners, block obstacle moves and hit obstacles."""

from __future__ import annotations

import math

import pytest
import torch

from rsac_rl.envs import FieldEnv, geometry, physics
from rsac_rl.envs.geometry import entry_time, inflate, ray_cast_table


def _crowded_state(n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """``n`` robots of the paper's field, a third of them exactly on an obstacle's face or corner, a third
    one step from one, the rest anywhere; targets next to another obstacle; displacements of length <= 5."""
    g = torch.Generator().manual_seed(seed)
    env = FieldEnv(num_envs=n, dynamic=True)
    xywh = env._s["obstacles"].clone()
    k = torch.randint(0, xywh.shape[1], (n,), generator=g)
    box = xywh[torch.arange(n), k]  # [n, 4]
    u = torch.rand(n, 2, generator=g)
    on_face = box[:, :2] + box[:, 2:] * torch.where(u < 0.5, torch.zeros_like(u), torch.ones_like(u))
    along = box[:, :2] + box[:, 2:] * torch.rand(n, 2, generator=g)
    pick = torch.rand(n, generator=g) < 0.5
    face_pt = torch.where(pick[:, None], on_face, torch.stack([on_face[:, 0], along[:, 1]], -1))
    near_pt = face_pt + (torch.rand(n, 2, generator=g) * 2 - 1) * 5
    anywhere = torch.rand(n, 2, generator=g) * 600
    third = torch.arange(n) % 3
    pos = torch.where((third == 0)[:, None], face_pt, torch.where((third == 1)[:, None], near_pt, anywhere))
    pos = pos.clamp(0, 600)
    pos[::7, 0] = 0.0  # some on the walls x = 0 and y = 0 (wall distances of zero, whose sign is kept)
    pos[3::7, 1] = 0.0
    other = xywh[torch.arange(n), (k + 1) % xywh.shape[1]]  # targets beside another obstacle
    target = (other[:, :2] - 1.5).clamp(0, 600)
    ang = torch.rand(n, generator=g) * 2 * math.pi
    disp = torch.stack([ang.cos(), ang.sin()], -1) * 5 * torch.rand(n, 1, generator=g)
    axis = torch.rand(n, generator=g) < 0.2  # some moves exactly along an axis
    disp = torch.where(axis[:, None], disp * torch.tensor([1.0, 0.0]), disp)
    return pos, target, xywh, disp


@pytest.fixture
def all_pairs(monkeypatch):
    """Run the compiled step's all-pairs branches eagerly (what ``torch.compile`` takes)."""

    def use(flag: bool) -> None:
        monkeypatch.setattr(torch.compiler, "is_compiling", lambda: flag)

    return use


@pytest.mark.parametrize("seed", [0, 1])
def test_near_pair_lidar_equals_all_pairs(seed, all_pairs):
    pos, _, xywh, _ = _crowded_state(600, seed)
    env = FieldEnv(num_envs=1, lidar_rays=16)
    boxes = inflate(xywh, 0.0)
    fast = ray_cast_table(pos, env._tables.rays, boxes, 100.0)
    chunks = [ray_cast_table(pos[i : i + 16], env._tables.rays, boxes[i : i + 16], 100.0) for i in range(0, 600, 16)]
    bits = lambda t: t.view(torch.int32)  # noqa: E731  (torch.equal calls -0.0 and 0.0 equal)
    assert torch.equal(bits(fast), bits(torch.cat(chunks)))  # 16 robots x 8 boxes: the dense form
    all_pairs(True)
    assert torch.equal(bits(fast), bits(ray_cast_table(pos, env._tables.rays, boxes, 100.0)))  # the compiled form
    assert (fast == 0).sum() > 50  # readings of zero at the walls
    assert (fast < 100).float().mean() > 0.2  # obstacles and walls in range: the test can fail


@pytest.mark.parametrize("radius", [0.0, 3.0])
def test_near_pair_obstacle_moves_equal_all_pairs(radius, all_pairs):
    pos, target, xywh, disp = _crowded_state(900, 2)
    g = physics._Geometry(600.0, 600.0, 5.0, 5.0, radius, 2.0, 100.0)
    theta = torch.rand(900, xywh.shape[1], generator=torch.Generator().manual_seed(9))
    field = torch.tensor([600.0, 600.0])
    boxes = inflate(xywh, radius)
    fast = physics._move_obstacles(pos, disp, xywh, boxes, target, theta, field, g)
    all_pairs(True)
    slow = physics._move_obstacles(pos, disp, xywh, boxes, target, theta, field, g)
    for a, b in zip(fast, slow, strict=True):
        assert torch.equal(a, b)
    t_hit, moved, _ = fast
    assert t_hit.isfinite().sum() > 20  # robots that hit an obstacle
    far = target.new_full(target.shape, 1e4)  # robot and target out of every obstacle's way
    free = physics._move_obstacles(far, disp, xywh, boxes, far, theta, field, g)[1]
    still = lambda m: int((m[..., :2] == xywh[..., :2]).all(-1).sum())  # noqa: E731
    assert still(moved) > still(free) + 20  # moves cancelled for the robot's or the target's sake
    all_pairs(False)  # the eager, culled path keeps the inputs' dtype
    double = [t.double() for t in (pos, disp, xywh, boxes, target, theta, field)]
    fast64 = physics._move_obstacles(*double[:6], double[6], g)
    assert all(t.dtype == torch.float64 for t in fast64)


def test_branch_free_slab_times_equal_the_masked_form():
    """``entry_time`` (tol=0, branch-free slabs) against the masked slab form (tol > 0 path with tol tiny
    is another formula, so the reference is written out here) on segments along faces, through corners,
    of zero and sub-AXIS_EPS length."""
    g = torch.Generator().manual_seed(4)
    box = torch.tensor([[10.0, 10.0, 20.0, 10.0]])
    pts = torch.tensor([[10.0, 15.0], [30.0, 20.0], [5.0, 10.0], [20.0, 15.0], [10.0, 10.0], [0.0, 0.0]])
    dirs = torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [-1.0, 0.0], [1e-10, 1.0], [0.0, 0.0], [3.0, -2e-10]])
    p = pts[:, None, :].expand(-1, len(dirs), -1).reshape(-1, 2)
    d = (dirs[None] * 10).expand(len(pts), -1, -1).reshape(-1, 2)
    p = torch.cat([p, torch.rand(500, 2, generator=g) * 40])
    d = torch.cat([d, (torch.rand(500, 2, generator=g) * 2 - 1) * 15])
    got = entry_time(p[:, None], d[:, None], box.expand(len(p), 1, 4))[:, 0]

    def masked(p1, d1, lo, hi):
        moving = d1.abs() > geometry.AXIS_EPS
        safe = torch.where(moving, d1, torch.ones_like(d1))
        t1, t2 = (lo - p1) / safe, (hi - p1) / safe
        inside = (p1 > lo) & (p1 < hi)
        inf = torch.full_like(t1, math.inf)
        t_lo = torch.where(moving, torch.minimum(t1, t2), torch.where(inside, -inf, inf))
        t_hi = torch.where(moving, torch.maximum(t1, t2), torch.where(inside, inf, -inf))
        return t_lo, t_hi

    lx, hx = masked(p[:, 0], d[:, 0], box[0, 0], box[0, 0] + box[0, 2])
    ly, hy = masked(p[:, 1], d[:, 1], box[0, 1], box[0, 1] + box[0, 3])
    enter = torch.maximum(lx, ly).clamp(min=0.0)
    leave = torch.minimum(hx, hy).clamp(max=1.0)
    want = torch.where(enter < leave, enter, math.inf)
    assert torch.equal(got, want)
    assert want.isfinite().sum() > 50 and (~want.isfinite()).sum() > 50


def test_episode_pool_hands_out_rows_in_order_and_keeps_leftovers():
    from rsac_rl.envs.episodes import EpisodePool

    drawn: list[int] = []
    counter = iter(range(10_000))

    def draw(m: int) -> dict[str, torch.Tensor]:
        drawn.append(m)
        return {
            "i": torch.tensor([next(counter) for _ in range(m)], dtype=torch.long),
            "x": torch.zeros(1, 2).expand(m, 2),
        }

    pool = EpisodePool(draw, size=5)
    assert pool.take(0)["i"].numel() == 0 and drawn == [0]  # nothing kept: the first real take draws exactly
    drawn.clear()
    got = [pool.take(m)["i"].tolist() for m in (3, 1, 2, 7)]
    assert got == [[0, 1, 2], [3], [4, 5], [6, 7, 8, 9, 10, 11, 12]]
    assert drawn == [3, 5, 7]  # the first take draws what it needs; refills keep the leftovers first
    pool.clear()
    assert pool.take(1)["i"].tolist() == [15]  # leftovers dropped after a re-seed
    assert drawn[-1] == 1
    with pytest.raises(ValueError):
        EpisodePool(draw, size=0)


def test_a_vector_env_reset_of_no_robot_after_seeding():
    import gymnasium
    import numpy as np

    import rsac_rl  # noqa: F401

    venv = gymnasium.make_vec("rsac_rl/AgriField-v0", num_envs=4, vectorization_mode="vector_entry_point")
    venv.reset(seed=0)
    obs, _ = venv.reset(seed=1, options={"reset_mask": np.zeros(4, dtype=bool)})
    assert obs.shape == (4, 37)


def test_a_reseeded_env_resets_to_the_same_random_episodes():
    env = FieldEnv(num_envs=4, start="random", target="random", dynamic=True, layout="random", seed=0)
    first = [env.reset()["position"].clone() for _ in range(40)]  # 160 episodes: past the first pool of 64
    env.set_seed(0)
    again = [env.reset()["position"].clone() for _ in range(40)]
    assert all(torch.equal(a, b) for a, b in zip(first, again, strict=True))
    assert len({tuple(p.flatten().tolist()) for p in first}) == 40  # and they differ from reset to reset


def test_plain_step_and_maybe_reset_gives_torchrls_tensordicts():
    """FieldEnv's lean ``step_and_maybe_reset`` against TorchRL's own (``EnvBase.step_and_maybe_reset``):
    the same keys and values under ``"next"`` and in the reset TensorDict, over resets, with extra root keys."""
    from torchrl.envs import EnvBase

    kw = dict(num_envs=16, dynamic=True, start="random", target="random", max_steps=12, seed=4)
    envs = [FieldEnv(**kw), FieldEnv(**kw)]
    tds = [env.reset() for env in envs]
    g = torch.Generator().manual_seed(0)
    finished = 0
    for _ in range(30):
        action = torch.rand(16, 2, generator=g) * 2 - 1
        for td in tds:
            td["action"], td["policy_extra"] = action.clone(), action.sum(-1, keepdim=True)
        lean, tds[0] = envs[0].step_and_maybe_reset(tds[0])
        ref, tds[1] = EnvBase.step_and_maybe_reset(envs[1], tds[1])
        for a, b in ((lean, ref), (tds[0], tds[1])):
            assert set(a.keys(True, True)) == set(b.keys(True, True))
            for k in b.keys(True, True):
                assert torch.equal(a[k], b[k]), k
        finished += int(lean["next", "done"].sum())
    assert finished >= 16  # every robot was reset at least once (max_steps 12)


@pytest.mark.slow  # an AOTInductor build and a torch.compile from a cold cache (~90 s): make test-slow
def test_the_aot_compiled_step_gives_torch_compiles_numbers_and_falls_back(monkeypatch):
    """``FieldEnv(compile=True)`` steps through an AOTInductor package (rsac_rl.envs.aot.batched_step): the same
    bits as ``torch.compile(env_step, options=COMPILE_OPTIONS)``; if AOTInductor fails, torch.compile is used."""
    from rsac_rl.envs import field_env
    from rsac_rl.envs.step import COMPILE_OPTIONS, OUTPUT_KEYS, STATE_KEYS, env_step

    env = FieldEnv(num_envs=32, dynamic=True, start="random", target="random", compile=True, seed=2)
    env.reset()
    reference = torch.compile(env_step, fullgraph=True, dynamic=False, options=COMPILE_OPTIONS)
    g = torch.Generator().manual_seed(1)
    state = env._s
    for _ in range(5):
        action, theta = torch.rand(32, 2, generator=g) * 2 - 1, torch.rand(32, 8, generator=g)
        (a_new, a_out), (b_new, b_out) = (
            f(state, action, theta, env._tables, env._cfg) for f in (env._step_fn, reference)
        )
        for k in STATE_KEYS:
            assert torch.equal(a_new[k], b_new[k]), k
        for k in OUTPUT_KEYS:
            assert torch.equal(a_out[k], b_out[k]), k
        state = a_new

    def broken(*a, **k):
        raise RuntimeError("no C++ compiler")

    monkeypatch.setattr(field_env, "batched_step", broken)
    fallback = FieldEnv(num_envs=4, compile=True)
    assert fallback.compiled and getattr(fallback._step_fn, "_torchdynamo_orig_callable", None) is env_step
    td = fallback.reset()
    td["action"] = torch.zeros(4, 2)
    assert fallback.step(td)["next", "observation"].shape == (4, 37)


def _lean_matches_env_step(env: FieldEnv, state: dict, action: torch.Tensor, theta: torch.Tensor | None) -> None:
    """One step of ``lean_step`` and of ``env_step`` from the same one-robot state: the same bits everywhere
    (float32 compared as int32 patterns, so -0.0 and 0.0 differ)."""
    import numpy as np

    from rsac_rl.envs.lean_step import LeanConsts, LeanState, lean_step, obstacle_trig
    from rsac_rl.envs.step import STATE_KEYS, env_step

    new_t, out_t = env_step(state, action, theta, env._tables, env._cfg)
    discrete = env.action_mode == "discrete"
    a = int(action[0]) if discrete else action[0].numpy()
    trig = None if theta is None else obstacle_trig(theta)
    new_l, obs, reward, term, trunc = lean_step(
        LeanState.from_torch(state), a, trig, LeanConsts.from_env(env), discrete
    )
    bits = lambda x: torch.as_tensor(np.asarray(x)).view(torch.int32)  # noqa: E731
    assert torch.equal(bits(obs), out_t["observation"][0].view(torch.int32))
    assert torch.equal(bits(np.float32(reward)).reshape(1), out_t["reward"][0].view(torch.int32))
    assert (term, trunc) == (out_t["terminated"].item(), out_t["truncated"].item())
    back = new_l.to_torch(new_t["layout_seed"])
    for k in STATE_KEYS:
        x, y = back[k], new_t[k]
        assert x.dtype == y.dtype and torch.equal(*((x, y) if x.dtype != torch.float32 else (bits(x), bits(y)))), k


@pytest.mark.parametrize("dynamic", [False, True])
@pytest.mark.parametrize("radius", [0.0, 3.0])
def test_the_numpy_one_robot_step_gives_env_steps_bits_on_faces_corners_and_walls(dynamic, radius):
    """``rsac_rl.envs.lean_step`` (the gym env's default step) against ``env_step`` for one robot, on robots on
    obstacle faces and corners, on walls and in the field's corners (lidar readings of -0.0 and 0.0 among
    them), moves along axes and beyond the action box."""
    env = FieldEnv(num_envs=1, dynamic=dynamic, robot_radius=radius, start="random", target="random")
    env.reset()
    pos, target, xywh, disp = _crowded_state(150, int(dynamic) + 2 * int(radius > 0))
    pos[:4] = torch.tensor([[0.0, 0.0], [0.0, 600.0], [600.0, 0.0], [600.0, 600.0]])
    g = torch.Generator().manual_seed(0)
    for i in range(150):
        s = dict(env._s, position=pos[i : i + 1], target=target[i : i + 1])
        if dynamic:
            s["obstacles"] = xywh[i : i + 1]
        s["dist"] = (s["target"] - s["position"]).norm(dim=-1)
        s["lidar"] = torch.rand(1, env.lidar_rays, generator=g) * 100
        theta = torch.rand(1, env.num_obstacles, generator=g) if dynamic else None
        _lean_matches_env_step(env, s, disp[i : i + 1] / 5 * (1.5 if i % 4 == 0 else 1.0), theta)


def test_the_numpy_one_robot_step_on_touching_obstacles_and_other_ray_counts():
    """Obstacles against the walls and against each other, robots at all their corners and face midpoints,
    12 headings each (and none), 7 / 16 / 32 rays, static and moving, continuous and discrete."""
    from rsac_rl.envs.layouts import Layout

    boxes = ((0.0, 100.0, 50.0, 50.0), (50.0, 100.0, 40.0, 30.0), (560.0, 0.0, 40.0, 60.0), (300.0, 300.0, 20.0, 20.0))
    boxes += ((320.0, 320.0, 20.0, 20.0), (200.0, 570.0, 30.0, 30.0), (230.0, 570.0, 30.0, 30.0))
    layout = Layout(600.0, 600.0, boxes, "touching")
    pts = sorted({(x + fx * w, y + fy * h) for x, y, w, h in boxes for fx in (0, 0.5, 1) for fy in (0, 0.5, 1)})
    g = torch.Generator().manual_seed(1)
    for dynamic, rays, action in ((False, 16, "continuous"), (True, 7, "continuous"), (True, 32, "discrete")):
        env = FieldEnv(num_envs=1, layout=layout, dynamic=dynamic, lidar_rays=rays, action=action, target=(450, 450))
        env.reset()
        for k, (px, py) in enumerate(pts):
            s = dict(env._s, position=torch.tensor([[px, py]]))
            s["dist"] = (s["target"] - s["position"]).norm(dim=-1)
            ang = torch.tensor(k * math.pi / 6)
            a = torch.tensor([k % 8]) if action == "discrete" else torch.stack([ang.cos(), ang.sin()]).view(1, 2)
            theta = torch.rand(1, len(boxes), generator=g) if dynamic else None
            _lean_matches_env_step(env, s, a * (k % 5 != 0) if action != "discrete" else a, theta)
