"""Real fields (issue 27's foundation): the Field model, the GeoJSON / YAML readers, validation, and the exact
polygon planner checked against an independent shapely + networkx visibility graph."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
import shapely
from pyproj import Geod

from rsac_rl import paper
from rsac_rl.configs import ConfigError
from rsac_rl.fields import Field, FieldError, check_point, check_reachable, circle_polygon, read_field
from rsac_rl.fields.yaml_fields import field_from_layout
from rsac_rl.planning.polygon_planner import field_graph, shortest_path, visible

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted((ROOT / "conf" / "fields").glob("*.geojson"))


# ---------------------------------------------------------------------------------------------- shipped fields
def _boundary_lonlat(path: Path) -> np.ndarray:
    """The boundary ring straight from the file (``[N, 2]`` lon/lat, closed)."""
    data = json.loads(path.read_text())
    (feat,) = [f for f in data["features"] if f["properties"].get("role") == "boundary"]
    return np.asarray([p[:2] for p in feat["geometry"]["coordinates"][0]], dtype=np.float64)


def test_three_shipped_fields_and_license() -> None:
    names = {p.name for p in SHIPPED}
    assert {"f2c_test_parcel.geojson", "orchard.geojson", "farmyard.geojson"} <= names
    f2c = json.loads((ROOT / "conf/fields/f2c_test_parcel.geojson").read_text())
    assert "BSD-3-Clause" in f2c["properties"]["license"] and "Fields2Cover" in f2c["properties"]["source"]
    assert "BSD-3-Clause" in (ROOT / "conf/fields/README.md").read_text()


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_field_projection(path: Path) -> None:
    """Area = geodesic area within 0.5 %, origin at the projected bbox's lower-left, lon/lat round trip 1e-6 deg."""
    f = read_field(path)
    assert f.crs is not None and f.crs.startswith("EPSG:32")
    ll = _boundary_lonlat(path)
    area, _ = Geod(ellps="WGS84").polygon_area_perimeter(ll[:, 0], ll[:, 1])
    assert f.shape.area == pytest.approx(abs(area), rel=5e-3)
    xy = f.from_lonlat(ll)
    assert np.abs(xy.min(0)).max() < 1e-6  # the origin is the lower-left corner of the projected bbox
    assert np.asarray(f.shape.bounds[:2]) == pytest.approx([0.0, 0.0], abs=1e-9)
    assert np.abs(f.to_lonlat(xy) - ll).max() < 1e-6
    assert (
        np.abs(f.to_lonlat(np.asarray(f.boundary)) - f.to_lonlat(f.from_lonlat(f.to_lonlat(f.boundary)))).max() < 1e-9
    )
    assert f.shape.is_valid and f.free_space().area > 0.5 * f.shape.area


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.stem)
def test_shipped_field_paths(path: Path) -> None:
    """The planner joins random free points of every shipped field for a 0.5 m robot, and the paths stay free."""
    f = read_field(path)
    rng = np.random.default_rng(1)
    pts = rng.uniform([0, 0], [f.width, f.height], size=(400, 2))
    pts = pts[f.contains(pts, 0.5)][:8]
    free = f.grown(0.5)
    for s, t in zip(pts[0::2], pts[1::2], strict=True):
        check_reachable(f, s, t, radius=0.5)
        plan = shortest_path(f, s, t, radius=0.5)
        assert plan.ok and plan.length >= np.linalg.norm(t - s) - 1e-9
        _assert_path_free(f, free, plan.path, 0.5)


def test_field_arrays_and_contains() -> None:
    f = read_field(ROOT / "conf/fields/farmyard.geojson")
    segs = f.edge_segments()
    n_edges = len(f.boundary) + sum(len(p) for p in f.polygons) + 4 * len(f.rectangles)
    assert segs.dtype == np.float32 and segs.shape == (n_edges, 4)
    assert np.allclose(segs[0, 2:], segs[1, :2])  # consecutive edges chain
    assert f.circles().shape == (len(f.discs), 3) and f.circles().dtype == np.float32
    inside = f.contains(np.asarray(f.discs)[:, :2])
    assert not inside.any()
    assert f.contains(np.array([[85.0, 5.0], [-1.0, 5.0]])).tolist() == [True, False]


def test_named_crs_projected_coordinates_and_local_crs(tmp_path: Path) -> None:
    """A file whose ``crs`` member names a projected CRS is read in that frame; ``local_crs`` picks the frame."""
    src = ROOT / "conf/fields/f2c_test_parcel.geojson"
    f = read_field(src)
    data = json.loads(src.read_text())
    for feat in data["features"]:
        geom = feat["geometry"]
        if geom["type"] == "Polygon":
            xy = f.from_lonlat(np.asarray(geom["coordinates"][0])[:, :2]) + f.origin
            geom["coordinates"] = [xy.tolist()]
        elif geom["type"] == "Point":
            geom["coordinates"] = (f.from_lonlat(np.asarray(geom["coordinates"][:2])) + f.origin).tolist()
    data["crs"] = {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32632"}}
    path = tmp_path / "utm.geojson"
    path.write_text(json.dumps(data))
    g = read_field(path)
    assert g.crs == f.crs and np.abs(np.asarray(g.boundary) - np.asarray(f.boundary)).max() < 1e-6
    assert np.abs(g.circles() - f.circles()).max() < 1e-3
    rd = read_field(src, local_crs="EPSG:28992")  # the Dutch national grid instead of UTM 32N
    assert rd.crs == "EPSG:28992" and rd.shape.area == pytest.approx(f.shape.area, rel=5e-3)


def test_farmyard_fence_gate_is_the_only_way_north() -> None:
    """The fence (LineStrings with a width) closes the yard but for its 4 m gate at x in [40, 44], y = 45."""
    f = read_field(ROOT / "conf/fields/farmyard.geojson")
    plan = shortest_path(f, (10.0, 30.0), (10.0, 50.0), radius=0.5)
    assert plan.ok and plan.length > 40.0  # 20 m as the crow flies
    crossing = shapely.LineString(plan.path).intersection(shapely.LineString([(0, 45), (70, 45)]))
    assert 40.0 < crossing.x < 44.0
    assert not shortest_path(f, (10.0, 30.0), (10.0, 50.0), radius=2.2).ok  # too wide for the gate


def test_optional_readers_and_unknown_suffix(tmp_path: Path) -> None:
    ogr = "cannot read the layer" if importlib.util.find_spec("pyogrio") else "needs the optional package pyogrio"
    for name, needle in (("f.gpkg", ogr), ("f.kml", "unknown field file type")):
        path = tmp_path / name
        path.write_bytes(b"not a field")
        with pytest.raises(FieldError) as err:
            read_field(path)
        assert str(err.value).startswith(f"{path}:") and needle in str(err.value)
    with pytest.raises(FieldError, match="no such file"):
        read_field(tmp_path / "missing.geojson")


# ---------------------------------------------------------------------------------------------- malformed input
def _fc(*features: dict, **extra: object) -> str:
    return json.dumps({"type": "FeatureCollection", "features": list(features), **extra})


def _poly(ring: list, **props: object) -> dict:
    return {"type": "Feature", "properties": props, "geometry": {"type": "Polygon", "coordinates": [ring]}}


def _pt(xy: list, **props: object) -> dict:
    return {"type": "Feature", "properties": props, "geometry": {"type": "Point", "coordinates": xy}}


SQ = [[5.0, 52.0], [5.001, 52.0], [5.001, 52.001], [5.0, 52.001], [5.0, 52.0]]
BAD = {
    "json.geojson": ("{'type': 1", "invalid JSON"),
    "unclosed.geojson": (_fc(_poly(SQ[:-1], role="boundary")), "not closed"),
    "bowtie.geojson": (_fc(_poly([SQ[0], SQ[2], SQ[1], SQ[3], SQ[0]], role="boundary")), "Self-intersection"),
    "role.geojson": (_fc(_poly(SQ, role="boundary"), _poly(SQ, role="pond")), "unknown role 'pond'"),
    "nopolygon.geojson": (_fc(_pt([5.0, 52.0], role="obstacle", radius=1.0)), "no polygon"),
    "crs.geojson": (_fc(_poly(SQ), crs={"type": "name", "properties": {"name": "EPSG:999999"}}), "cannot read the CRS"),
    "outside.geojson": (_fc(_poly(SQ, role="boundary"), _pt([5.01, 52.0], role="obstacle", radius=2)), "outside"),
    "radius.geojson": (_fc(_poly(SQ, role="boundary"), _pt([5.0005, 52.0005], role="obstacle")), "'radius'"),
    "two.geojson": (_fc(_poly(SQ, role="boundary"), _poly(SQ, role="boundary")), "role 'boundary'"),
    "degenerate.geojson": (_fc(_poly([SQ[0], SQ[1], SQ[0], SQ[0]], role="boundary")), "at least 3"),
    "notlonlat.geojson": (_fc(_poly([[500000.0, 0.0], [500100.0, 0.0], [500100.0, 90.0], [500000.0, 0.0]])), "lon/lat"),
    "unknown.yaml": ("width: 10\nheight: 10\ncircle: [[1, 1, 1]]\n", "unknown key(s) circle"),
    "selfx.yaml": ("width: 10\nheight: 10\npolygons: [[[1, 1], [5, 5], [5, 1], [1, 5]]]\n", "Self-intersection"),
    "radius.yaml": ("width: 10\nheight: 10\ncircles: [[5, 5, -1]]\n", "radius > 0"),
    "mismatch.yaml": ("width: 11\nboundary: [[0, 0], [10, 0], [10, 10], [0, 10]]\n", "differs"),
    "origin.yaml": ("boundary: [[1, 1], [10, 1], [10, 10], [1, 10]]\n", "must start at (0, 0)"),
    "syntax.yaml": ("width: [10\n", "invalid YAML"),
    "outside.yaml": ("width: 10\nheight: 10\nobstacles: [[20, 20, 2, 2]]\n", "outside the field boundary"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_malformed_field_rejected_in_one_line(tmp_path: Path, name: str) -> None:
    text, needle = BAD[name]
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(FieldError) as err:
        read_field(path)
    msg = str(err.value)
    assert isinstance(err.value, ConfigError) and "\n" not in msg
    assert msg.startswith(str(path) + ":") and needle in msg, msg


def test_points_and_narrow_fields_rejected() -> None:
    f = field_from_layout({"width": 20, "height": 10, "circles": [[10, 5, 2]]}, "f.yaml")
    for xy, needle in (((10, 5), "inside an obstacle"), ((25, 5), "outside the field"), ((10, 7.5), "closer than")):
        with pytest.raises(FieldError, match=needle) as err:
            check_point(f, xy, "start", radius=1.0)
        assert str(err.value).startswith("f.yaml: start")
    corridor = field_from_layout({"boundary": [[0, 0], [30, 0], [30, 1], [0, 1]]}, "c.yaml")
    with pytest.raises(FieldError, match="too narrow"):
        check_reachable(corridor, (1, 0.5), (29, 0.5), radius=0.6)
    wall = field_from_layout({"boundary": [[0, 0], [30, 0], [30, 10], [0, 10]], "obstacles": [[14, 1, 2, 9]]}, "w.yaml")
    check_reachable(wall, (2, 5), (28, 5), radius=0.4)  # the 1 m gap lets a 0.8 m robot through
    with pytest.raises(FieldError, match="not connected"):
        check_reachable(wall, (2, 5), (28, 5), radius=0.6)
    assert not shortest_path(wall, (2, 5), (28, 5), radius=0.6).ok


def test_repairs_duplicate_vertices_but_not_self_intersections() -> None:
    f = field_from_layout({"boundary": [[0, 0], [10, 0], [10, 0], [10, 10], [0, 10], [0, 0]]}, "d.yaml")
    assert len(f.boundary) == 4 and f.contain_body
    assert field_from_layout({"width": 5, "height": 4}, "r.yaml").is_rectangle


# ---------------------------------------------------------------------------------------------- the planner
def test_u_boundary_around_the_reflex_corners() -> None:
    """The straight line leaves the U; the path bends at the two inner (reflex) corners."""
    u = Field(((0, 0), (30, 0), (30, 30), (20, 30), (20, 10), (10, 10), (10, 30), (0, 30)), name="U")
    s, t = (5.0, 25.0), (25.0, 25.0)
    assert not visible(u, np.array([s]), np.array([t]))[0]
    plan = shortest_path(u, s, t)
    assert plan.length == pytest.approx(2 * math.hypot(5, 15) + 10, rel=1e-12)
    assert plan.path.tolist() == [[5, 25], [10, 10], [20, 10], [25, 25]]
    # a 1 m robot keeps 1 m from the walls: the eroded U's inner corners are (9, 9) and (21, 9)
    plan = shortest_path(u, s, t, radius=1.0)
    assert plan.length == pytest.approx(2 * math.hypot(4, 16) + 12, rel=1e-12)
    assert plan.path[1:3].tolist() == [[9, 9], [21, 9]]
    assert shortest_path(u, s, t, radius=1.0, goal_radius=5.0).length == pytest.approx(
        math.hypot(4, 16) + 12 + math.hypot(4, 16) - 5.0, rel=1e-12
    )


@pytest.mark.parametrize(("grow", "goal_radius"), [(0.0, 0.0), (0.0, 5.0), (3.0, 0.0), (5.0, 10.0)])
def test_rectangle_case_equals_visgraph_on_the_paper_map(grow: float, goal_radius: float) -> None:
    from rsac_rl.planning import visgraph

    f = Field.rectangle(*paper.FIELD_SIZE, paper.OBSTACLES, name="paper")
    assert f.is_rectangle and not f.contain_body
    for t in paper.TARGETS:
        ours = shortest_path(f, paper.START, t, radius=grow, goal_radius=goal_radius)
        ref = visgraph.shortest_path(paper.START, t, paper.OBSTACLES, *paper.FIELD_SIZE, grow, 0.0, goal_radius)
        assert ours.length == pytest.approx(ref.length, rel=1e-6)
    assert shortest_path(f, (0, 0), (500, 500)).length == pytest.approx(paper.OPTIMAL_LENGTH["500,500"], abs=0.01)


def _star(rng: np.random.Generator, c: np.ndarray, r0: float, n: int, jitter: float) -> list:
    """A simple (star-shaped) polygon around ``c``: ``n`` vertices, one per angular sector (so no edge spans more
    than half a turn), radii in ``[1 - jitter, 1] r0``."""
    a = (np.arange(n) + rng.uniform(0.1, 0.9, n)) * 2 * math.pi / n
    r = r0 * rng.uniform(1 - jitter, 1, n)
    return np.stack([c[0] + r * np.cos(a), c[1] + r * np.sin(a)], -1).tolist()


def _random_field(seed: int) -> Field:
    """A non-convex boundary with convex and non-convex polygon obstacles and circles."""
    rng = np.random.default_rng(seed)
    ring = np.asarray(_star(rng, np.array([50.0, 50.0]), 50.0, 9, 0.45))
    ring -= ring.min(0)
    inner = shapely.Polygon(ring).buffer(-8)
    shapes: list[list] = []
    discs = []
    while len(shapes) + len(discs) < 6:
        c = rng.uniform(0, ring.max(0))
        if not inner.contains(shapely.Point(c)):
            continue
        k = len(shapes) + len(discs)
        if k < 2:  # convex
            hull = shapely.MultiPoint(c + rng.uniform(-8, 8, (6, 2))).convex_hull
            shapes.append(list(hull.exterior.coords)[:-1])
        elif k < 4:  # non-convex
            shapes.append(_star(rng, c, 8.0, 6, 0.7))
        else:
            discs.append((float(c[0]), float(c[1]), float(rng.uniform(2, 5))))
    return Field(tuple(map(tuple, ring)), polygons=tuple(map(tuple, shapes)), discs=tuple(discs), name=f"rnd{seed}")


def _reference(free: shapely.Geometry, s: np.ndarray, t: np.ndarray, goal_radius: float, scale: float) -> float:
    """Independent optimum: every vertex of ``free`` (no reflex or tangent pruning), an edge wherever the part of
    the segment outside ``free`` (shapely overlay, not a predicate) is shorter than ``1e-8 * scale``, networkx."""
    pts = [np.asarray(r.coords)[:-1] for p in getattr(free, "geoms", [free]) for r in (p.exterior, *p.interiors)]
    nodes = np.concatenate([*pts, s[None], t[None]])
    n = len(nodes)
    i, j = np.triu_indices(n, 1)
    lines = shapely.linestrings(np.stack([nodes[i], nodes[j]], 1))
    ok = shapely.length(shapely.difference(lines, free)) < 1e-8 * scale
    g = nx.Graph()
    g.add_nodes_from(range(n + 1))
    for a, b in zip(i[ok], j[ok], strict=True):
        g.add_edge(int(a), int(b), weight=float(np.linalg.norm(nodes[a] - nodes[b])))
    goal = n
    for u in range(n - 1):  # every node that sees the target (the start included) reaches the goal disk
        if g.has_edge(u, n - 1):
            g.add_edge(u, goal, weight=max(float(np.linalg.norm(nodes[u] - t)) - goal_radius, 0.0))
    if np.linalg.norm(t - s) <= goal_radius:
        return 0.0
    try:
        return nx.dijkstra_path_length(g, n - 2, goal)
    except nx.NetworkXNoPath:
        return math.inf


def _assert_path_free(f: Field, free: shapely.Geometry, path: np.ndarray, grow: float) -> None:
    """No segment of ``path`` enters the grown obstacles (overlay test) or the true grown circles (distance)."""
    lines = shapely.linestrings(np.stack([path[:-1], path[1:]], 1))
    assert (shapely.length(shapely.difference(lines, free)) < 1e-7).all()
    for cx, cy, r in f.discs:
        assert (shapely.distance(lines, shapely.Point(cx, cy)) >= r + grow - 1e-7).all()


@pytest.mark.parametrize("seed", range(20))
def test_planner_equals_independent_reference(seed: int) -> None:
    """Equal to the reference within 1e-6 relative on 3 pairs per field (2 whose straight line is blocked).

    The goal disk's rule (the last leg points at the target, from a node that sees it) is exact when the disk
    is free; where a grown obstacle reaches into it both are upper bounds, the reference's (more nodes) the
    lower one, so there the check is ``reference <= ours`` plus equality to the target point itself.
    """
    f = _random_field(seed)
    rng = np.random.default_rng(100 + seed)
    grow = float(rng.choice([0.0, 1.0]))
    goal_radius = float(rng.choice([0.0, 3.0]))
    free = f.grown(grow, 8)
    pts = rng.uniform(0, [f.width, f.height], size=(600, 2))
    pts = pts[f.contains(pts, grow) & shapely.contains_xy(free, pts[:, 0], pts[:, 1])][:40]
    blocked = ~visible(f, pts[0::2], pts[1::2], grow, 8)
    order = np.argsort(~blocked, kind="stable")  # blocked pairs first
    order = [*order[:2], order[-1]]
    assert blocked[order[:2]].all()
    g = field_graph(f, grow, 8)
    assert len(g.nodes) and g.num_edges
    for k in order:
        s, t = pts[2 * k], pts[2 * k + 1]
        disk_free = bool(free.covers(shapely.Point(t).buffer(goal_radius, 64))) if goal_radius else True
        for gr in (goal_radius, 0.0) if not disk_free else (goal_radius,):
            ours = shortest_path(f, s, t, radius=grow, goal_radius=gr, circle_sides=8)
            ref = _reference(free, s, t, gr, max(f.width, f.height))
            assert ours.ok and math.isfinite(ref)
            if disk_free or gr == 0.0:
                assert ours.length == pytest.approx(ref, rel=1e-6)
            else:
                assert ref <= ours.length * (1 + 1e-6)
            assert ours.path[0].tolist() == s.tolist() and ours.path[-1].tolist() == t.tolist()
            _assert_path_free(f, free, ours.path, grow)
            if gr == 0:
                assert ours.length == pytest.approx(np.linalg.norm(np.diff(ours.path, axis=0), axis=1).sum())


def test_circle_polygon_is_circumscribed() -> None:
    """The n-gon contains the disk and its perimeter exceeds the circle's by at most 1 / cos(pi / n)."""
    for n in (4, 8, 32):
        p = circle_polygon(1.0, 2.0, 3.0, n)
        assert p.buffer(1e-9).covers(shapely.Point(1.0, 2.0).buffer(3.0, 256))
        assert 1 < p.length / (2 * math.pi * 3.0) <= 1 / math.cos(math.pi / n)
    assert shapely.equals_exact(circle_polygon(0, 0, 1, 4).normalize(), shapely.box(-1, -1, 1, 1).normalize(), 1e-12)
