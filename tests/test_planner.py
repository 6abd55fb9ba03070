"""The exact planner (rsac_rl.planning): paper lengths, an independent reference, edge cases, the CLI."""

from __future__ import annotations

import json
import math
import random
import subprocess
import sys
import time
from fractions import Fraction
from pathlib import Path

import networkx as nx
import pytest
import torch

from rsac_rl import paper
from rsac_rl.cli.plan import main
from rsac_rl.envs.layouts import Layout, paper_layout, random_layout
from rsac_rl.planning import BatchPlan, PlanResult, blocked_reason, plan_batch, shortest_path

W = H = 600.0
PAPER_OBS = [list(map(float, o)) for o in paper.OBSTACLES]
RING = [  # four rectangles enclosing (300, 300)
    (250.0, 250.0, 100.0, 20.0),
    (250.0, 330.0, 100.0, 20.0),
    (250.0, 270.0, 20.0, 60.0),
    (330.0, 270.0, 20.0, 60.0),
]


# ---------------------------------------------------------------- an independent reference planner
# Exact rational arithmetic (layouts have 3 decimals), Liang-Barsky clipping of each segment against
# each closed box and a midpoint test on the clipped piece; networkx Dijkstra over the full graph.


def _q(v: float) -> Fraction:
    return Fraction(repr(float(v)))


def _grown(obstacles, grow: float) -> list[tuple[Fraction, Fraction, Fraction, Fraction]]:
    g = _q(grow)
    return [(_q(x) - g, _q(y) - g, _q(x) + _q(w) + g, _q(y) + _q(h) + g) for x, y, w, h in obstacles]


def _enters(p, q, box) -> bool:
    """Whether segment p-q has a point strictly inside the open box (exact, Fractions)."""
    x0, y0, x1, y1 = box
    if max(p[0], q[0]) <= x0 or min(p[0], q[0]) >= x1 or max(p[1], q[1]) <= y0 or min(p[1], q[1]) >= y1:
        return False
    dx, dy = q[0] - p[0], q[1] - p[1]
    t0, t1 = Fraction(0), Fraction(1)
    for pk, qk in ((-dx, p[0] - x0), (dx, x1 - p[0]), (-dy, p[1] - y0), (dy, y1 - p[1])):
        if pk == 0:
            if qk < 0:
                return False
        elif pk < 0:
            t0 = max(t0, qk / pk)
        else:
            t1 = min(t1, qk / pk)
    if t0 >= t1:
        return False  # misses the closed box or touches it in one point
    tm = (t0 + t1) / 2  # the clipped piece lies on the boundary iff its midpoint does (convexity)
    mx, my = p[0] + tm * dx, p[1] + tm * dy
    return x0 < mx < x1 and y0 < my < y1


def _along_seam(p, q, boxes) -> bool:
    """Whether an axis-parallel segment runs, for a positive length, inside the union of the boxes
    along an edge two of them share (then it is in neither open interior but inside the wall)."""
    for a in (0, 1):  # a: the coordinate that varies
        o = 1 - a
        if p[o] != q[o] or p[a] == q[a]:
            continue
        line, lo, hi = p[o], min(p[a], q[a]), max(p[a], q[a])
        cuts = sorted({lo, hi} | {v for b in boxes for v in (b[a], b[a + 2]) if lo < v < hi})
        for u, v in zip(cuts[:-1], cuts[1:], strict=True):
            mid = (u + v) / 2
            near = [b for b in boxes if b[a] < mid < b[a + 2]]
            if any(b[o] <= line < b[o + 2] for b in near) and any(b[o] < line <= b[o + 2] for b in near):
                return True
    return False


def _inside(pt, boxes) -> bool:
    """Whether a point is in the interior of the union of closed boxes: all four quadrants around it
    are covered."""
    for sx in (1, -1):
        for sy in (1, -1):
            if not any(
                (b[0] <= pt[0] < b[2] if sx > 0 else b[0] < pt[0] <= b[2])
                and (b[1] <= pt[1] < b[3] if sy > 0 else b[1] < pt[1] <= b[3])
                for b in boxes
            ):
                return False
    return True


def _near(fp, fq, fbox, eps=1e-6) -> bool:
    """Float prefilter: the segment's bounding box meets the box's (with a margin)."""
    return not (
        max(fp[0], fq[0]) < fbox[0] - eps
        or min(fp[0], fq[0]) > fbox[2] + eps
        or max(fp[1], fq[1]) < fbox[1] - eps
        or min(fp[1], fq[1]) > fbox[3] + eps
    )


def _blocked(p, q, boxes, fp, fq, fboxes) -> bool:
    near = [b for b, fb in zip(boxes, fboxes, strict=True) if _near(fp, fq, fb)]
    return any(_enters(p, q, box) for box in near) or ((p[0] == q[0] or p[1] == q[1]) and _along_seam(p, q, near))


def _floats(seq) -> list[tuple[float, ...]]:
    return [tuple(float(v) for v in item) for item in seq]


def reference_length(start, target, obstacles, width=W, height=H, grow=0.0) -> float:
    boxes = _grown(obstacles, grow)
    s, t = (_q(start[0]), _q(start[1])), (_q(target[0]), _q(target[1]))
    wq, hq = _q(width), _q(height)

    def free(pt) -> bool:
        return 0 <= pt[0] <= wq and 0 <= pt[1] <= hq and not _inside(pt, boxes)

    if not (free(s) and free(t)):
        return math.inf
    nodes = [s, t] + [c for b in boxes for c in ((b[0], b[1]), (b[2], b[1]), (b[2], b[3]), (b[0], b[3]))]
    nodes = [n for i, n in enumerate(nodes) if i < 2 or free(n)]
    fnodes, fboxes = _floats(nodes), _floats(boxes)
    g = nx.Graph()
    g.add_nodes_from(range(len(nodes)))
    for i in range(len(nodes)):
        for j in range(i + 1, len(nodes)):
            if not _blocked(nodes[i], nodes[j], boxes, fnodes[i], fnodes[j], fboxes):
                g.add_edge(i, j, weight=math.dist(fnodes[i], fnodes[j]))
    try:
        return nx.dijkstra_path_length(g, 0, 1)
    except nx.NetworkXNoPath:
        return math.inf


def _path_is_free(waypoints, obstacles, grow=0.0, tol=1e-6) -> bool:
    """Dense sampling (every 0.1 units) and the exact segment test along a polyline.

    Both allow the planner's round-off tolerance: obstacles are shrunk by ``tol`` first.
    """
    if not obstacles:
        return True
    grown = _grown(obstacles, grow)
    exact = [(x0 + tol, y0 + tol, x1 - tol, y1 - tol) for x0, y0, x1, y1 in grown]
    b = torch.tensor([[float(v) for v in box] for box in exact], dtype=torch.float64)
    pts = []
    for a, c in zip(waypoints[:-1], waypoints[1:], strict=True):
        n = max(2, int(math.dist(a, c) / 0.1))
        ts = torch.linspace(0, 1, n, dtype=torch.float64).unsqueeze(-1)
        a_, c_ = torch.tensor(a, dtype=torch.float64), torch.tensor(c, dtype=torch.float64)
        pts.append(a_ + ts * (c_ - a_))
        pa, pc = (_q(a[0]), _q(a[1])), (_q(c[0]), _q(c[1]))
        if any(_enters(pa, pc, box) for box in exact if _near(a, c, _floats([box])[0])):
            return False
        if _along_seam(pa, pc, grown):
            return False
    p = torch.cat(pts).unsqueeze(1)  # [N, 1, 2]
    inside = ((p > b[:, :2]) & (p < b[:, 2:])).all(-1)
    return not bool(inside.any())


def _polyline_length(waypoints) -> float:
    return sum(math.dist(a, b) for a, b in zip(waypoints[:-1], waypoints[1:], strict=True))


def _random_free_point(rng: random.Random, obstacles, grow: float) -> tuple[float, float]:
    boxes = _grown(obstacles, grow)
    while True:
        pt = (round(rng.uniform(0, W), 3), round(rng.uniform(0, H), 3))
        if not _inside((_q(pt[0]), _q(pt[1])), boxes):
            return pt


# ---------------------------------------------------------------- paper numbers


@pytest.mark.parametrize("target", paper.TARGETS)
def test_paper_optimal_lengths(target):
    res = shortest_path((0, 0), target, PAPER_OBS, W, H)
    assert res.ok
    assert res.length == pytest.approx(paper.OPTIMAL_LENGTH[paper.target_key(target)], abs=0.01)
    assert res.waypoints[0] == (0.0, 0.0) and res.waypoints[-1] == tuple(map(float, target))
    assert _polyline_length(res.waypoints) == pytest.approx(res.length, abs=1e-9)
    assert _path_is_free(res.waypoints, PAPER_OBS)


def test_paper_lengths_batched_and_with_clearance():
    targets = torch.tensor(paper.TARGETS, dtype=torch.float64)
    start = torch.zeros_like(targets)
    plan = plan_batch(start, targets, paper_layout().obstacle_tensor(torch.float64), W, H)
    assert isinstance(plan, BatchPlan) and plan.ok.all()
    want = torch.tensor([paper.OPTIMAL_LENGTH[paper.target_key(t)] for t in paper.TARGETS], dtype=torch.float64)
    assert torch.allclose(plan.length, want, atol=0.01)
    wide = plan_batch(start, targets, PAPER_OBS, W, H, clearance=5.0)
    ratio = wide.length / plan.length - 1
    assert ((ratio > 0.0005) & (ratio < 0.0095)).all(), ratio  # 0.1 % .. 0.9 % longer (rounded)
    for t in paper.TARGETS:
        res = shortest_path((0, 0), t, PAPER_OBS, W, H, clearance=5.0)
        assert _path_is_free(res.waypoints, PAPER_OBS, grow=5.0)


def test_copies_of_one_field_share_one_corner_graph(monkeypatch):
    """A static field's robots gathered by a mask (``obstacles[todo]``: equal copies, not an expanded view)
    are planned on one corner graph, with the lengths and waypoints of each robot planned alone."""
    import rsac_rl.planning.visgraph as visgraph

    calls = []
    real = visgraph.corner_graph
    monkeypatch.setattr(visgraph, "corner_graph", lambda bx, *a: calls.append(bx.lo.shape[0]) or real(bx, *a))
    rng = random.Random(5)
    starts = [_random_free_point(rng, PAPER_OBS, 5.0) for _ in range(300)]
    start = torch.tensor(starts, dtype=torch.float64)
    target = torch.tensor([[500.0, 500.0]] * 300, dtype=torch.float64)
    copies = torch.tensor(PAPER_OBS, dtype=torch.float64).repeat(300, 1, 1)
    plan = plan_batch(start, target, copies, W, H, clearance=5.0)
    assert calls == [1]  # one graph for 300 robots (it was one per robot and chunk)
    for i in range(0, 300, 37):
        alone = plan_batch(start[i : i + 1], target[i : i + 1], copies[i : i + 1], W, H, clearance=5.0)
        assert torch.equal(alone.length, plan.length[i : i + 1]) and torch.equal(
            alone.next_waypoint, plan.next_waypoint[i : i + 1]
        )
    calls.clear()
    other = copies.clone()
    other[7, 0, 0] += 1.0  # one robot in another field: graphs per robot again
    plan_batch(start, target, other, W, H, clearance=5.0)
    assert sum(calls) == 300


def test_float32_matches_float64():
    rng = random.Random(3)
    obs = torch.stack([random_layout(s).obstacle_tensor(torch.float64) for s in range(64)])
    pts = [(_random_free_point(rng, o.tolist(), 0), _random_free_point(rng, o.tolist(), 0)) for o in obs]
    s = torch.tensor([p[0] for p in pts], dtype=torch.float64)
    t = torch.tensor([p[1] for p in pts], dtype=torch.float64)
    a = plan_batch(s, t, obs, W, H)
    b = plan_batch(s.float(), t.float(), obs.float(), W, H, dtype=torch.float32)
    assert b.length.dtype == torch.float32
    assert torch.equal(a.ok, b.ok)
    assert torch.allclose(a.length[a.ok], b.length[b.ok].double(), atol=0.01)


# ---------------------------------------------------------------- against the reference


def test_matches_independent_reference_on_random_layouts():
    rng = random.Random(0)
    n_checked = 0
    for seed in range(52):
        obs = list(random_layout(1000 + seed).obstacles)
        grow = (0.0, 0.0, 5.0, 7.5)[seed % 4]
        s = _random_free_point(rng, obs, grow)
        t = _random_free_point(rng, obs, grow)
        want = reference_length(s, t, obs, grow=grow)
        got = shortest_path(s, t, obs, W, H, radius=grow / 2, clearance=grow / 2)
        assert got.ok == math.isfinite(want), (seed, s, t)
        if got.ok:
            assert got.length == pytest.approx(want, abs=1e-6), (seed, s, t)
            assert _polyline_length(got.waypoints) == pytest.approx(got.length, abs=1e-6)
            assert _path_is_free(got.waypoints, obs, grow=grow)
        n_checked += 1
    assert n_checked >= 50


def test_matches_reference_on_degenerate_grid_layouts():
    """Coordinates on a 10-unit grid: touching and overlapping obstacles, shared edges, aligned corners,
    obstacles past the field edge, points on edges and corners. Single and batched (padded) planners."""
    rng = random.Random(4)
    size = 200.0
    cases = []
    for _ in range(40):
        obs = []
        for _ in range(rng.randint(1, 10)):
            w, h = rng.choice([10.0, 20.0, 30.0, 60.0]), rng.choice([10.0, 20.0, 30.0, 60.0])
            obs.append((float(rng.randrange(-10, 201 - int(w), 10)), float(rng.randrange(0, 201 - int(h), 10)), w, h))
        grow = rng.choice([0.0, 0.0, 5.0])
        boxes = _grown(obs, grow)
        pts = []
        while len(pts) < 2:
            p = (float(rng.randrange(0, 201, 5)), float(rng.randrange(0, 201, 5)))
            if not _inside((_q(p[0]), _q(p[1])), boxes):
                pts.append(p)
        want = reference_length(pts[0], pts[1], obs, size, size, grow=grow)
        got = shortest_path(pts[0], pts[1], obs, size, size, radius=grow)
        assert got.ok == math.isfinite(want), (obs, pts, grow)
        if got.ok:
            assert got.length == pytest.approx(want, abs=1e-6), (obs, pts, grow)
            assert _path_is_free(got.waypoints, obs, grow=grow)
        cases.append((pts, obs, grow, want))
    for grow in (0.0, 5.0):
        sel = [c for c in cases if c[2] == grow]
        padded = torch.zeros(len(sel), 10, 4, dtype=torch.float64)
        for i, c in enumerate(sel):
            padded[i, : len(c[1])] = torch.tensor(c[1])
        s = torch.tensor([c[0][0] for c in sel], dtype=torch.float64)
        t = torch.tensor([c[0][1] for c in sel], dtype=torch.float64)
        plan = plan_batch(s, t, padded, size, size, radius=grow)
        want = torch.tensor([c[3] for c in sel], dtype=torch.float64)
        assert torch.equal(plan.ok, torch.isfinite(want))
        assert torch.allclose(plan.length[plan.ok], want[plan.ok], atol=1e-6)


def test_plan_batch_equals_shortest_path():
    rng = random.Random(1)
    seeds = list(range(200, 248))
    layouts = [list(random_layout(s).obstacles) for s in seeds]
    starts, targets = [], []
    for i, obs in enumerate(layouts):
        if i % 8 == 7:  # a few invalid starts/targets (inside an obstacle or outside the field)
            x, y, w, h = obs[0]
            starts.append((x + w / 2, y + h / 2))
            targets.append((W + 1.0, 10.0) if i % 16 == 7 else _random_free_point(rng, obs, 0))
        else:
            starts.append(_random_free_point(rng, obs, 0))
            targets.append(_random_free_point(rng, obs, 0))
    obs_t = torch.tensor(layouts, dtype=torch.float64)
    s_t, t_t = torch.tensor(starts, dtype=torch.float64), torch.tensor(targets, dtype=torch.float64)
    for radius, goal_radius in ((0.0, 0.0), (4.0, 0.0), (0.0, 15.0)):
        plan = plan_batch(s_t, t_t, obs_t, W, H, radius=radius, goal_radius=goal_radius)
        assert plan.length.shape == (len(seeds),) and plan.next_waypoint.shape == (len(seeds), 2)
        for i, obs in enumerate(layouts):
            one = shortest_path(starts[i], targets[i], obs, W, H, radius=radius, goal_radius=goal_radius)
            assert bool(plan.ok[i]) == one.ok, i
            if not one.ok:
                assert math.isinf(plan.length[i]) and plan.next_waypoint[i].tolist() == list(starts[i])
                continue
            assert float(plan.length[i]) == pytest.approx(one.length, abs=1e-6), i
            # the next waypoint starts an optimal path
            nw = tuple(plan.next_waypoint[i].tolist())
            if nw == tuple(targets[i]):
                assert one.length == pytest.approx(max(math.dist(starts[i], nw) - goal_radius, 0.0), abs=1e-6)
            else:
                rest = shortest_path(nw, targets[i], obs, W, H, radius=radius, goal_radius=goal_radius)
                assert math.dist(starts[i], nw) + rest.length == pytest.approx(one.length, abs=1e-6), i
                assert _path_is_free([starts[i], nw], obs, grow=radius)


def test_shared_obstacles_equal_per_robot_obstacles():
    rng = random.Random(2)
    obs = list(random_layout(7).obstacles)
    pts = [(_random_free_point(rng, obs, 0), _random_free_point(rng, obs, 0)) for _ in range(40)]
    s = torch.tensor([p[0] for p in pts], dtype=torch.float64)
    t = torch.tensor([p[1] for p in pts], dtype=torch.float64)
    o = torch.tensor(obs, dtype=torch.float64)
    shared = plan_batch(s, t, o, W, H)
    expanded = plan_batch(s, t, o.expand(40, -1, -1), W, H)
    per_robot = plan_batch(s, t, o.expand(40, -1, -1).clone(), W, H)
    for other in (expanded, per_robot):
        assert torch.equal(shared.ok, other.ok)
        assert torch.allclose(shared.length, other.length)


def test_chunking_does_not_change_results(monkeypatch):
    import rsac_rl.planning.visgraph as vg

    rng = random.Random(5)
    layouts = [list(random_layout(s).obstacles) for s in range(300, 320)]
    s = torch.tensor([_random_free_point(rng, o, 0) for o in layouts], dtype=torch.float64)
    t = torch.tensor([_random_free_point(rng, o, 0) for o in layouts], dtype=torch.float64)
    obs = torch.tensor(layouts, dtype=torch.float64)
    whole = plan_batch(s, t, obs, W, H)
    monkeypatch.setitem(vg._MAX_TESTS, "cpu", 1)  # one robot per chunk
    for a, b in zip(whole, plan_batch(s, t, obs, W, H), strict=True):
        assert torch.equal(a, b)


# ---------------------------------------------------------------- edge cases


def test_overlapping_obstacles():
    obs = [(100.0, 100.0, 200.0, 50.0), (250.0, 50.0, 50.0, 250.0), (120.0, 120.0, 40.0, 200.0)]
    for s, t in (
        ((50.0, 125.0), (350.0, 125.0)),
        ((0.0, 0.0), (280.0, 320.0)),
        ((200.0, 90.0), (200.0, 400.0)),
    ):
        res = shortest_path(s, t, obs, W, H)
        assert res.ok
        assert res.length == pytest.approx(reference_length(s, t, obs), abs=1e-6)
        assert _path_is_free(res.waypoints, obs)
        # no waypoint is a corner buried in another obstacle
        for p in res.waypoints:
            assert blocked_reason(p, obs, W, H) is None
    # identical and nested obstacles
    obs = [(200.0, 200.0, 100.0, 100.0), (200.0, 200.0, 100.0, 100.0), (220.0, 220.0, 10.0, 10.0)]
    res = shortest_path((150.0, 250.0), (350.0, 250.0), obs, W, H)
    assert res.length == pytest.approx(2 * math.hypot(50, 50) + 100)


def test_touching_obstacles_form_a_wall():
    # two boxes sharing an edge: the shared edge is inside the wall, not a corridor
    pair = [(200.0, 200.0, 100.0, 50.0), (200.0, 250.0, 100.0, 50.0)]
    res = shortest_path((150.0, 250.0), (350.0, 250.0), pair, W, H)
    assert res.ok and res.length == pytest.approx(2 * math.hypot(50, 50) + 100)
    assert res.length == pytest.approx(reference_length((150.0, 250.0), (350.0, 250.0), pair))
    assert "touching" in blocked_reason((250.0, 250.0), pair, W, H)
    assert blocked_reason((200.0, 250.0), pair, W, H) is None  # the end of the shared edge is on the outside
    plan = plan_batch(torch.tensor([[150.0, 250.0]]), torch.tensor([[350.0, 250.0]]), pair, W, H)
    assert float(plan.length[0]) == pytest.approx(res.length)
    # side by side, and grown boxes that touch once grown (gap 10, radius 5)
    side = [(200.0, 200.0, 50.0, 100.0), (250.0, 200.0, 50.0, 100.0)]
    res = shortest_path((250.0, 150.0), (250.0, 350.0), side, W, H)
    assert res.length == pytest.approx(2 * math.hypot(50, 50) + 100)
    gap = [(200.0, 200.0, 45.0, 100.0), (255.0, 200.0, 45.0, 100.0)]
    assert shortest_path((250.0, 150.0), (250.0, 350.0), gap, W, H, radius=4.0).length == pytest.approx(200.0)
    grown = shortest_path((250.0, 150.0), (250.0, 350.0), gap, W, H, radius=5.0)
    assert grown.ok and grown.length > 200.0 + 1.0
    # along the outside of a shared edge's line is fine
    res = shortest_path((200.0, 200.0), (300.0, 200.0), side, W, H)
    assert res.length == pytest.approx(100.0)


def test_start_and_target_on_boundaries():
    box = [(100.0, 100.0, 100.0, 100.0)]
    res = shortest_path((150.0, 200.0), (150.0, 100.0), box, W, H)  # top edge to bottom edge
    assert res.ok and res.length == pytest.approx(200.0)
    res = shortest_path((100.0, 100.0), (200.0, 200.0), box, W, H)  # corner to the opposite corner
    assert res.ok and res.length == pytest.approx(200.0)
    res = shortest_path((0.0, 150.0), (200.0, 150.0), box, W, H)  # to the far edge
    assert res.ok and res.length == pytest.approx(math.hypot(100, 50) + 100 + 50)
    res = shortest_path((150.0, 200.0), (150.0, 300.0), box, W, H)  # leaving an edge straight away
    assert res.ok and res.length == pytest.approx(100.0) and len(res.waypoints) == 2
    # along an edge, and on the field boundary
    res = shortest_path((100.0, 100.0), (200.0, 100.0), box, W, H)
    assert res.ok and res.length == pytest.approx(100.0)
    res = shortest_path((0.0, 600.0), (600.0, 0.0), box, W, H)
    assert res.ok and res.length == pytest.approx(math.hypot(600, 600))
    # obstacle touching the field boundary: no way round that side
    wall = [(290.0, -10.0, 20.0, 510.0)]
    res = shortest_path((280.0, 10.0), (320.0, 10.0), wall, W, H)
    assert res.ok and res.length == pytest.approx(2 * math.hypot(10, 490) + 20)
    plan = plan_batch(torch.tensor([[280.0, 10.0]]), torch.tensor([[320.0, 10.0]]), wall, W, H)
    assert float(plan.length[0]) == pytest.approx(res.length)
    assert plan.next_waypoint[0].tolist() == [290.0, 500.0]
    # touching the field boundary exactly leaves a zero-width lane along it (touching is allowed)
    flush = [(290.0, 0.0, 20.0, 500.0)]
    res = shortest_path((280.0, 10.0), (320.0, 10.0), flush, W, H)
    assert res.ok and res.length == pytest.approx(2 * math.hypot(10, 10) + 20)
    assert res.length == pytest.approx(reference_length((280.0, 10.0), (320.0, 10.0), flush))


def test_next_waypoint_from_a_corner_moves_on():
    # standing on a path corner (exactly, or within float32 round-off), the next waypoint is the one after
    for start in ((50.0, 80.0), (50.00002, 80.00001)):
        for dtype in (torch.float64, torch.float32):
            plan = plan_batch(torch.tensor([start]), torch.tensor([[500.0, 500.0]]), PAPER_OBS, W, H, dtype=dtype)
            assert plan.next_waypoint[0].tolist() == [330.0, 300.0]
            assert float(plan.length[0]) == pytest.approx(712.92 - math.hypot(50, 80), abs=0.01)


def test_invalid_start_or_target_is_not_ok():
    for s, t in (((60.0, 60.0), (500.0, 500.0)), ((0.0, 0.0), (60.0, 60.0)), ((-1.0, 0.0), (5.0, 5.0))):
        res = shortest_path(s, t, PAPER_OBS, W, H)
        assert res == PlanResult(math.inf, [], False)
    assert blocked_reason((60, 60), PAPER_OBS, W, H) is not None
    assert blocked_reason((50, 50), PAPER_OBS, W, H) is None  # a corner is free
    assert blocked_reason((47, 47), PAPER_OBS, W, H, radius=2, clearance=2) is not None
    assert "outside" in blocked_reason((601, 0), PAPER_OBS, W, H)
    with pytest.raises(ValueError, match="radius"):
        shortest_path((0, 0), (1, 1), PAPER_OBS, W, H, radius=-1)


def test_unreachable_target_returns_quickly():
    t0 = time.perf_counter()
    res = shortest_path((0.0, 0.0), (300.0, 300.0), RING, W, H)
    assert not res.ok and math.isinf(res.length) and res.waypoints == []
    assert math.isinf(reference_length((0.0, 0.0), (300.0, 300.0), RING))
    plan = plan_batch(
        torch.tensor([[0.0, 0.0], [300.0, 300.0], [0.0, 0.0]]),
        torch.tensor([[300.0, 300.0], [0.0, 0.0], [500.0, 500.0]]),
        RING,
        W,
        H,
    )
    assert plan.ok.tolist() == [False, False, True]
    assert math.isinf(plan.length[0]) and math.isinf(plan.length[1])
    assert plan.next_waypoint[:2].tolist() == [[0.0, 0.0], [300.0, 300.0]]
    # overlapping instead of touching rectangles enclose it too
    overlapping = [(x - 2, y - 2, w + 4, h + 4) for x, y, w, h in RING]
    assert not shortest_path((0.0, 0.0), (300.0, 300.0), overlapping, W, H).ok
    assert not bool(plan_batch(torch.zeros(1, 2), torch.tensor([[300.0, 300.0]]), overlapping, W, H).ok[0])
    # inside the ring a path exists
    assert shortest_path((290.0, 290.0), (310.0, 310.0), RING, W, H).ok
    # a gap opens it
    gap = [*RING[:3], (330.0, 270.0, 20.0, 30.0)]
    assert shortest_path((0.0, 0.0), (300.0, 300.0), gap, W, H).ok
    assert time.perf_counter() - t0 < 5.0


def test_goal_radius_shortens_a_straight_path():
    for obs in ([], PAPER_OBS):
        full = shortest_path((0.0, 0.0), (300.0, 500.0), obs, W, H)
        assert len(full.waypoints) == 2
        for r in (0.5, 25.0, 100.0):
            res = shortest_path((0.0, 0.0), (300.0, 500.0), obs, W, H, goal_radius=r)
            assert res.length == pytest.approx(full.length - r, abs=1e-9)
            plan = plan_batch(torch.zeros(1, 2), torch.tensor([[300.0, 500.0]]), obs, W, H, goal_radius=r)
            assert float(plan.length[0]) == pytest.approx(full.length - r, abs=1e-9)
            assert plan.next_waypoint[0].tolist() == [300.0, 500.0]
    # around a corner: only the last leg shrinks
    full = shortest_path((0.0, 0.0), (500.0, 500.0), PAPER_OBS, W, H)
    res = shortest_path((0.0, 0.0), (500.0, 500.0), PAPER_OBS, W, H, goal_radius=10.0)
    assert res.length == pytest.approx(full.length - 10.0, abs=1e-9)
    # already inside the goal disk
    assert shortest_path((0.0, 0.0), (3.0, 4.0), PAPER_OBS, W, H, goal_radius=5.0).length == 0.0


def test_empty_and_padded_obstacles():
    res = shortest_path((0.0, 0.0), (300.0, 400.0), [], W, H)
    assert res.ok and res.length == pytest.approx(500.0)
    plan = plan_batch(torch.zeros(2, 2), torch.tensor([[300.0, 400.0], [0.0, 0.0]]), torch.zeros(2, 0, 4), W, H)
    assert plan.length.tolist() == pytest.approx([500.0, 0.0])
    padded = torch.cat([torch.tensor(PAPER_OBS), torch.zeros(3, 4)])
    a = plan_batch(torch.zeros(7, 2), torch.tensor(paper.TARGETS, dtype=torch.float64), padded, W, H, radius=3)
    b = plan_batch(torch.zeros(7, 2), torch.tensor(paper.TARGETS, dtype=torch.float64), PAPER_OBS, W, H, radius=3)
    assert torch.allclose(a.length, b.length)


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="B, 2"):
        plan_batch(torch.zeros(3), torch.zeros(3), PAPER_OBS, W, H)
    with pytest.raises(ValueError, match="obstacles"):
        plan_batch(torch.zeros(3, 2), torch.zeros(3, 2), torch.zeros(2, 8, 4), W, H)


# ---------------------------------------------------------------- the CLI


def _run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_paper_target(capsys):
    code, out, err = _run_cli(capsys, "--target", "500", "500")
    assert code == 0 and err == ""
    data = json.loads(out)
    assert data["ok"] is True and data["length"] == pytest.approx(712.92, abs=0.01)
    assert data["waypoints"][0] == [0.0, 0.0] and data["waypoints"][-1] == [500.0, 500.0]
    assert data["layout"] == "paper" and data["start"] == [0.0, 0.0] and data["target"] == [500.0, 500.0]
    assert data["radius"] == 0.0 and data["clearance"] == 0.0
    code, out, _ = _run_cli(capsys, "--target", "500", "500", "--clearance", "5", "--goal-radius", "10")
    assert code == 0 and 700 < json.loads(out)["length"] < 712.92


def test_cli_yaml_layout_and_no_path(capsys, tmp_path: Path):
    path = tmp_path / "ring.yaml"
    Layout(W, H, tuple(RING)).to_yaml(path)
    code, out, _ = _run_cli(capsys, "--layout", str(path), "--target", "300", "300")
    data = json.loads(out)
    assert code == 1 and data["ok"] is False and data["length"] is None and data["message"]
    code, out, _ = _run_cli(capsys, "--layout", str(path), "--target", "500", "100", "--start", "10", "10")
    assert code == 0 and json.loads(out)["length"] == pytest.approx(math.hypot(490, 90))
    code, out, _ = _run_cli(capsys, "--layout", "random:5", "--target", "600", "600", "--radius", "2")
    assert code in (0, 1) and json.loads(out)["layout"] == "random:5"


@pytest.mark.parametrize(
    "argv",
    [
        ["--target", "700", "500"],  # outside the field
        ["--target", "60", "60"],  # inside an obstacle
        ["--target", "500", "500", "--start", "48", "48", "--radius", "5"],  # inside a grown obstacle
        ["--target", "500", "500", "--layout", "/does/not/exist.yaml"],
        ["--target", "500", "500", "--radius", "-1"],
        ["--target", "500", "500", "--goal-radius", "nan"],
        ["--target", "500", "500", "--layout", "random:x"],
    ],
)
def test_cli_bad_arguments(capsys, argv):
    code, out, err = _run_cli(capsys, *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and err.startswith("[rsac_rl] ERROR: rsac-plan:")


def test_cli_argparse_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--target", "1"])
    assert e.value.code == 2
    with pytest.raises(SystemExit) as e:
        main([])
    assert e.value.code == 2


def test_cli_console_script():
    script = Path(sys.executable).with_name("rsac-plan")
    cmd = [str(script)] if script.exists() else [sys.executable, "-m", "rsac_rl.cli.plan"]
    proc = subprocess.run([*cmd, "--target", "600", "100"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["ok"] and data["length"] == pytest.approx(608.92, abs=0.01)
