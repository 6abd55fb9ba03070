"""``rsac-report grid-times`` (:mod:`rsac_rl.analysis.grid_times`): a grid's wall time from its runs' start and end
files, counting only the runs that ran in the last invocation (a re-run grid returns finished runs as they are);
and ``benchmarks/grid_times.py``, its earlier name, giving the same output."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from fixtures.scripts import load_benchmark

from rsac_rl.analysis.grid_times import grid_times, grids_times
from rsac_rl.cli.report import main

ROOT = Path(__file__).resolve().parents[1]
T0 = 1_000_000.0


def _run(sweep: Path, name: str, start: float, end: float | None, wall: float = 10.0) -> None:
    run = sweep / name
    (run / ".hydra").mkdir(parents=True)
    overrides = run / ".hydra" / "overrides.yaml"
    overrides.write_text("- seed=0\n")
    os.utime(overrides, (start, start))
    if end is not None:
        (run / "eval.json").write_text(json.dumps({"train_wall_s": wall}))
        os.utime(run / "eval.json", (end, end))


@pytest.fixture
def grids(tmp_path: Path) -> tuple[Path, Path]:
    """``grid``: a run finished before this invocation, one that ran (90 s), one unfinished; ``again``: one run,
    finished before."""
    sweep = tmp_path / "grid"
    _run(sweep, "0", T0, T0 - 3600)  # finished an hour before this invocation: returned as it was
    _run(sweep, "1", T0 + 6, T0 + 96, wall=90.0)  # ran: 6 s after the first job's start, 90 s long
    _run(sweep, "2", T0 + 7, None)  # unfinished
    nothing_ran = tmp_path / "again"
    _run(nothing_ran, "0", T0, T0 - 60)
    return sweep, nothing_ran


def test_wall_time_counts_only_the_runs_that_ran(grids: tuple[Path, Path]) -> None:
    sweep, nothing_ran = grids
    out = grid_times(sweep)
    assert out["dir"] == str(sweep.resolve())
    assert (out["runs"], out["finished"], out["finished_before"]) == (3, 2, 1)
    assert out["wall_min"] == 1.6  # (t0 + 96 - t0) / 60, not negative and not from run 0's old end
    assert out["run_train_wall_s_sum"] == 100.0  # both finished runs' own train_wall_s
    assert grid_times(nothing_ran)["wall_min"] is None


def test_copies_and_borrowed_pretrainings_count_apart(tmp_path: Path) -> None:
    sweep = tmp_path / "grid"
    _run(sweep, "0", T0, T0 + 60, wall=50.0)
    _run(sweep, "1", T0 + 1, T0 + 120, wall=400.0)  # a copy: its source's time
    (sweep / "1" / "reused.json").write_text("{}")
    _run(sweep, "2", T0 + 2, T0 + 90, wall=30.0)  # started from run 0's pre-training
    (sweep / "2" / "pretraining_reused.json").write_text("{}")
    out = grid_times(sweep)
    assert (out["finished"], out["reused"], out["borrowed_pretraining"], out["wall_min"]) == (3, 1, 1, 2.0)
    assert (out["run_train_wall_s_sum"], out["borrowing_run_train_wall_s_sum"]) == (50.0, 30.0)
    assert grid_times(tmp_path / "none") == {"runs": 0, "note": "no run dirs (no .hydra/overrides.yaml below it)"}


def test_subcommand_and_script_write_the_json(grids: tuple[Path, Path], tmp_path: Path, monkeypatch, capsys):
    """``rsac-report grid-times DIRS`` prints one JSON object per grid name; ``benchmarks/grid_times.py DIRS``
    prints the same bytes; without DIRS every dir of ``multirun/paper``."""
    sweep, nothing_ran = grids
    assert main(["grid-times", str(sweep), str(nothing_ran)]) == 0
    text = capsys.readouterr().out
    assert json.loads(text) == grids_times([sweep, nothing_ran])
    assert json.loads(text)["benchmark"] == "grid_times" and list(json.loads(text)["grids"]) == ["grid", "again"]
    monkeypatch.setattr(sys, "argv", ["grid_times.py", str(sweep), str(nothing_ran)])
    with pytest.raises(SystemExit) as e:
        load_benchmark("grid_times").main()
    assert e.value.code == 0 and capsys.readouterr().out == text
    paper = tmp_path / "cwd" / "multirun" / "paper"
    _run(paper / "b", "0", T0, T0 + 30)
    _run(paper / "a", "0", T0, T0 + 60)
    monkeypatch.chdir(tmp_path / "cwd")
    assert main(["grid-times"]) == 0
    assert list(json.loads(capsys.readouterr().out)["grids"]) == ["a", "b"]


def test_grid_times_loads_no_torch(grids: tuple[Path, Path]) -> None:
    code = (
        "import sys; from rsac_rl.cli.report import main; "
        "r = main(sys.argv[1:]); print('torch' in sys.modules); sys.exit(r)"
    )
    p = subprocess.run(
        [sys.executable, "-c", code, "grid-times", str(grids[0])], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert p.returncode == 0, p.stderr[-2000:]
    assert p.stdout.rstrip().endswith("False") and '"wall_min": 1.6' in p.stdout
