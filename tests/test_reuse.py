"""``reuse_runs``: a run with the same config (tags aside) and code as a finished run copies it instead of
training; which of make paper's grids share runs."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
from fixtures.budgets import tiny_overrides
from fixtures.configs import compose_config
from fixtures.scripts import load_benchmark
from hydra import compose, initialize_config_dir
from smoke import run_cli

from rsac_rl import experiments
from rsac_rl.config_checks import validate
from rsac_rl.configs import conf_dir, register_configs
from rsac_rl.training.reuse import run_fingerprint

register_configs()


def fingerprint(*overrides: str) -> dict:
    return run_fingerprint(compose_config(*overrides))


def test_fingerprints_of_make_papers_overlapping_grids():
    full = fingerprint("+experiment=ablation", "+arm=full", "seed=3")
    assert fingerprint("+experiment=paper_static", "env.target=[500,500]", "seed=3") == full
    assert fingerprint("+experiment=nstep", "algo.n_step=5", "seed=3") == full
    assert fingerprint("+experiment=compare", "algo=rsac", "env=static", "seed=3") == full
    assert fingerprint("+experiment=ablation", "+arm=full", "seed=3", "reuse_runs=/x", "resume=false") == full
    assert fingerprint("+experiment=nstep", "algo.n_step=1", "seed=3") == fingerprint(
        "+experiment=ablation", "+arm=no_multistep", "seed=3"
    )
    assert fingerprint("+experiment=mechanisms_headings", "+arm=full", "seed=3") == fingerprint(
        "+experiment=expert_quality", "expert.kind=headings", "seed=3"
    )
    # what changes the computation changes the fingerprint
    assert fingerprint("+experiment=ablation", "+arm=full", "seed=4")["config"] != full["config"]
    assert fingerprint("+experiment=nstep", "algo.n_step=10", "seed=3")["config"] != full["config"]
    assert fingerprint("+experiment=expert_quality", "expert.kind=bug", "seed=3")["config"] != full["config"]
    assert fingerprint("+experiment=ablation", "+arm=full", "seed=3", "threads=2")["config"] != full["config"]
    # every 12k-frame grid evaluates its pre-trained policy too, so expert_quality's exact arm is paper_static's
    # run; without that evaluation it is another output
    assert fingerprint("+experiment=expert_quality", "expert.kind=exact", "seed=3") == full
    assert fingerprint("+experiment=ablation_dynamic", "+arm=full", "seed=3") == fingerprint(
        "+experiment=paper_dynamic", "env.target=[500,500]", "seed=3"
    )
    assert fingerprint("+experiment=ablation", "+arm=full", "seed=3", "eval.pretrained=false") != full
    assert set(full) == {"config", "files", "code", "torch", "packages", "cpu"}


def test_every_make_paper_grid_composes():
    """The first and last job of every grid of ``make paper`` compose and validate (the grids' smoke runs are
    behind ``make test-slow``)."""
    grids = experiments.PAPER_GRIDS
    assert len(grids) == 10 and grids[0] == "paper_static" and grids[-1] == "ablation_generalist"
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        for grid in grids:
            jobs = experiments.jobs(grid)
            for overrides in (jobs[0], jobs[-1]):
                cfg = compose("config", overrides=overrides)
                validate(cfg)
                assert cfg.experiment == grid and cfg.seed in (0, 4)


@pytest.mark.slow  # composes all 230 jobs: ~45 s
def test_35_of_make_papers_230_runs_are_repeats():
    """The repeats README and Makefile name are what ``benchmarks/paper_reuse.py`` finds."""
    seen, copies, runs = set(), 0, 0
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        for grid in experiments.PAPER_GRIDS:
            for overrides in experiments.jobs(grid):
                key = run_fingerprint(compose("config", overrides=overrides))["config"]
                copies, runs = copies + (key in seen), runs + 1
                seen.add(key)
    assert (runs, copies) == (230, 35)


def test_paper_compute_counts_the_updates_a_run_makes(tmp_path, monkeypatch):
    """``benchmarks/paper_compute.py`` counts a run's RL updates by the trainer's rule: a real tiny run with
    random warm-up frames logs one ``train/loss`` row per collector batch that updated, each of
    ``int(frames_per_batch * utd_ratio)`` updates."""
    paper_compute = load_benchmark("paper_compute")
    overrides = tiny_overrides(eval__max_steps=50, collector__init_random_frames=128, algo__expert_pretrain="false")
    run = tmp_path / "run"
    p = run_cli("rsac-train", run, *overrides, "algo.expert_ratio=0", "algo.bc_weight=0", cwd=tmp_path)
    assert p.returncode == 0, p.stderr[-3000:]
    rows = (run / "logs" / "train" / "scalars" / "train" / "loss.csv").read_text().strip().splitlines()
    register_configs()
    cfg = compose_config(*overrides, "algo.expert_ratio=0", "algo.bc_weight=0")
    assert paper_compute.rl_updates(cfg) == len(rows) * int(64 * 0.1) == 3 * 6  # batches 2-4 of 4 update
    assert paper_compute.pretrain_steps(cfg) == 0
    cfg.algo.expert_pretrain, cfg.expert.dagger_rounds, cfg.expert.dagger_steps = True, 2, 5
    assert paper_compute.pretrain_steps(cfg) == 20 + 2 * 5


def test_a_run_of_the_same_config_and_code_is_copied_not_trained(tmp_path):
    runs = tmp_path / "runs"
    tiny = tiny_overrides(eval__max_steps=100, collector__total_frames=64, expert__frames=256, algo__pretrain_steps=10)

    def train(name: str, *overrides: str) -> Path:
        run = runs / name
        p = run_cli("rsac-train", run, *tiny, *overrides, f"reuse_runs={runs}", cwd=tmp_path)
        assert p.returncode == 0, p.stderr[-3000:]
        return run

    a = train("a")
    b = train("b", "+arm=full")  # a's config under another tag
    assert not (a / "reused.json").exists()
    assert json.loads((b / "reused.json").read_text())["source"] == str(a.resolve())
    assert json.loads((b / "eval.json").read_text()) == json.loads((a / "eval.json").read_text())
    record = json.loads((b / "reused.json").read_text())
    assert record["fingerprint"] == json.loads((a / "fingerprint.json").read_text())
    assert not (b / "fingerprint.json").exists()  # a copy is no source
    assert os.path.samefile(b / "checkpoints" / "last.pt", a / "checkpoints" / "last.pt")  # hard-linked
    curve = Path("logs", "train", "scalars", "eval", "success.csv")
    assert (b / curve).read_text() == (a / curve).read_text() and not os.path.samefile(b / curve, a / curve)
    assert "arm: full" in (b / ".hydra" / "config.yaml").read_text()  # its own tags
    assert "reusing" in (b / "train.log").read_text()
    # re-running: the finished source is returned as it is (not evaluated again, not replaced by its copy) and
    # stays a source; the copy, too, is returned as it is
    fp, evaluated = (a / "fingerprint.json").read_text(), (a / "eval.json").stat().st_mtime_ns
    train("a")
    assert not (a / "reused.json").exists() and (a / "fingerprint.json").read_text() == fp
    assert (a / "eval.json").stat().st_mtime_ns == evaluated and "not trained" in (a / "train.log").read_text()
    # resume=false trains it again, from the start: the same numbers (same config, code and machine)
    before = json.loads((a / "eval.json").read_text())
    train("a", "resume=false")
    assert (a / "eval.json").stat().st_mtime_ns != evaluated
    assert json.loads((a / "eval.json").read_text())["targets"] == before["targets"]
    assert (a / "fingerprint.json").read_text() == fp
    copied = (b / "eval.json").stat().st_mtime_ns
    train("b", "+arm=full")
    assert (b / "eval.json").stat().st_mtime_ns == copied
    train("b", "+arm=full", "resume=false")  # starts over: with reuse_runs, a fresh copy of the same source
    assert (b / "eval.json").stat().st_mtime_ns != copied
    assert json.loads((b / "reused.json").read_text())["source"] == str(a.resolve())
    # a copy whose config changed since is emptied and trained
    b = train("b", "+arm=full", "eval.max_steps=90")
    assert not (b / "reused.json").exists() and json.loads((b / "fingerprint.json").read_text()) != json.loads(fp)
    assert not os.path.samefile(b / "checkpoints" / "last.pt", a / "checkpoints" / "last.pt")
