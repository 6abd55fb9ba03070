"""``rsac-report before-after`` (:mod:`rsac_rl.analysis.before_after`): the before / after RL tables README and
``make paper`` quote, on a hand-made sweep (two arms, two seeds) whose numbers are checked by hand; and
``benchmarks/expert_quality_grid.py``, its earlier name, giving the same output."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from fixtures.scripts import load_benchmark
from omegaconf import OmegaConf

from rsac_rl.analysis import before_after as ba
from rsac_rl.analysis.runs import load_pretrained_eval
from rsac_rl.cli.errors import PREFIX
from rsac_rl.cli.report import main

ROOT = Path(__file__).resolve().parents[1]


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


@pytest.fixture
def expert_json(tmp_path: Path) -> Path:
    """An expert-quality result holding the exact expert's ratio at (500, 500)."""
    path = tmp_path / "x"
    path.write_text(json.dumps({"kinds": {"exact": {"summary": {"ratio_500_500": 1.006}}}}))
    return path


def _argv(sweep: Path, expert_json: Path, md: Path) -> list[str]:
    ref = ["--group", "arm", "--reference", "full"]
    return [str(sweep), *ref, "--expert-json", str(expert_json), "--markdown", str(md)]


def test_tables_by_hand(sweep: Path, expert_json: Path, tmp_path: Path, capsys) -> None:
    md = tmp_path / "t.md"
    assert main(["before-after", *_argv(sweep, expert_json, md)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["benchmark"], out["sweep"], out["group"]) == ("expert_quality_grid", [str(sweep)], "arm")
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
    # the library gives the subcommand's table
    lib = ba.before_after([sweep], "arm", "full", None, expert_json)
    assert lib == out and ba.markdown(lib, "full") == md.read_text()


def test_the_benchmark_script_is_the_subcommand(sweep: Path, expert_json: Path, tmp_path: Path, monkeypatch, capsys):
    """``benchmarks/expert_quality_grid.py ARGS`` (the commands of benchmarks/results/) writes what
    ``rsac-report before-after ARGS`` writes, byte for byte."""
    assert main(["before-after", *_argv(sweep, expert_json, tmp_path / "a.md")]) == 0
    by_subcommand = capsys.readouterr().out
    monkeypatch.setattr(sys, "argv", ["expert_quality_grid.py", *_argv(sweep, expert_json, tmp_path / "b.md")])
    with pytest.raises(SystemExit) as e:
        load_benchmark("expert_quality_grid").main()
    assert e.value.code == 0 and capsys.readouterr().out == by_subcommand
    assert (tmp_path / "a.md").read_bytes() == (tmp_path / "b.md").read_bytes()


def test_a_reference_that_is_no_arm_is_an_error(sweep: Path, capsys) -> None:
    assert main(["before-after", str(sweep), "--group", "arm", "--reference", "n_step=5"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "none of the groups ['full', 'n1']" in captured.err
    assert captured.err.startswith(PREFIX + "rsac-report before-after: ") and captured.err.count("\n") == 1
    with pytest.raises(ValueError, match=r"none of the groups \['full', 'n1'\]"):
        ba.before_after([sweep], "arm", "n_step=5")


def test_no_runs_or_no_dir_is_one_error_line(tmp_path: Path, capsys) -> None:
    (tmp_path / "empty" / "0").mkdir(parents=True)
    assert main(["before-after", str(tmp_path / "empty")]) == 2
    assert "no run with an eval.json one level below" in capsys.readouterr().err
    assert main(["before-after", str(tmp_path / "missing")]) == 2
    assert "missing: no such directory" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:  # argparse's choices: exits, as plain rsac-report's bad options do
        main(["before-after", str(tmp_path / "empty"), "--group", "seed"])
    assert e.value.code == 2
    assert capsys.readouterr().err.startswith(PREFIX + "rsac-report before-after: argument --group")


def test_bad_arguments_answer_before_torch_loads(tmp_path: Path) -> None:
    code = (
        "import sys; from rsac_rl.cli.report import main; "
        "r = main(sys.argv[1:]); print('torch' in sys.modules); sys.exit(r)"
    )
    p = subprocess.run(
        [sys.executable, "-c", code, "before-after", str(tmp_path / "missing")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2 and p.stdout.strip() == "False", p.stderr[-2000:]
    assert p.stderr.startswith(PREFIX) and "no such directory" in p.stderr


def test_runs_one_level_below_in_path_order(tmp_path: Path) -> None:
    """The table's runs: each sweep's job dirs (not deeper run dirs), pooled in path order (``10/`` before
    ``2/``: the order the bootstrap saw the seeds in when the tables of benchmarks/results/ were made)."""
    row = {"500,500": _row(1.0, 1.0)}
    for name in ("2", "10", "0"):
        _run(tmp_path / "s", name, "full", int(name), row, row)
    _run(tmp_path / "t", "1", "full", 1, row, row)
    _run(tmp_path / "s" / "0", "nested", "full", 99, row, row)  # a run dir inside a job: not a job of the sweep
    dirs = ba.sweep_run_dirs([tmp_path / "t", tmp_path / "s"])
    assert [(p.parent.name, p.name) for p in dirs] == [("s", "0"), ("s", "10"), ("s", "2"), ("t", "1")]
    runs, _ = ba.load_groups([tmp_path / "s"], "arm", None)
    assert [r["seed"] for r in runs["full"]] == [0, 10, 2]


def test_cells_round_once() -> None:
    """A table cell rounds the estimate once, to 3 decimals: -0.00147 prints -0.001 (rounding to 4 decimals
    first gave -0.0015 and then -0.002, as it did in README's n-step row)."""
    cell = ba.ci([-0.00147, -0.00147, -0.00147])
    assert cell["point"] == pytest.approx(-0.00147)
    assert ba.cell(cell, signed=True) == "-0.001 [-0.001, -0.001]"


def test_a_run_without_a_pretrained_evaluation_has_none_before(sweep: Path, expert_json: Path) -> None:
    """``eval_pretrained.json`` is read by :func:`rsac_rl.analysis.runs.load_pretrained_eval` (None without one):
    such a run's pre-trained figures are None, and the CIs before RL count the other runs only."""
    assert load_pretrained_eval(sweep / "0") is not None
    (sweep / "0" / "eval_pretrained.json").unlink()
    assert load_pretrained_eval(sweep / "0") is None
    full = ba.before_after([sweep], "arm", row="600,600", expert_json=expert_json)["kinds"]["full"]
    assert full["per_seed"]["pretrained"] == [None, 1.1] and full["pretrained_success"] == [None, 0.0]
    assert full["pretrained_ratio"]["point"] == pytest.approx(1.1) and full["rl_change"]["point"] == pytest.approx(0.1)
