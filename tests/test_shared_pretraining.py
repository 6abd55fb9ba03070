"""One pre-training shared by runs that differ only in the RL phase (``reuse_runs``,
``rsac_rl/training/shared_pretraining.py``): a borrowing run ends where training alone would have."""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch
from fixtures.budgets import tiny_overrides
from fixtures.configs import compose_config
from smoke import run_cli

from rsac_rl.configs import register_configs
from rsac_rl.training.shared_pretraining import pretraining_fingerprint

register_configs()


def fingerprint(*overrides: str) -> dict:
    return pretraining_fingerprint(compose_config(*overrides))


def test_which_of_make_papers_arms_share_a_pretraining():
    static = fingerprint("+experiment=paper_static", "env.target=[500,500]", "seed=2")
    assert fingerprint("+experiment=nstep", "algo.n_step=1", "seed=2") == static
    assert fingerprint("+experiment=nstep", "algo.n_step=10", "seed=2") == static
    assert fingerprint("+experiment=expert_quality", "expert.kind=exact", "seed=2") == static  # eval.pretrained
    dynamic = fingerprint("+experiment=paper_dynamic", "env.target=[500,500]", "seed=2")
    assert fingerprint("+experiment=ablation_dynamic", "+arm=n_step_10", "seed=2") == dynamic
    assert fingerprint("+experiment=compare", "algo=rsac", "env=dynamic", "seed=2") == dynamic
    headings = fingerprint("+experiment=expert_quality", "expert.kind=headings", "seed=2")
    assert fingerprint("+experiment=mechanisms_headings", "+arm=no_multistep", "seed=2") == headings
    # what the pre-training reads keeps runs apart: the network, the seed, the expert, the field, the lr
    for other in (
        ("+experiment=ablation", "+arm=no_residual", "seed=2"),
        ("+experiment=paper_static", "env.target=[500,500]", "seed=3"),
        ("+experiment=expert_quality", "expert.kind=bug", "seed=2"),
        ("+experiment=paper_static", "env.target=[600,600]", "seed=2"),
        ("+experiment=paper_static", "env.target=[500,500]", "seed=2", "algo.lr=1e-3"),
        ("+experiment=paper_static", "env.target=[500,500]", "seed=2", "algo.alpha_init=0.1"),
    ):
        assert fingerprint(*other)["config"] != static["config"], other


def _scalars(run: Path) -> dict:
    """curves.json without the wall-clock timings."""
    curves = json.loads((run / "curves.json").read_text())
    return {k: v for k, v in curves.items() if not k.startswith("time/")}


def test_a_run_that_borrows_a_pretraining_ends_as_if_it_had_its_own(tmp_path):
    runs = tmp_path / "runs"
    tiny = tiny_overrides(eval__max_steps=100, collector__total_frames=192, algo__pretrain_steps=30)

    def train(run: Path, *overrides: str) -> Path:
        p = run_cli("rsac-train", run, *tiny, *overrides, cwd=tmp_path)
        assert p.returncode == 0, p.stderr[-3000:]
        return run

    lender = train(runs / "n5", "algo.n_step=5", f"reuse_runs={runs}")
    borrower = train(runs / "n1", "algo.n_step=1", f"reuse_runs={runs}")
    alone = train(tmp_path / "alone" / "n1", "algo.n_step=1")
    assert (lender / "pretraining.json").is_file() and not (alone / "pretraining.json").exists()
    note = json.loads((borrower / "pretraining_reused.json").read_text())
    assert note["source"] == str(lender.resolve())
    assert os.path.samefile(borrower / "checkpoints" / "demos.pt", lender / "checkpoints" / "demos.pt")
    assert "not collected or pre-trained" in (borrower / "train.log").read_text()
    # its pretrained.pt: the lender's networks under its own config
    own, lent = (torch.load(r / "checkpoints" / "pretrained.pt", weights_only=False) for r in (borrower, lender))
    assert own["cfg"]["algo"]["n_step"] == 1 and lent["cfg"]["algo"]["n_step"] == 5
    assert all(torch.equal(own["loss"][k], lent["loss"][k]) for k in lent["loss"])
    # bit for bit the n = 1 run trained alone: final evaluation, every curve (pre-training losses included)
    ev = [json.loads((r / "eval.json").read_text()) for r in (borrower, alone, lender)]
    for e in ev:
        e.pop("train_wall_s"), e.pop("eval_wall_s")
    assert ev[0] == ev[1]
    assert _scalars(borrower) == _scalars(alone)
    assert _scalars(borrower)["pretrain/bc_loss"] == _scalars(lender)["pretrain/bc_loss"]
    assert _scalars(borrower)["train/loss_qvalue"] != _scalars(lender)["train/loss_qvalue"]  # its own RL phase
    # another network pre-trains on its own; a run resumed from its state.pt keeps its own pre-training
    other = train(runs / "h16", "algo.n_step=1", "model.hidden=16", f"reuse_runs={runs}")
    assert not (other / "pretraining_reused.json").exists() and (other / "pretraining.json").is_file()
    (borrower / "fingerprint.json").unlink()  # not a finished run of this code: it resumes from its state.pt
    train(runs / "n1", "algo.n_step=1", f"reuse_runs={runs}")
    assert "resumed from" in (borrower / "train.log").read_text()
    # a lender's run dir started over with another pre-training is no source of the old one any more
    train(runs / "n5", "algo.n_step=5", "algo.pretrain_lr=1e-3", "resume=false")
    assert not (lender / "pretraining.json").exists()
    late = train(runs / "late", "algo.n_step=10", f"reuse_runs={runs}")
    assert not (late / "pretraining_reused.json").exists() and (late / "pretraining.json").is_file()
