"""Field generators (rsac_rl.envs.generators): today's ``rects`` unchanged, determinism, own seed streams,
obstacle counts, touching / overlapping / L-U shapes, keep_free, the config key, and the planner and the
expert on them (no route through a seam between touching rectangles; the expert reaches its targets)."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest
import torch
from smoke import run_cli

from rsac_rl.configs import RandomLayoutConfig
from rsac_rl.envs import GENERATORS, FieldEnv, RandomLayoutSpec, random_layout
from rsac_rl.envs.generators import generate, l_shape, u_shape
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.fields.generators import FIELD_GENERATORS
from rsac_rl.planning import plan_batch, shortest_path
from rsac_rl.planning.expert import EnvBoundExpert

NEW = ("touching", "overlapping", "compound")
SEEDS = range(40)


def _edge_touch(a: tuple, b: tuple, tol: float = 1e-6) -> bool:
    """``a`` and ``b`` share a piece of edge of positive length (their sides meet within ``tol``)."""
    for ax in (0, 1):
        o = 1 - ax
        meet = abs(a[ax] + a[2 + ax] - b[ax]) <= tol or abs(b[ax] + b[2 + ax] - a[ax]) <= tol
        shared = min(a[o] + a[2 + o], b[o] + b[2 + o]) - max(a[o], b[o])
        if meet and shared > tol:
            return True
    return False


def _overlap_area(a: tuple, b: tuple) -> float:
    dx = min(a[0] + a[2], b[0] + b[2]) - max(a[0], b[0])
    dy = min(a[1] + a[3], b[1] + b[3]) - max(a[1], b[1])
    return max(dx, 0.0) * max(dy, 0.0)


def _components(obs: tuple) -> list[list[tuple]]:
    """Groups of rectangles joined by touching or overlapping."""
    parent = list(range(len(obs)))

    def root(i: int) -> int:
        while parent[i] != i:
            i = parent[i]
        return i

    for i, j in itertools.combinations(range(len(obs)), 2):
        if _edge_touch(obs[i], obs[j]) or _overlap_area(obs[i], obs[j]) > 0:
            parent[root(i)] = root(j)
    groups: dict[int, list[tuple]] = {}
    for i, o in enumerate(obs):
        groups.setdefault(root(i), []).append(o)
    return list(groups.values())


def _shape(rects: list[tuple]) -> str:
    """``"L"`` / ``"U"`` when the free part of the group's bounding box is one rectangle touching two adjacent
    sides / one side of the box (rasterised at the 1/8 grid's cell centres), else ``"other"``."""
    x0, y0 = min(r[0] for r in rects), min(r[1] for r in rects)
    x1, y1 = max(r[0] + r[2] for r in rects), max(r[1] + r[3] for r in rects)
    q = 0.125
    xs = x0 + (torch.arange(round((x1 - x0) / q), dtype=torch.float64) + 0.5) * q
    ys = y0 + (torch.arange(round((y1 - y0) / q), dtype=torch.float64) + 0.5) * q
    X, Y = torch.meshgrid(xs, ys, indexing="ij")
    filled = torch.zeros_like(X, dtype=torch.bool)
    for x, y, w, h in rects:
        filled |= (X > x) & (X < x + w) & (Y > y) & (Y < y + h)
    free = ~filled
    if not free.any():
        return "other"
    ix, iy = free.any(1).nonzero().squeeze(-1), free.any(0).nonzero().squeeze(-1)
    if not free[ix[0] : ix[-1] + 1, iy[0] : iy[-1] + 1].all() or int(free.sum()) != len(ix) * len(iy):
        return "other"  # the free part is not one rectangle
    sides = [int(ix[0]) == 0, int(ix[-1]) == X.shape[0] - 1, int(iy[0]) == 0, int(iy[-1]) == X.shape[1] - 1]
    if sum(sides) == 2 and sides[0] != sides[1]:
        return "L"
    return "U" if sum(sides) == 1 else "other"


def test_default_generator_is_todays_rects():
    """The default spec (and ``generator="rects"``) draws exactly the fields it drew before generators existed."""
    assert RandomLayoutSpec().generator == "rects"
    assert random_layout(0).obstacles == (
        (221.742, 466.171, 117.305, 93.704),
        (91.437, 175.131, 88.052, 101.203),
        (234.441, 96.189, 82.321, 55.941),
        (259.247, 226.584, 61.974, 85.971),
        (354.695, 432.866, 66.655, 48.489),
        (60.471, 266.639, 48.933, 90.907),
        (322.94, 354.447, 50.342, 80.242),
        (407.308, 346.516, 97.084, 50.489),
    )
    assert random_layout(7, RandomLayoutSpec(generator="rects")).obstacles[:2] == (
        (469.716, 358.137, 55.144, 54.632),
        (143.517, 277.244, 113.028, 105.559),
    )
    spec = RandomLayoutSpec(num_obstacles=5, min_size=20.0, max_size=60.0, keep_free=((0.0, 0.0), (500.0, 500.0)))
    assert random_layout(42, spec).obstacles == (
        (71.392, 30.364, 22.326, 22.516),
        (533.932, 520.964, 41.047, 39.071),
        (90.566, 215.721, 23.342, 25.306),
        (206.246, 333.888, 53.701, 54.82),
        (359.377, 241.357, 23.524, 48.047),
    )
    assert random_layout(3).name == "random:3"


@pytest.mark.parametrize("gen", NEW)
def test_deterministic_and_own_seed_stream(gen):
    spec = RandomLayoutSpec(generator=gen)
    for s in (0, 1, 12345, 1_000_000):
        lay = random_layout(s, spec)
        assert lay.obstacles == random_layout.__wrapped__(s, spec).obstacles == generate(gen, s, spec)
        assert lay.name == f"{gen}:{s}"
        assert lay.obstacles != random_layout(s).obstacles  # not the rects field of the same seed
        assert lay.obstacles != random_layout(s + 1, spec).obstacles
        for other in NEW:
            if other != gen:
                assert lay.obstacles != random_layout(s, RandomLayoutSpec(generator=other)).obstacles


@pytest.mark.parametrize("gen", NEW)
def test_count_bounds_and_float32_grid(gen):
    """Exactly K rectangles inside the field for 4-16 obstacles and other size ranges, on a grid float32 holds."""
    for k, (lo, hi) in itertools.product((1, 4, 5, 16), ((30.0, 120.0), (10.0, 40.0), (60.0, 150.0))):
        spec = RandomLayoutSpec(num_obstacles=k, min_size=lo, max_size=hi, generator=gen)
        for s in range(5):
            t = random_layout(s, spec).obstacle_tensor(torch.float64)
            assert t.shape == (k, 4)
            assert (t[:, 2:] > 0).all() and (t[:, :2] >= 0).all()
            assert (t[:, 0] + t[:, 2] <= 600).all() and (t[:, 1] + t[:, 3] <= 600).all()
            assert torch.equal(t.float().double(), t) and torch.equal(t * 8, (t * 8).round())
            if gen != "compound":  # compound bars are thinner than min_size by design
                assert (t[:, 2:] >= lo).all() and (t[:, 2:] <= hi).all()
    assert random_layout(0, RandomLayoutSpec(num_obstacles=0, generator=gen)).obstacles == ()


def test_touching_shares_edges_without_overlap_and_leaves_narrow_gaps():
    spec = RandomLayoutSpec(generator="touching")
    gaps = 0
    for s in SEEDS:
        obs = random_layout(s, spec).obstacles
        for i, a in enumerate(obs):
            assert any(_edge_touch(a, b) for j, b in enumerate(obs) if j != i), (s, i)
        assert all(_overlap_area(a, b) == 0 for a, b in itertools.combinations(obs, 2)), s
        for a, b in itertools.permutations(obs, 2):  # b 2-6 units right of or above a, facing it
            for ax in (0, 1):
                o = 1 - ax
                gap = b[ax] - (a[ax] + a[2 + ax])
                facing = min(a[o] + a[2 + o], b[o] + b[2 + o]) - max(a[o], b[o]) > 0
                gaps += facing and 2.0 - 1e-9 <= gap <= 6.0 + 1e-9
    assert gaps >= len(SEEDS) // 2  # narrow gaps are common (about one field in two has some)


def test_overlapping_forms_blobs():
    spec = RandomLayoutSpec(generator="overlapping", num_obstacles=9)
    for s in SEEDS:
        obs = random_layout(s, spec).obstacles
        for i, a in enumerate(obs):
            assert any(_overlap_area(a, b) > 1.0 for j, b in enumerate(obs) if j != i), (s, i)
        assert max(len(c) for c in _components(obs)) >= 2


def test_compound_shapes_by_hand_and_in_fields():
    # an L: a 50 x 8 bar along the bottom, an 8 x 32 bar up the left side; mirrored, the corner moves
    assert l_shape(10, 20, 50, 40, 8, False, False) == [(10, 20, 50, 8), (10, 28, 8, 32)]
    assert l_shape(10, 20, 50, 40, 8, True, True) == [(10, 52, 50, 8), (52, 20, 8, 32)]
    # a U open upwards: base 60 x 10, arms 10 x 30 at x = 0 and x = 50; turned, it opens to the right
    assert u_shape(0, 0, 60, 40, 10, False, False) == [(0, 0, 60, 10), (0, 10, 10, 30), (50, 10, 10, 30)]
    assert u_shape(0, 0, 60, 40, 10, False, True) == [(0, 0, 10, 60), (10, 0, 30, 10), (10, 50, 30, 10)]
    assert _shape(l_shape(10, 20, 50, 40, 8, False, True)) == "L"
    assert _shape(u_shape(0, 0, 60, 40, 10, True, True)) == "U"
    assert _shape([(0, 0, 10, 10), (10, 0, 10, 10)]) == "other"  # a plain bar is neither
    spec = RandomLayoutSpec(generator="compound")
    seen = set()
    for s in range(20):
        obs = random_layout(s, spec).obstacles
        for group in _components(obs):
            assert len(group) in (2, 3) and all(_overlap_area(a, b) == 0 for a, b in itertools.combinations(group, 2))
            seen.add(_shape(group))
            assert _shape(group) == ("L" if len(group) == 2 else "U"), (s, group)
    assert seen == {"L", "U"}


@pytest.mark.parametrize("gen", GENERATORS)
def test_keep_free_points_stay_free(gen):
    keep = ((0.0, 0.0), (500.0, 500.0), (300.0, 300.0))
    spec = RandomLayoutSpec(generator=gen, num_obstacles=16, keep_free=keep)
    for s in SEEDS:
        for x, y, w, h in random_layout(s, spec).obstacles:
            assert not any(x - 10 < px < x + w + 10 and y - 10 < py < y + h + 10 for px, py in keep), (s, gen)
    # and through the env: a fixed start and target are kept free of every field it draws
    env = FieldEnv(num_envs=64, layout="random", start=[300, 300], target=[500, 500], random_layout={"generator": gen})
    td = env.reset()
    for p in ((300.0, 300.0), (500.0, 500.0)):
        box = td["obstacles"]
        inside = (p[0] > box[..., 0] - 10) & (p[0] < box[..., 0] + box[..., 2] + 10)
        inside &= (p[1] > box[..., 1] - 10) & (p[1] < box[..., 1] + box[..., 3] + 10)
        assert not inside.any()


def test_schema_choices_and_unknown_name(tmp_path):
    f = next(f for f in dataclasses.fields(RandomLayoutConfig) if f.name == "generator")
    assert f.metadata["choices"] == GENERATORS + FIELD_GENERATORS and f.default == "rects"
    with pytest.raises(ValueError, match="generator must be one of rects, touching"):
        RandomLayoutSpec(generator="nope")
    p = run_cli("rsac-train", tmp_path / "r", "env.random_layout.generator=nope")
    assert p.returncode != 0
    out = p.stdout + p.stderr
    assert "env.random_layout.generator='nope' is invalid" in out and "compound" in out and "Traceback" not in out


def test_planner_does_not_route_through_a_seam():
    """Two rectangles touching along x = 150 (y in [100, 200]) are one wall: the straight line up the seam is
    blocked, the path goes round a side: 2 * 50 * sqrt(2) + 100 (to the target; goal_radius 0)."""
    obs = torch.tensor([[100.0, 100.0, 50.0, 100.0], [150.0, 100.0, 50.0, 100.0]], dtype=torch.float64)
    s, t = (150.0, 50.0), (150.0, 250.0)
    expect = 100 * math.sqrt(2) + 100
    res = shortest_path(s, t, obs.tolist(), 600, 600)
    assert res.length == pytest.approx(expect, abs=1e-9)
    assert all(abs(x - 150) > 1 for x, _ in res.waypoints[1:-1])
    for dt in (torch.float64, torch.float32):
        plan = plan_batch(torch.tensor([s]), torch.tensor([t]), obs, 600, 600, dtype=dt)
        assert float(plan.length[0]) == pytest.approx(expect, rel=1e-6)
        assert abs(float(plan.next_waypoint[0, 0]) - 150) == pytest.approx(50, abs=1e-3)
    # the seam is inside the union: a point on it is no valid start
    assert not bool(plan_batch(torch.tensor([[150.0, 150.0]]), torch.tensor([t]), obs, 600, 600).ok[0])


def test_planner_blocks_every_seam_of_touching_fields():
    """On generated fields: from just before one end of each shared edge to just past its other end, straight
    along it, the planned path is longer than the straight line (when both points are free)."""
    spec = RandomLayoutSpec(generator="touching")
    starts, targets, fields, straight = [], [], [], []
    for s in range(20):
        obs = random_layout(s, spec).obstacles
        for a, b in itertools.permutations(obs, 2):
            for ax in (0, 1):
                o = 1 - ax
                if abs(a[ax] + a[2 + ax] - b[ax]) > 1e-9:
                    continue
                s0, s1 = max(a[o], b[o]), min(a[o] + a[2 + o], b[o] + b[2 + o])
                if s1 - s0 <= 0:
                    continue
                p, q = [0.0, 0.0], [0.0, 0.0]
                p[ax] = q[ax] = b[ax]
                p[o], q[o] = s0 - 0.5, s1 + 0.5
                starts.append(p), targets.append(q), fields.append(obs), straight.append(s1 - s0 + 1.0)
    plan = plan_batch(torch.tensor(starts), torch.tensor(targets), torch.tensor(fields), 600, 600)
    sl = torch.tensor(straight, dtype=torch.float64)
    assert plan.ok.sum() >= 20  # enough seams with free ends to mean something
    assert (plan.length[plan.ok] > sl[plan.ok] + 1e-6).all()


@pytest.mark.parametrize("gen", NEW)
def test_random_points_are_free_and_reachable(gen):
    env = FieldEnv(num_envs=512, layout="random", start="random", target="random", random_layout={"generator": gen})
    td = env.reset()
    box = td["obstacles"]
    for key in ("position", "target"):
        p = td[key].unsqueeze(1)
        closed = ((p >= box[..., :2]) & (p <= box[..., :2] + box[..., 2:])).all(-1)
        assert not closed.any()  # not in the union, not on an edge or a seam
    plan = plan_batch(td["position"], td["target"], box, 600, 600, goal_radius=env.goal_radius)
    assert plan.ok.float().mean() >= 0.99


@pytest.mark.parametrize(
    "gen",
    [g if g != "compound" else pytest.param(g, marks=pytest.mark.slow) for g in NEW],  # compound: ~21 s
)
def test_expert_reaches_random_targets(gen):
    """The exact expert on random start/target pairs of fields of each new generator: no collision, and
    (measured, 200 pairs, seed 3) success 1.0 on all three; 96 pairs here."""
    kw = {"layout": "random", "random_layout": {"generator": gen}}
    row = evaluate(EnvBoundExpert(clearance=5.0), kw, targets=["random"], episodes=96, seed=3)["targets"]["random"]
    assert row["collision_rate"] == 0.0
    assert row["success_rate"] >= 0.98, row
    assert row["optimality_ratio"] <= 1.05


def test_expert_leaves_a_corner_it_stands_on():
    """A state from the rects fields (seed 3 random pairs): the robot is on the clearance-5 corner
    (308.737, 311.943) of obstacle (313.737, 273.617, 106.986, 33.326) up to float32 round-off; from there the
    target is in view, so the next waypoint must be the target (it was the corner below, and back: the expert
    oscillated until its time-out in ~10 % of random pairs on rects fields)."""
    obs = torch.tensor(
        [
            [305.203, 152.43, 112.259, 60.739],
            [111.007, 263.155, 97.987, 111.993],
            [451.813, 432.2, 50.661, 51.462],
            [313.737, 273.617, 106.986, 33.326],
            [238.366, 28.989, 99.173, 99.961],
            [60.466, 470.884, 105.115, 93.873],
            [283.705, 24.38, 101.308, 89.275],
            [71.303, 294.606, 100.705, 65.24],
        ]
    )
    pos, tgt = torch.tensor([[308.73699951171875, 311.9429931640625]]), torch.tensor([[349.4431, 362.3772]])
    plan = plan_batch(pos, tgt, obs.unsqueeze(0), 600, 600, clearance=5.0, goal_radius=5.0)
    assert torch.allclose(plan.next_waypoint.float(), tgt, atol=1e-3)
