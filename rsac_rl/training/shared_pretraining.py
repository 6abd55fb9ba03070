"""One pre-training shared by the runs whose configs differ only in the RL phase (``reuse_runs``).

A grid's arms often start from the same expert experience and the same pre-training: n = 1, 5 and 10 of the
n-step grid (the critics' pre-training regresses Monte-Carlo returns, the n-step targets come later), the
ablation among moving obstacles against ``paper_dynamic`` at (500, 500), the 8-heading expert's arms against
``expert_quality``. :mod:`~rsac_rl.training.reuse` copies a whole finished run of the same config; where
there is none, a run with ``reuse_runs=DIR`` looks below ``DIR`` for a run whose pre-training had the same
*pre-training fingerprint* and starts its RL phase from that run's demonstrations and pre-trained networks
instead of collecting and pre-training again.

The pre-training fingerprint is :func:`~rsac_rl.training.reuse.run_fingerprint` without the keys that only
the RL phase and the evaluation read (:data:`RL_ONLY_KEYS`). A lending run writes, after its
``checkpoints/pretrained.pt`` and (DAgger-grown) ``checkpoints/demos.pt``, the RNG states at the end of its
pre-training (``checkpoints/pretraining_rng.pt``) and then ``pretraining.json`` (the fingerprint and the
metrics its phases 1-2 logged) last, atomically: a run killed before that lends nothing. A borrowing run
links (or copies) the demos into its own run dir, loads them, the pre-trained networks and the RNG states,
saves its own ``pretrained.pt`` (the same networks, its own config), logs the same metrics (the ``time/*``
ones hold its loading time) and writes ``pretraining_reused.json`` naming its source; from there on it is the
run its own pre-training would have given, bit for bit (``tests/test_shared_pretraining.py`` checks eval.json and curves
of an n = 1 run that borrows from an n = 5 run against the same n = 1 run trained alone). Runs resumed from
a ``state.pt`` reload their own pre-training and neither lend nor borrow; a run dir that collects anew
(``resume=false``, or a crash before its first ``state.pt``) drops its old records first.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase

from rsac_rl.evaluation.checkpoint import atomic_save
from rsac_rl.training.reuse import find_run, link_or_copy, run_fingerprint, write_json

log = logging.getLogger(__name__)

__all__ = [
    "PRETRAINING_FILE",
    "RL_ONLY_KEYS",
    "Pretraining",
    "borrow_pretraining",
    "forget_pretraining",
    "lend_pretraining",
]

#: The lending run's record (fingerprint and phase 1-2 metrics), written last.
PRETRAINING_FILE = "pretraining.json"
#: A borrowing run's note of where its pre-training came from.
BORROWED_FILE = "pretraining_reused.json"
_RNG_FILE = "pretraining_rng.pt"
_SOURCE_FILES = ("demos.pt", "pretrained.pt", _RNG_FILE)  # below a lender's checkpoints/
#: What makes a run dir a lender or a borrower; removed when the run dir starts a fresh phase 1.
_RECORDS = (PRETRAINING_FILE, BORROWED_FILE, f"checkpoints/{_RNG_FILE}")
#: Dotted config keys read only after pre-training (the RL phase, the evaluation, logging, checkpointing):
#: runs that differ only in these share one pre-training.
RL_ONLY_KEYS = (
    "algo.n_step",
    "algo.utd_ratio",
    "algo.bc_weight",
    "algo.bc_online",
    "algo.progress_reward",
    "algo.target_update",
    "algo.per_alpha",
    "algo.per_beta",
    "algo.parallel_update",
    "collector.total_frames",
    "eval",
    "logger",
    "checkpoint_interval",
)


@dataclass
class Pretraining:
    """A finished pre-training to start the RL phase from: ``demos`` ``[N, T]``, the ``pretrained.pt``
    ``record`` (losses' networks, actor, extra state), the phase 1-2 ``metrics`` in logging order, the
    ``rng`` states at its end (:func:`~rsac_rl.training.state.rng_state`)."""

    demos: TensorDictBase
    record: dict[str, Any]
    metrics: list[dict[str, float]]
    rng: dict[str, Any]


def pretraining_fingerprint(cfg: DictConfig) -> dict[str, Any]:
    """:func:`~rsac_rl.training.reuse.run_fingerprint` of ``cfg`` without :data:`RL_ONLY_KEYS`."""
    return run_fingerprint(cfg, drop=RL_ONLY_KEYS)


def shares_pretraining(cfg: DictConfig) -> bool:
    """Whether the run has a pre-training to lend or borrow (expert pre-training with steps) and a
    ``reuse_runs`` directory to look in."""
    a = cfg.algo
    return bool(cfg.get("reuse_runs")) and bool(a.expert_pretrain) and int(a.pretrain_steps) > 0


def forget_pretraining(run_dir: Path) -> None:
    """Remove ``run_dir``'s lender and borrower records (a run dir that starts over collects and pre-trains
    anew: until it lends again it is no source, so no run borrows its new demos with its old weights)."""
    for name in _RECORDS:
        (run_dir / name).unlink(missing_ok=True)


def lend_pretraining(run_dir: Path, cfg: DictConfig, metrics: list[dict[str, float]], rng: dict[str, Any]) -> None:
    """Make ``run_dir``'s finished pre-training (its ``checkpoints/demos.pt`` and ``pretrained.pt`` are written)
    a source: the RNG states, then :data:`PRETRAINING_FILE` last."""
    atomic_save(rng, run_dir / "checkpoints" / _RNG_FILE)
    write_json(run_dir / PRETRAINING_FILE, {"fingerprint": pretraining_fingerprint(cfg), "metrics": metrics})


def borrow_pretraining(cfg: DictConfig, run_dir: Path) -> Pretraining | None:
    """The pre-training of a run below ``cfg.reuse_runs`` with this config's pre-training fingerprint, its
    demos linked (or copied) into ``run_dir/checkpoints`` and ``pretraining_reused.json`` written; None when
    there is none (or the run has no pre-training to share). The caller saves its own ``pretrained.pt`` (the
    record with its own config)."""
    if not shares_pretraining(cfg):
        return None
    fingerprint = pretraining_fingerprint(cfg)

    def complete_source(run: Path, record: dict[str, Any]) -> bool:  # same fingerprint, checkpoints there
        ckpt = run / "checkpoints"
        return record.get("fingerprint") == fingerprint and all((ckpt / n).is_file() for n in _SOURCE_FILES)

    found = find_run(Path(cfg.reuse_runs), PRETRAINING_FILE, complete_source, exclude=run_dir)
    if found is None:
        return None
    src, record = found
    ckpt = run_dir / "checkpoints"
    ckpt.mkdir(parents=True, exist_ok=True)
    link_or_copy(str(src / "checkpoints" / "demos.pt"), str(ckpt / "demos.pt"))
    write_json(run_dir / BORROWED_FILE, {"source": str(src.resolve()), "fingerprint": fingerprint})
    log.info("pre-training from %s (the same pre-training config and code): not collected or pre-trained", src)
    return Pretraining(
        demos=torch.load(ckpt / "demos.pt", weights_only=False),
        record=torch.load(src / "checkpoints" / "pretrained.pt", weights_only=False),
        metrics=record["metrics"],
        rng=torch.load(src / "checkpoints" / _RNG_FILE, weights_only=False),
    )
