"""Experiment grids through Hydra launchers (joblib, submitit_local) at smoke budgets, then rsac-report."""

from __future__ import annotations

import subprocess

import pytest
from smoke import BIN, ENV, tiny

from rsac_rl.cli.report import main as report_main

TINY = tiny(collector__total_frames=128, algo__pretrain_steps=10, expert__frames=256)
# two jobs per grid (command-line sweeps override the experiment's own sweep axes); one grid in the fast suite:
# joblib, two algorithms and the report (a grid costs ~30-60 s of process starts, the trainings ~3 s)
GRIDS = {
    "compare": ["algo=dqn,rsac", "env=static", "seed=0"],
}
#: the other grids (behind make test-slow; every make paper grid's config composes and validates in the fast
#: tests/test_reuse.py::test_every_make_paper_grid_composes, and reports group arms in tests/test_report.py)
SLOW_GRIDS = {
    "ablation": ["+arm=full,no_multistep", "seed=0"],
    "paper_static": ["env.target=[500,500],[600,600]", "seed=0"],
    "paper_dynamic": ["env.target=[500,500],[600,600]", "seed=0", "eval.episodes=2"],
    "nstep": ["algo.n_step=1,5", "seed=0"],
    "mechanisms_headings": ["+arm=full,no_residual", "seed=0"],
    "ablation_dynamic": ["+arm=no_residual,no_multistep", "seed=0", "eval.episodes=2"],
    "ablation_no_expert": ["+arm=full,no_residual", "seed=0", "collector.init_random_frames=64"],
}


@pytest.mark.parametrize(
    "grid", [*sorted(GRIDS), *(pytest.param(g, marks=pytest.mark.slow) for g in sorted(SLOW_GRIDS))]
)
def test_smoke_grid_through_joblib_and_report(tmp_path, grid):
    sweep = tmp_path / grid
    cmd = [
        str(BIN / "rsac-train"),
        "-m",
        f"+experiment={grid}",
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        *{**GRIDS, **SLOW_GRIDS}[grid],
        *TINY,
        f"hydra.sweep.dir={sweep}",
    ]
    p = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    assert sorted(f.parent.name for f in sweep.glob("*/eval.json")) == ["0", "1"]
    out = tmp_path / "report"  # the report in this process (its main(); a process start costs ~8 s here)
    assert report_main([str(sweep), "--out", str(out)]) == 0
    md = (out / "report.md").read_text()
    assert "Path length" in md or "Path Length" in md
    pngs = sorted(f.name for f in out.glob("*.png"))
    assert any(n.startswith("paths") for n in pngs) and "reward_curves.png" in pngs and "td_error_curves.png" in pngs
    assert all((out / n).stat().st_size > 1000 for n in pngs)


def _two_seed_multirun(tmp_path, *launcher: str) -> None:
    sweep = tmp_path / "sweep"
    cmd = [str(BIN / "rsac-train"), "-m", *launcher, "seed=0,1", *TINY, "eval.plots=false", f"hydra.sweep.dir={sweep}"]
    p = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    assert sorted(f.parent.name for f in sweep.glob("*/eval.json")) == ["0", "1"]


@pytest.mark.slow  # ~25 s: make test-slow (the joblib grids above stay in the fast suite)
def test_submitit_local_multirun(tmp_path):
    _two_seed_multirun(tmp_path, "hydra/launcher=submitit_local")


def test_ray_local_multirun(tmp_path):
    """The optional Ray launcher (``pip install -e '.[ray]'``): a local Ray cluster runs both jobs."""
    pytest.importorskip("hydra_plugins.hydra_ray_launcher")
    _two_seed_multirun(tmp_path, "hydra/launcher=ray", "+hydra.launcher.ray.init.num_cpus=2")
