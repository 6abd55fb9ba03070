"""Crash-safe training state: everything a killed ``rsac-train`` needs to continue where it stopped.

``checkpoints/state.pt`` (written atomically with every checkpoint) holds the loss module (actor, critics,
target critics, temperature), the optimizer, the replay buffer (storage, priorities, writer position), the
frame and iteration counters, the best score so far, the in-memory curves, exploration state and the RNG
states (torch global and the training env's generator). Re-running the same command in the same run dir
(``hydra.run.dir=...``, automatic: no flag needed; ``resume=false`` starts over) restores it, so at most one
checkpoint interval of work is lost. Rows the logger wrote after that checkpoint are dropped from the CSV
files, so the curves continue without a gap or a duplicate.

Where every robot is (the env's state, the collector's carrier, the n-step transform's held-back steps: a
``state.pt`` key ``rollout``, :mod:`rsac_rl.training.rollout_state`) comes back too, so a resumed run continues
the uninterrupted one bit for bit; a ``state.pt`` of older code without it resumes with fresh episodes.

A run resumes only with the config it was started with (:func:`resume_mismatch`, checked by ``rsac-train``
before any work): every key must be equal but the ones that steer the run without changing what training
computes (:data:`RESUME_FREE_KEYS`: run control, tags, threads, checkpoint interval, the final evaluation,
the logger, ``rsac-eval``'s keys). A changed budget (``collector.total_frames``) is a mismatch too: the
resumed run would end as neither config's run.
"""

from __future__ import annotations

import logging
import random
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rsac_rl.evaluation.checkpoint import atomic_save

log = logging.getLogger(__name__)

STATE_FILE = "state.pt"
#: Config keys (and key prefixes: ``eval`` is every ``eval.*``) that may differ between a run dir's ``state.pt``
#: and the command that resumes it: they steer the run (resume, reuse, thread count, how often checkpoints are
#: written, the logger), tag it (experiment, arm), or only act after training (the final evaluation, eval.*) or
#: in ``rsac-eval`` (policy, checkpoint). Every other key must be equal, the budget included.
#: Config keys that tag or steer a run without changing what it computes (also left out of a run's fingerprint,
#: :mod:`rsac_rl.training.reuse`).
RUN_CONTROL_KEYS = ("experiment", "arm", "reuse_runs", "resume")
RESUME_FREE_KEYS = (
    *RUN_CONTROL_KEYS,
    "threads",
    "checkpoint_interval",
    "eval",
    "logger",
    "policy",
    "checkpoint",
)


@dataclass
class TrainState:
    """The Trainer's counters: what checkpointing saves and resume restores (with the networks, optimizer,
    replay and RNG states, which live in their own objects).

    Attributes:
        frames: env frames (robot-steps) collected in the RL phase so far.
        iteration: collector batches so far.
        learn_s: seconds spent in learner updates so far.
        elapsed_s: wall seconds of the run before the current process started (a resumed run adds its own).
        best: the best quick-eval score so far, ``(success, -path_length)``, or None before the first.
        quick_eval_s: seconds spent in the quick evaluations behind ``best.pt`` so far.
        collect_s: seconds spent waiting for the collector (env steps and policy forward) so far.
        shield_interventions: collected steps whose action the safety shield replaced (``algo.shield``).
        shield_unresolved: collected steps where no heading was safe (discrete actions with ``algo.shield``).
    """

    frames: int = 0
    iteration: int = 0
    learn_s: float = 0.0
    elapsed_s: float = 0.0
    best: tuple[float, float] | None = None
    quick_eval_s: float = 0.0
    collect_s: float = 0.0
    shield_interventions: int = 0
    shield_unresolved: int = 0

    def as_dict(self) -> dict[str, Any]:
        """The counters as saved in ``state.pt`` (every attribute, by name)."""
        return asdict(self)

    @classmethod
    def from_saved(cls, state: dict[str, Any]) -> TrainState:
        """The counters of a loaded ``state.pt``."""
        best = tuple(state["best"]) if state.get("best") is not None else None
        counters = (int(state["frames"]), int(state["iteration"]), state["learn_s"], state["elapsed_s"], best)
        later = {k: state.get(k, 0.0) for k in ("quick_eval_s", "collect_s")}  # absent in older state files
        later |= {k: int(state.get(k, 0)) for k in ("shield_interventions", "shield_unresolved")}
        return cls(*counters, **later)


def save_state(run_dir: Path, state: dict[str, Any]) -> None:
    """Atomically write the training state to ``run_dir/checkpoints/state.pt``."""
    atomic_save(state, Path(run_dir) / "checkpoints" / STATE_FILE)


def load_state(run_dir: Path) -> dict[str, Any] | None:
    """The saved training state of ``run_dir``, or None when there is none (a fresh run)."""
    path = Path(run_dir) / "checkpoints" / STATE_FILE
    if not path.is_file():
        return None
    return torch.load(path, map_location="cpu", weights_only=False)


def saved_config(run_dir: Path) -> dict[str, Any] | None:
    """The resolved config that ``run_dir/checkpoints/state.pt`` was written with (its ``cfg``), or None when
    there is no ``state.pt`` or it holds no config. The file is memory-mapped: its replay is not read."""
    path = Path(run_dir) / "checkpoints" / STATE_FILE
    if not path.is_file():
        return None
    state = torch.load(path, map_location="cpu", weights_only=False, mmap=True)
    cfg = state.get("cfg") if isinstance(state, dict) else None
    return cfg if isinstance(cfg, dict) else None


def _leaves(tree: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """``dotted key -> value`` of every leaf of a nested mapping (an empty mapping is a leaf)."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, Mapping) and value:
            out |= _leaves(value, f"{prefix}{key}.")
        else:
            out[f"{prefix}{key}"] = value
    return out


def resume_mismatch(
    saved: Mapping[str, Any], now: Mapping[str, Any], free: tuple[str, ...] = RESUME_FREE_KEYS
) -> list[tuple[str, Any, Any]]:
    """``(dotted key, saved value, value now)`` of every key in which two resolved configs differ, sorted by
    key, the keys of ``free`` and below them aside (:data:`RESUME_FREE_KEYS`). A key that only one of them has
    (a ``state.pt`` of code before the key was added, or after it was removed) is not compared: it takes its
    value now. Empty: the run may resume."""
    a, b = _leaves(saved), _leaves(now)

    def is_free(key: str) -> bool:
        return any(key == f or key.startswith(f + ".") for f in free)

    keys = sorted(k for k in a.keys() & b.keys() if not is_free(k))
    return [(k, a[k], b[k]) for k in keys if a[k] != b[k]]


def seed_everything(seed: int) -> None:
    """Seed torch, numpy (TorchRL's prioritized sampler draws from numpy) and ``random``."""
    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def rng_state(env_rng: torch.Generator) -> dict[str, Any]:
    """The global torch, numpy and ``random`` RNG states and the env generator's (and CUDA's, where there is one)."""
    state = {
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),
        "random": random.getstate(),
        "env": env_rng.get_state(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any], env_rng: torch.Generator) -> None:
    """Restore what :func:`rng_state` saved."""
    torch.set_rng_state(state["torch"])
    np.random.set_state(state["numpy"])
    random.setstate(state["random"])
    env_rng.set_state(state["env"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def truncate_csv_logs(log_dir: Path, max_step: int) -> int:
    """Drop the rows with ``step > max_step`` from every ``scalars/**.csv`` under ``log_dir``; returns how
    many rows were dropped (the logger appends, so a resumed run continues the same files)."""
    dropped = 0
    for f in Path(log_dir).rglob("*.csv"):
        lines = f.read_text().splitlines()
        keep = [ln for ln in lines if ln and float(ln.split(",", 1)[0]) <= max_step]
        if len(keep) != len(lines):
            dropped += len(lines) - len(keep)
            f.write_text("".join(ln + "\n" for ln in keep))
    return dropped


def truncate_history(history: dict[str, list[tuple[int, float]]], max_step: int) -> dict[str, list]:
    """The in-memory curves restricted to ``step <= max_step``."""
    return {k: [(s, v) for s, v in rows if s <= max_step] for k, rows in history.items()}
