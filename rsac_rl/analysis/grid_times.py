"""How long each experiment grid took (``make paper``'s ``report/grid_times.json``, which the report's index
shows beside each grid): runs, wall time from the first run's start to the last run's end, and the runs' own
``train_wall_s`` (sum, median).

A run's start is the mtime of its ``.hydra/overrides.yaml`` (written when the job starts; a re-run or resumed
grid rewrites it, so its wall time then counts from the last start); its end the mtime of its ``eval.json``. A run
whose ``eval.json`` is older than its start finished in an earlier invocation and was returned as it was
(``finished_before``): it has no end in this one, and a grid where every run is such has ``wall_min`` null.
Each grid's entry names its resolved ``dir`` (``rsac-report`` shows a time only for the dir it reports).
Run dirs are found at any depth below the sweep dir. Runs without an ``eval.json`` count as unfinished; runs
copied from an earlier grid (``reused.json``, ``reuse_runs``) count as ``reused`` and their ``train_wall_s`` (the
source's) is left out of the sums and the medians; runs that started from another run's pre-training
(``pretraining_reused.json``) count as ``borrowed_pretraining``, their times summed apart
(``borrowing_run_*``). With two jobs in parallel the wall time is about half the sum of the runs' times.

The command line is ``rsac-report grid-times`` (:mod:`rsac_rl.cli.report`); the JSON's ``benchmark`` key stays
``grid_times``. Only the standard library: no torch import.
"""

from __future__ import annotations

import json
import statistics
from collections.abc import Sequence
from pathlib import Path
from typing import Any

__all__ = ["BENCHMARK", "PAPER_DIR", "grid_times", "grids_times", "paper_sweeps"]

#: The ``benchmark`` key of the JSON (the name of the script that wrote the files of earlier commits).
BENCHMARK = "grid_times"
#: Where ``make paper`` puts its grids (``multirun/paper/<grid>``): the sweeps when none is named.
PAPER_DIR = Path("multirun/paper")


def _train_walls(runs: Sequence[Path]) -> list[float]:
    """The runs' ``train_wall_s`` from their eval.json (those that hold a number)."""
    walls = [json.loads((r / "eval.json").read_text()).get("train_wall_s") for r in runs]
    return [w for w in walls if isinstance(w, int | float)]


def grid_times(sweep: Path) -> dict[str, Any]:
    """The figures of one sweep dir (its run dirs at any depth below it; see the module docstring); ``{"runs": 0,
    "note": ...}`` for a dir without any (or no such dir)."""
    runs = sorted(p.parent.parent for p in sweep.glob("**/.hydra/overrides.yaml"))
    done = [r for r in runs if (r / "eval.json").is_file()]
    if not runs:
        return {"runs": 0, "note": "no run dirs (no .hydra/overrides.yaml below it)"}
    starts = {r: (r / ".hydra" / "overrides.yaml").stat().st_mtime for r in runs}
    ends = [t for r in done if (t := (r / "eval.json").stat().st_mtime) >= starts[r]]  # ran in this invocation
    reused = [r for r in done if (r / "reused.json").is_file()]
    trained = [r for r in done if r not in reused]
    borrowed = {r for r in trained if (r / "pretraining_reused.json").is_file()}
    out: dict[str, Any] = {
        "dir": str(sweep.resolve()),
        "runs": len(runs),
        "finished": len(done),
        "finished_before": len(done) - len(ends),
        "reused": len(reused),
        "borrowed_pretraining": len(borrowed),
        "wall_min": round((max(ends) - min(starts.values())) / 60, 1) if ends else None,
    }
    for name, group in (("run", [r for r in trained if r not in borrowed]), ("borrowing_run", sorted(borrowed))):
        walls = _train_walls(group)
        if walls or name == "run":
            out[f"{name}_train_wall_s_sum"] = round(sum(walls), 1)
            out[f"{name}_train_wall_s_median"] = round(statistics.median(walls), 1) if walls else None
    return out


def paper_sweeps(root: Path = PAPER_DIR) -> list[Path]:
    """Every dir in ``root`` (``make paper``'s grids), sorted; none where ``root`` does not exist."""
    return sorted(p for p in root.glob("*") if p.is_dir())


def grids_times(sweeps: Sequence[Path]) -> dict[str, Any]:
    """``{"benchmark": "grid_times", "grids": {sweep dir's name: its figures (:func:`grid_times`)}}``."""
    return {"benchmark": BENCHMARK, "grids": {sweep.name: grid_times(sweep) for sweep in sweeps}}
