"""``benchmarks/generalist_fields.py``'s multi-seed table (issue #28): seeds merged over the rows they share,
rliable's IQM and its CI per cell (checked by hand on five seeds), the side-by-side markdown, and the
rectangle world's fields in metres."""

from __future__ import annotations

import pytest
from fixtures.scripts import load_benchmark

gf = load_benchmark("generalist_fields")


def _part(success: float, rows: tuple[str, ...] = ("shipped/orchard/static", "held_out/farmyard/static")) -> dict:
    cell = {"episodes": 1000, "success_rate": success, "collision_rate": 1 - success, "stuck_rate": 0.0}
    cell["spl"] = success * 0.9
    return {"pairs": 1000, "seed": 12, "commit": "abc1234", "checkpoints": [f"s{success}"], "wall_s": 1.0,
            "label": None, "rows": {r: {"alone": dict(cell), "wall_s": 1.0} for r in rows}}  # fmt: skip


def test_merge_takes_the_iqm_over_seeds_on_shared_rows() -> None:
    values = [0.5, 0.9, 0.6, 0.7, 0.8]
    parts = [_part(v) for v in values]
    parts[0]["rows"]["rect_world/rects/moving"] = parts[0]["rows"]["shipped/orchard/static"]  # one seed only
    out = gf.merge(parts, label="today")
    assert list(out["summary"]) == ["shipped/orchard/static", "held_out/farmyard/static"]
    cell = out["summary"]["shipped/orchard/static"]["alone"]
    # IQM of 5 values: scipy's trim_mean(0.25) drops int(1.25) = 1 from each end: mean(0.6, 0.7, 0.8)
    assert cell["success_rate"][0] == pytest.approx(0.7)
    assert cell["success_rate"][1] <= 0.7 <= cell["success_rate"][2]
    assert cell["success_rate_seeds"] == values
    assert out["label"] == "today" and out["checkpoints"] == [f"s{v}" for v in values]
    with pytest.raises(ValueError, match="differ in pairs"):
        gf.merge([_part(0.5), {**_part(0.6), "pairs": 200}])


def test_markdown_puts_results_side_by_side() -> None:
    a = gf.merge([_part(v) for v in (0.5, 0.6, 0.7, 0.8, 0.9)], label="today")
    b = {**_part(0.95, rows=("shipped/orchard/static",)), "label": "map rays"}
    lines = gf.markdown([a, b]).splitlines()
    assert "today alone" in lines[0] and "map rays alone" in lines[0]
    orchard = next(line for line in lines if "shipped/orchard" in line)
    assert "70.0 [" in orchard and "95.0 %, 5.0 %, 0.0 %, 0.855" in orchard
    farmyard = next(line for line in lines if "held_out/farmyard" in line)
    assert farmyard.endswith("|  |")  # the second result has no such row


def test_rect_world_fields_are_the_rectangle_layouts_in_metres() -> None:
    from rsac_rl.envs.layouts import RandomLayoutSpec, random_layout

    field = gf.rect_world_field("touching", 1_000_000)
    units = random_layout(1_000_000, RandomLayoutSpec(generator="touching")).obstacles
    assert (field.width, field.height) == (120.0, 120.0)
    assert [tuple(r) for r in field.rectangles] == [tuple(v * 0.2 for v in r) for r in units]
