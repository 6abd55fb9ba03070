"""``benchmarks/expert_quality_grid.py``: the before / after RL tables README and ``make paper`` quote, on a
hand-made sweep (two arms, two seeds) whose numbers are checked by hand."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest
from fixtures.scripts import BENCHMARKS, load_benchmark
from omegaconf import OmegaConf

SCRIPT = BENCHMARKS / "expert_quality_grid.py"


def _module():
    return load_benchmark(SCRIPT)


def _row(ratio: float | None, success: float, collision: float = 0.0) -> dict:
    return {"optimality_ratio": ratio, "success_rate": success, "spl": success / (ratio or 1.0),
            "collision_rate": collision}  # fmt: skip


def _run(sweep: Path, name: str, arm: str, seed: int, before: dict, after: dict) -> None:
    run = sweep / name
    (run / ".hydra").mkdir(parents=True)
    cfg = {"arm": arm, "seed": seed, "expert": {"kind": "exact"}, "env": {}}
    OmegaConf.save(OmegaConf.create(cfg), run / ".hydra" / "config.yaml")
    (run / "eval.json").write_text(json.dumps({"targets": after}))
    (run / "eval_pretrained.json").write_text(json.dumps({"targets": before}))


@pytest.fixture
def sweep(tmp_path: Path) -> Path:
    """Arms ``full`` and ``n1``, seeds 0 and 1, at target ``500,500`` plus a second fixed row ``600,600``."""
    s = tmp_path / "sweep"
    key, other = "500,500", "600,600"
    _run(
        s, "0", "full", 0, {key: _row(1.01, 1.0), other: _row(1.1, 1.0)}, {key: _row(1.02, 1.0), other: _row(None, 0.0)}
    )
    _run(
        s, "1", "full", 1, {key: _row(1.03, 1.0), other: _row(1.1, 0.0)}, {key: _row(1.03, 1.0), other: _row(1.2, 1.0)}
    )
    _run(
        s,
        "2",
        "n1",
        0,
        {key: _row(1.01, 1.0), other: _row(1.1, 1.0)},
        {key: _row(1.05, 1.0, 0.0), other: _row(1.1, 1.0)},
    )
    _run(
        s,
        "3",
        "n1",
        1,
        {key: _row(1.03, 1.0), other: _row(1.1, 0.0)},
        {key: _row(None, 0.0, 1.0), other: _row(1.1, 1.0)},
    )
    return s


def test_tables_by_hand(sweep: Path, tmp_path: Path, monkeypatch, capsys):
    md = tmp_path / "t.md"
    argv = [
        str(SCRIPT),
        str(sweep),
        "--group",
        "arm",
        "--reference",
        "full",
        "--expert-json",
        "x",
        "--markdown",
        str(md),
    ]
    (tmp_path / "x").write_text(json.dumps({"kinds": {"exact": {"summary": {"ratio_500_500": 1.006}}}}))
    monkeypatch.setattr(sys, "argv", [a if a != "x" else str(tmp_path / "x") for a in argv])
    _module().main()
    out = json.loads(capsys.readouterr().out)
    full, n1 = out["kinds"]["full"], out["kinds"]["n1"]
    # 2 runs: means (IQM from 5 on); RL's change is paired per run: (+0.01, 0.00) -> +0.005
    assert full["pretrained_ratio"]["point"] == pytest.approx(1.02) and full["after_rl_ratio"][
        "point"
    ] == pytest.approx(1.025)
    assert full["rl_change"]["point"] == pytest.approx(0.005) and full["rl_change"]["stat"] == "mean"
    assert full["expert_ratio"] == 1.006 and full["after_rl_shorter_than_expert"] == 0
    # n1 arrives in one seed: its ratio is that seed's, its paired difference from full seed 0's 1.05 - 1.02
    assert n1["after_rl_ratio_runs"] == 1 and n1["after_rl_ratio"]["point"] == pytest.approx(1.05)
    assert n1["after_rl_minus_full"]["point"] == pytest.approx(0.03)
    assert n1["after_rl_success_minus_full"]["point"] == pytest.approx(-0.5)  # (0 + -1) / 2
    assert n1["rl_change_collision_rate"]["point"] == pytest.approx(0.5)
    # fixed targets reached (success 1.0 on any non-random row): full seed 0 before 2, after 1; seed 1: 1 -> 2
    assert full["fixed_targets_reached"] == [[2, 1], [1, 2]]
    assert full["fixed_targets_reached_after_rl"]["point"] == pytest.approx(1.5)
    assert n1["after_rl_fixed_targets_minus_full"]["point"] == pytest.approx(0.0)  # (2 - 1) + (1 - 2)
    table = md.read_text().splitlines()
    assert len(table) == 4 and table[2].startswith("| full | 2 | 1.006 | 1.020 [")
    assert "1.050 [1.050, 1.050] (1/2)" in table[3] and "+0.030 [+0.030, +0.030]" in table[3]


def test_a_reference_that_is_no_arm_is_an_error(sweep: Path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", [str(SCRIPT), str(sweep), "--group", "arm", "--reference", "n_step=5"])
    with pytest.raises(SystemExit):
        _module().main()
    assert "none of the groups ['full', 'n1']" in capsys.readouterr().err


def test_cells_round_once() -> None:
    """A table cell rounds the estimate once, to 3 decimals: -0.00147 prints -0.001 (rounding to 4 decimals
    first gave -0.0015 and then -0.002, as it did in README's n-step row)."""
    grid = _module()
    cell = grid.ci([-0.00147, -0.00147, -0.00147])
    assert cell["point"] == pytest.approx(-0.00147)
    assert grid._cell(cell, signed=True) == "-0.001 [-0.001, -0.001]"
