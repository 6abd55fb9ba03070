"""Bring your own field (issue 27), as the README's section walks it: a tiny ``rsac-train`` on a shipped
GeoJSON field writes ``eval.json`` and a ``plots/path_*.png`` that draws the field's polygons and circles in
metres with a scale bar and the optimum ``eval.json`` reports; the default start (0, 0), outside a real
field, is one line (exit 2) that says what to do; a moved obstacle is drawn where the env's box puts it."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from smoke import run_cli, tiny

from rsac_rl.analysis.field_figures import env_field, field_at
from rsac_rl.analysis.figures import draw_episodes
from rsac_rl.analysis.runs import load_rollouts
from rsac_rl.envs import FieldEnv
from rsac_rl.envs.layouts import field_bounding_boxes
from rsac_rl.fields import FieldError, check_point, read_field

FIELDS = Path(__file__).resolve().parent.parent / "conf" / "fields"
PARCEL = FIELDS / "f2c_test_parcel.geojson"
FARMYARD = FIELDS / "farmyard.geojson"


def _gids(ax) -> dict[str, int]:
    """How many patches / artists of each gid the axes holds."""
    out: dict[str, int] = {}
    for artist in [*ax.patches, *ax.artists, *ax.lines]:
        gid = artist.get_gid()
        if gid:
            out[gid] = out.get(gid, 0) + 1
    return out


def test_tiny_run_on_a_shipped_field_plots_the_field(tmp_path):
    run = tmp_path / "run"
    overrides = [*tiny(eval__max_steps=100), f"env.layout={PARCEL}", "env.start=random", "env.target=random"]
    p = run_cli("rsac-train", run, *overrides)
    assert p.returncode == 0, p.stderr[-3000:]
    row = json.loads((run / "eval.json").read_text())["targets"]["random"]
    assert (run / "plots" / "path_random.png").stat().st_size > 10_000
    env = FieldEnv(layout=str(PARCEL), num_envs=1, start="random", target="random")
    field = env_field(env)
    assert field is not None and field == read_field(PARCEL)
    res = load_rollouts(run)["random"]
    fig = Figure()
    ax = fig.add_subplot()
    draw_episodes(ax, res, range(1), env)  # what plot_paths draws into plots/path_random.png
    gids = _gids(ax)
    want = {"boundary": 1, "polygon": len(field.polygons), "circle": len(field.discs), "scalebar": 1}
    assert {k: gids.get(k, 0) for k in want} == want and field.polygons and field.discs
    assert gids.get("rectangle", 0) == len(field.rectangles) and ax.get_xlabel() == "x (m)"
    assert not [p for p in ax.patches if p.get_gid() is None]  # no bounding-box rectangles of the old picture
    optimum = [ln.get_label() for ln in ax.lines if ln.get_label().startswith("optimum")]
    assert optimum == [f"optimum {row['optimal_path_length']:.1f} m"]
    # scored without naming its field, the policy meets the paper map: rsac-eval says so in one line
    p = run_cli("rsac-eval", tmp_path / "eval", f"checkpoint={run / 'checkpoints' / 'last.pt'}", "eval.plots=false")
    assert p.returncode == 0, p.stderr[-3000:]
    warned = [ln for ln in (p.stdout + p.stderr).splitlines() if "the checkpoint was trained on env.layout=" in ln]
    assert len(warned) == 1 and str(PARCEL) in warned[0] and "env.layout=paper" in warned[0]


def test_default_start_outside_a_real_field_says_what_to_do(tmp_path):
    run = tmp_path / "bad"
    p = run_cli("rsac-train", run, *tiny(), f"env.layout={FARMYARD}")
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2 and len(lines) == 1, p.stderr[-2000:]
    msg = lines[0]
    assert "env.start (0, 0) is outside the field" in msg and "env.start=random env.target=random" in msg, msg
    assert "x 0 to 90.0 m, y 0 to 80.0 m" in msg and "Traceback" not in p.stderr, msg
    assert not (run / "eval.json").exists() and not (run / "checkpoints").exists()
    x, y = map(float, re.search(r"env\.start=\[([\d.]+),([\d.]+)\]", msg).groups())
    check_point(read_field(FARMYARD), (x, y), "env.start")  # the suggested point is free
    with pytest.raises(FieldError, match=r"env\.target=\[[\d.]+,[\d.]+\]"):
        check_point(read_field(FARMYARD), (500, 500), "env.target")


def test_moved_obstacles_are_drawn_where_their_boxes_put_them():
    field = read_field(FARMYARD)
    boxes = np.asarray(field_bounding_boxes(field))
    assert field_at(field, boxes.astype(np.float32)) is field  # float32 boxes of a static field: unmoved
    moved = boxes.copy()
    moved[0, :2] += (3.0, -2.0)
    shifted = field_at(field, moved)
    np.testing.assert_allclose(np.asarray(shifted.polygons[0]), np.asarray(field.polygons[0]) + (3.0, -2.0))
    assert shifted.polygons[1:] == field.polygons[1:] and shifted.boundary == field.boundary
