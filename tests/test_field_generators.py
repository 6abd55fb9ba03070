"""Issue 27's generators, ``rsac-plan --layout FILE`` on real fields, and the field pictures.

Generators: every kind over 20 seeds is a valid Field (its own data rebuilds it through the validation),
deterministic per seed, distinct across seeds, and connected for the robot: ``grown(radius)`` is one
polygon and the exact planner joins sampled free points.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import shapely

from rsac_rl.cli.plan import main as plan_main
from rsac_rl.fields import Field, read_field
from rsac_rl.fields.generators import KINDS, free_points, generate
from rsac_rl.planning.polygon_planner import shortest_path

ROOT = Path(__file__).resolve().parents[1]
SEEDS = range(20)
RADIUS = 0.5


def _rebuilt(f: Field) -> Field:
    """``f`` built again from its plain data (so the validation runs on exactly what the generator returned)."""
    return Field(f.boundary, f.polygons, f.discs, f.rectangles, f.name, f.crs, f.origin, f.contain_body)


@pytest.mark.parametrize("kind", KINDS)
def test_generators_valid_deterministic_distinct_connected(kind: str) -> None:
    fields = [generate(kind, s, radius=RADIUS) for s in SEEDS]
    assert len({f.boundary for f in fields}) == len(SEEDS)  # distinct across seeds
    assert len({(f.discs, f.polygons) for f in fields}) == len(SEEDS)
    for s, f in zip(SEEDS, fields, strict=True):
        assert generate(kind, s, radius=RADIUS) == f  # deterministic
        assert _rebuilt(f) == f and f.name == f"{kind}:{s}" and f.contain_body
        assert f.shape.bounds[:2] == (0.0, 0.0) and 35 <= max(f.width, f.height) <= 310
        assert f.grown(RADIUS).geom_type == "Polygon"  # one connected piece for the robot
        assert f.polygons or f.discs or f.rectangles
        edges = f.edge_segments()
        assert np.array_equal(edges.astype(np.float64) * 64, np.round(edges.astype(np.float64) * 64))  # on the grid


def test_generators_kinds_have_their_shapes() -> None:
    polys = [generate("polygons", s) for s in SEEDS]
    assert any(not f.shape.convex_hull.equals(f.shape) for f in polys)  # non-convex boundaries
    rings = [shapely.Polygon(p) for f in polys for p in f.polygons]
    assert any(r.convex_hull.area > r.area * 1.05 for r in rings) and any(r.convex_hull.equals(r) for r in rings)
    assert all(f.discs for f in polys[:10]) or sum(len(f.discs) for f in polys) > 20
    orchards = [generate("orchard", s) for s in SEEDS]
    assert all(len(f.discs) >= 40 and not f.polygons for f in orchards)
    yards = [generate("farmyard", s) for s in SEEDS]
    assert all(len(f.polygons) + len(f.rectangles) >= 3 for f in yards)  # 2 fence pieces + buildings / pond


def test_farmyard_gate_is_the_only_way_through() -> None:
    """The fence pieces (the polygons that touch the boundary) split the yard; the gap between them is the gate."""
    for s in range(5):
        f = generate("farmyard", s)
        fence = [p for p in f.polygons if f.shape.exterior.distance(shapely.Polygon(p)) < 0.02]
        assert len(fence) == 2
        a, b = (shapely.Polygon(p) for p in fence)
        gate = shapely.shortest_line(a, b)
        closed = Field(f.boundary, (*f.polygons, tuple(gate.buffer(0.5).exterior.coords)[:-1]), f.discs, f.rectangles)
        assert closed.grown(0.0).geom_type == "MultiPolygon"  # shut the gate: two pieces even for a point robot


@pytest.mark.parametrize("kind", KINDS)
def test_planner_joins_sampled_free_points(kind: str) -> None:
    """Orchards: 4 seeds with 8-sided circles (their 32-gon graphs have up to ~8k nodes, seconds to build)."""
    seeds, sides = (range(4), 8) if kind == "orchard" else (SEEDS, 32)
    for s in seeds:
        f = generate(kind, s)
        pts = free_points(f, 40, seed=s, radius=RADIUS)
        free = f.grown(RADIUS, sides)
        pts = pts[shapely.intersects_xy(free, pts[:, 0], pts[:, 1])][:6]
        for a, b in zip(pts[:3], pts[3:], strict=True):
            plan = shortest_path(f, a, b, radius=RADIUS, circle_sides=sides)
            assert plan.ok and plan.length >= np.linalg.norm(b - a) - 1e-9


def test_generators_fast_and_seed_streams_independent() -> None:
    for kind in KINDS:
        t = time.perf_counter()
        for s in range(100, 110):
            generate(kind, s)
        assert (time.perf_counter() - t) / 10 < 0.1  # ~2-20 ms each here; 0.1 s leaves room on a busy machine
    assert generate("polygons", 3, radius=1.5).grown(1.5).geom_type == "Polygon"
    with pytest.raises(ValueError, match="orchard"):
        generate("meadow", 0)
    with pytest.raises(ValueError):
        generate("polygons", 0, radius=-1)
    assert not math.isnan(free_points(generate("orchard", 1), 5).sum())


# ---------------------------------------------------------------------------------------------- pictures
def test_field_picture_one_patch_per_obstacle_and_a_scale_bar() -> None:
    from matplotlib.figure import Figure
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar

    from rsac_rl.analysis.field_figures import draw_field_shapes, field_figure, nice_length

    f = next(g for g in (generate("farmyard", s) for s in SEEDS) if g.rectangles)
    ax = Figure().add_subplot()
    drawn = draw_field_shapes(ax, f)
    by_gid = {k: [p for p in ax.patches if p.get_gid() == k] for k in ("boundary", "polygon", "circle", "rectangle")}
    assert [len(by_gid[k]) for k in by_gid] == [1, len(f.polygons), len(f.discs), len(f.rectangles)]
    assert len(ax.patches) == 1 + len(f.polygons) + len(f.discs) + len(f.rectangles)
    assert [p.get_radius() for p in by_gid["circle"]] == [d[2] for d in f.discs]
    assert np.allclose(by_gid["polygon"][0].get_xy()[: len(f.polygons[0])], f.polygons[0])
    (bar,) = [a for a in ax.artists if isinstance(a, AnchoredSizeBar)]
    assert bar is drawn["scalebar"][0] and bar.get_gid() == "scalebar"
    label = bar.txt_label.get_text()
    assert label == f"{nice_length(max(f.width, f.height)):g} m" and label.split()[0] in ("10", "20", "50")
    assert ax.get_aspect() == 1.0 and ax.get_xlabel() == "x (m)"
    assert [nice_length(v) for v in (7, 60, 230, 1000)] == [1, 10, 20, 200]
    fig = field_figure(f, planned=[[1, 1], [5, 5]], robot=[[1, 1], [3, 2], [5, 5]])
    assert [line.get_gid() for line in fig.axes[0].lines].count("path") == 2


def test_plot_field_file_writes_a_nontrivial_png(tmp_path: Path) -> None:
    from matplotlib.image import imread

    from rsac_rl.analysis.field_figures import plot_field_file
    from rsac_rl.fields import read_field

    path = ROOT / "conf/fields/f2c_test_parcel.geojson"
    f = read_field(path)
    s, t = free_points(f, 2, seed=1)
    pic = plot_field_file(path, s, t, tmp_path / "pics" / "f2c.png")
    assert pic.plan.ok and pic.plan.length == shortest_path(f, s, t, radius=0.5).length
    assert pic.png.stat().st_size > 20_000 and pic._repr_png_()[:8] == b"\x89PNG\r\n\x1a\n"
    img = imread(pic.png)
    assert img.shape[0] > 300 and img.shape[1] > 300
    assert len(np.unique(img.reshape(-1, img.shape[-1]), axis=0)) > 20 and img.std() > 0.05
    ax = pic.figure.axes[0]
    assert len([p for p in ax.patches if p.get_gid() in ("polygon", "circle", "rectangle")]) == len(f.polygons) + len(
        f.discs
    ) + len(f.rectangles)
    assert "optimum" in ax.get_legend_handles_labels()[1][0]
    ll = pic.field.to_lonlat(np.stack([s, t]))
    again = plot_field_file(path, ll[0], ll[1], tmp_path / "ll.png", lonlat=True)
    assert again.plan.length == pytest.approx(pic.plan.length, rel=1e-9)


# ---------------------------------------------------------------------------------------------- rsac-plan --layout FILE
F2C = ROOT / "conf/fields/f2c_test_parcel.geojson"
FARMYARD = ROOT / "conf/fields/farmyard.geojson"


def _plan(capsys: pytest.CaptureFixture, *argv: object) -> tuple[int, dict | None, str]:
    code = plan_main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, (json.loads(out) if out else None), err


def test_rsac_plan_on_a_shipped_field_gives_the_linestring(capsys: pytest.CaptureFixture) -> None:
    f = read_field(F2C)
    s, t = (4.3, 124.0), (205.4, 57.3)
    code, out, err = _plan(capsys, "--layout", F2C, "--start", *s, "--target", *t, "--radius", 0.5)
    assert code == 0 and err == "" and out["ok"] and out["frame"] == "local" and out["crs"] == f.crs
    ref = shortest_path(f, s, t, radius=0.5)
    assert out["length"] == ref.length == out["length_to_point"] and out["length_to_goal_disk"] < ref.length
    assert np.array_equal(out["waypoints"], ref.path) and out["waypoints_local"] == out["waypoints"]
    feat = out["path"]
    assert feat["type"] == "Feature" and feat["geometry"]["type"] == "LineString"
    assert feat["properties"]["length_m"] == ref.length and "lon/lat" in feat["properties"]["frame"]
    assert np.allclose(feat["geometry"]["coordinates"], f.to_lonlat(ref.path), rtol=0, atol=1e-12)
    assert out["layout"] == str(F2C) and out["width"] == f.width and out["start_local"] == list(s)


def test_rsac_plan_lonlat_round_trip(capsys: pytest.CaptureFixture) -> None:
    f = read_field(F2C)
    s, t = np.array([4.3, 124.0]), np.array([205.4, 57.3])
    ll = f.to_lonlat(np.stack([s, t]))
    _, local, _ = _plan(capsys, "--layout", F2C, "--start", *s, "--target", *t, "--goal-radius", 3)
    code, out, err = _plan(
        capsys, "--layout", F2C, "--lonlat", "--start", *ll[0], "--target", *ll[1], "--goal-radius", 3
    )
    assert code == 0 and err == "" and out["frame"] == "lonlat" and out["start"] == ll[0].tolist()
    assert np.abs(np.array([out["start_local"], out["target_local"]]) - [s, t]).max() < 1e-6  # metres
    assert out["length"] == pytest.approx(local["length"], rel=1e-9)
    assert np.abs(f.from_lonlat(np.array(out["waypoints"])) - out["waypoints_local"]).max() < 1e-6
    assert out["path"]["geometry"]["coordinates"] == out["waypoints"]  # lon/lat in, lon/lat out
    assert np.abs(np.array(out["waypoints_local"]) - local["waypoints_local"]).max() < 1e-6


def test_rsac_plan_yaml_and_generated_fields_and_no_path(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    y = tmp_path / "u.yaml"
    y.write_text(
        "boundary: [[0, 0], [60, 0], [60, 40], [40, 40], [40, 10], [20, 10], [20, 40], [0, 40]]\n"
        "circles: [[50, 20, 2]]\n"
    )
    code, out, _ = _plan(capsys, "--layout", y, "--start", 10, 35, "--target", 50, 35)
    assert code == 0 and out["crs"] is None and "local metres" in out["path"]["properties"]["frame"]
    assert out["path"]["geometry"]["coordinates"] == out["waypoints"]
    assert out["length"] == pytest.approx(2 * math.hypot(10, 25) + 20)  # round the U's two reflex corners
    f = generate("farmyard", 3)
    s, t = free_points(f, 2, seed=0)
    code, out, _ = _plan(capsys, "--layout", "farmyard:3", "--start", *s, "--target", *t, "--radius", 0.5)
    assert code == 0 and out["length"] == shortest_path(f, s, t, radius=0.5).length and out["layout"] == "farmyard:3"
    code, out, _ = _plan(capsys, "--layout", FARMYARD, "--start", 10, 30, "--target", 10, 50, "--radius", 2.2)
    assert code == 1 and out["ok"] is False and out["length"] is None and out["path"] is None and out["message"]


def _bad_files(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """Bad field files and what their one error line must say."""
    bowtie = {
        "type": "Polygon",
        "coordinates": [[[5.0, 52.0], [5.001, 52.001], [5.001, 52.0], [5.0, 52.001], [5.0, 52.0]]],
    }
    files = {
        "invalid.geojson": ("{not json", "invalid JSON"),
        "bowtie.geojson": (json.dumps({"type": "Feature", "properties": {}, "geometry": bowtie}), "invalid ring"),
        "nopoly.json": (json.dumps({"type": "FeatureCollection", "features": []}), "no polygon"),
        "circle.yaml": ("width: 10\nheight: 10\ncircles: [[50, 50, 1]]\n", "outside the field boundary"),
        "typo.yaml": ("boundary: [[0, 0], [9, 0], [9, 9]]\ncircle: [[5, 5, 1]]\n", "unknown key"),
    }
    out = {}
    for name, (text, says) in files.items():
        (tmp_path / name).write_text(text)
        out[name] = (tmp_path / name, says)
    return out


def test_rsac_plan_bad_field_file_one_line_exit_2(capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    for path, says in _bad_files(tmp_path).values():
        code, out, err = _plan(capsys, "--layout", path, "--start", 1, 1, "--target", 2, 2)
        assert code == 2 and out is None and len(err.strip().splitlines()) == 1, err
        assert err.startswith(f"[rsac_rl] ERROR: rsac-plan: --layout: {path}: ") and says in err
    y = tmp_path / "local.yaml"
    y.write_text("boundary: [[0, 0], [20, 0], [20, 20], [0, 20]]\n")
    for argv, says in (
        (("--layout", F2C, "--start", 0, 0, "--target", 100, 100), "--start: "),  # outside the parcel
        (("--layout", F2C, "--start", 100, 100, "--target", 0, 0, "--lonlat"), "(lon lat)"),
        (("--layout", y, "--start", 1, 1, "--target", 5, 5, "--lonlat"), "has no CRS"),
        (("--layout", "polygons:x", "--target", 5, 5), "integer seed"),
        (("--target", 500, 500, "--lonlat"), "--lonlat needs a map field"),
    ):
        code, out, err = _plan(capsys, *argv)
        assert code == 2 and out is None and len(err.strip().splitlines()) == 1 and says in err, err


def test_rsac_plan_bad_field_answers_before_torch(tmp_path: Path) -> None:
    bad = tmp_path / "bad.geojson"
    bad.write_text("{")
    code = (
        "import sys; from rsac_rl.cli.plan import main; "
        f"c = main(['--layout', {str(bad)!r}, '--target', '1', '1']); print(c, 'torch' in sys.modules)"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.stdout.split() == ["2", "False"] and p.stderr.count("\n") == 1 and str(bad) in p.stderr


def test_disk_prefilter_of_visibility_is_exact():
    """A segment through a grown circle's inner disk is not visible: the planner skips shapely's test for it,
    and every answer equals shapely's (random segments in an orchard, through and past its trees)."""
    from rsac_rl.planning.polygon_planner import _covered, field_graph

    f = generate("orchard", 5)
    g = field_graph(f, 0.5)
    rng = np.random.default_rng(0)
    p = rng.uniform((0, 0), (f.width, f.height), (3000, 2))
    q = p + rng.normal(0, 8, (3000, 2))
    nodes = g.nodes[rng.integers(0, len(g.nodes), (1000, 2))]  # node-to-node segments, as the graph tests them
    p, q = np.concatenate([p, nodes[:, 0]]), np.concatenate([q, nodes[:, 1]])
    fast, slow = _covered(g.test, p, q, g.disks), _covered(g.test, p, q)
    assert len(g.disks) == len(f.discs) and (fast == slow).all()
    assert 0.05 < fast.mean() < 0.95  # both answers occur
