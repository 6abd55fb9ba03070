"""``reuse_runs``: a run with the same config (tags aside) and code as a finished run copies it instead of
training; which of make paper's grids share runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from fixtures.budgets import tiny_overrides
from hydra import compose, initialize_config_dir

from rsac_rl.configs import conf_dir, register_configs
from rsac_rl.training.reuse import run_fingerprint

register_configs()


def fingerprint(*overrides: str) -> dict:
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return run_fingerprint(compose("config", overrides=list(overrides)))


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
    assert fingerprint("+experiment=expert_quality", "expert.kind=exact", "seed=3")["config"] != full["config"]
    assert fingerprint("+experiment=ablation", "+arm=full", "seed=3", "threads=2")["config"] != full["config"]
    # an evaluation of the pre-trained policy is another output: not a copy of paper_static's run
    assert fingerprint("+experiment=expert_quality", "expert.kind=exact", "seed=3") != fingerprint(
        "+experiment=paper_static", "env.target=[500,500]", "seed=3"
    )
    assert set(full) == {"config", "files", "code", "torch", "packages", "cpu"}


def test_a_run_of_the_same_config_and_code_is_copied_not_trained(tmp_path):
    runs = tmp_path / "runs"
    cmd = [str(Path(sys.executable).parent / "rsac-train"), *tiny_overrides(eval__max_steps=100)]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "RL_WARNINGS": "0"}

    def train(name: str, *overrides: str) -> Path:
        run = runs / name
        args = [*cmd, *overrides, f"reuse_runs={runs}", f"hydra.run.dir={run}"]
        p = subprocess.run(args, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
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
    # re-running: the source resumes its own finished state (not replaced by its copy) and stays a source;
    # the copy is returned as it is
    fp = (a / "fingerprint.json").read_text()
    train("a")
    assert not (a / "reused.json").exists() and (a / "fingerprint.json").read_text() == fp
    assert "not trained" in (train("b", "+arm=full") / "train.log").read_text()
    # a copy whose config changed since is emptied and trained
    b = train("b", "+arm=full", "eval.max_steps=90")
    assert not (b / "reused.json").exists() and json.loads((b / "fingerprint.json").read_text()) != json.loads(fp)
    assert not os.path.samefile(b / "checkpoints" / "last.pt", a / "checkpoints" / "last.pt")
