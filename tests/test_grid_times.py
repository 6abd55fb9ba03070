"""``benchmarks/grid_times.py``: a grid's wall time from its runs' start and end files, counting only the runs
that ran in the last invocation (a re-run grid returns finished runs as they are)."""

from __future__ import annotations

import json
import os
from pathlib import Path

from fixtures.scripts import load_benchmark


def _run(sweep: Path, name: str, start: float, end: float | None, wall: float = 10.0) -> None:
    run = sweep / name
    (run / ".hydra").mkdir(parents=True)
    overrides = run / ".hydra" / "overrides.yaml"
    overrides.write_text("- seed=0\n")
    os.utime(overrides, (start, start))
    if end is not None:
        (run / "eval.json").write_text(json.dumps({"train_wall_s": wall}))
        os.utime(run / "eval.json", (end, end))


def test_wall_time_counts_only_the_runs_that_ran(tmp_path: Path) -> None:
    grid = load_benchmark("grid_times")
    t0 = 1_000_000.0
    sweep = tmp_path / "grid"
    _run(sweep, "0", t0, t0 - 3600)  # finished an hour before this invocation: returned as it was
    _run(sweep, "1", t0 + 6, t0 + 96, wall=90.0)  # ran: 6 s after the first job's start, 90 s long
    _run(sweep, "2", t0 + 7, None)  # unfinished
    out = grid.grid_times(sweep)
    assert out["dir"] == str(sweep.resolve())
    assert (out["runs"], out["finished"], out["finished_before"]) == (3, 2, 1)
    assert out["wall_min"] == 1.6  # (t0 + 96 - t0) / 60, not negative and not from run 0's old end
    assert out["run_train_wall_s_sum"] == 100.0  # both finished runs' own train_wall_s
    nothing_ran = tmp_path / "again"
    _run(nothing_ran, "0", t0, t0 - 60)
    assert grid.grid_times(nothing_ran)["wall_min"] is None
