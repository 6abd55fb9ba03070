"""How long each experiment grid took: runs, wall time from the first run's start to the last run's end, and
the runs' own train_wall_s (sum, median). Prints one JSON object.

    python benchmarks/grid_times.py [SWEEP_DIR ...]   (default: every multirun/paper/* of make paper)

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
"""

from __future__ import annotations

import json
import statistics
import sys
from pathlib import Path


def grid_times(sweep: Path) -> dict[str, object]:
    """The figures of one sweep dir (its run dirs one level below)."""
    runs = sorted(p.parent.parent for p in sweep.glob("**/.hydra/overrides.yaml"))
    done = [r for r in runs if (r / "eval.json").is_file()]
    if not runs:
        return {"runs": 0, "note": "no run dirs (no .hydra/overrides.yaml below it)"}
    starts = {r: (r / ".hydra" / "overrides.yaml").stat().st_mtime for r in runs}
    ends = [t for r in done if (t := (r / "eval.json").stat().st_mtime) >= starts[r]]  # ran in this invocation
    reused = [r for r in done if (r / "reused.json").is_file()]
    trained = [r for r in done if r not in reused]
    borrowed = {r for r in trained if (r / "pretraining_reused.json").is_file()}
    out: dict[str, object] = {
        "dir": str(sweep.resolve()),
        "runs": len(runs),
        "finished": len(done),
        "finished_before": len(done) - len(ends),
        "reused": len(reused),
        "borrowed_pretraining": len(borrowed),
        "wall_min": round((max(ends) - min(starts.values())) / 60, 1) if ends else None,
    }
    for name, group in (("run", [r for r in trained if r not in borrowed]), ("borrowing_run", sorted(borrowed))):
        walls = [json.loads((r / "eval.json").read_text()).get("train_wall_s") for r in group]
        walls = [w for w in walls if isinstance(w, int | float)]
        if walls or name == "run":
            out[f"{name}_train_wall_s_sum"] = round(sum(walls), 1)
            out[f"{name}_train_wall_s_median"] = round(statistics.median(walls), 1) if walls else None
    return out


def main() -> None:
    sweeps = [Path(a) for a in sys.argv[1:]] or sorted(p for p in Path("multirun/paper").glob("*") if p.is_dir())
    out: dict[str, object] = {"benchmark": "grid_times", "grids": {}}
    for sweep in sweeps:
        out["grids"][sweep.name] = grid_times(sweep)  # type: ignore[index]
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
