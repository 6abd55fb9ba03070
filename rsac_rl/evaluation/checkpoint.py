"""Checkpoint files: atomic writes, and rebuilding a saved policy without any training code.

A checkpoint is one ``torch.save`` dict with at least ``policy_meta`` (what :func:`build_policy` needs:
observation size, action mode, number of headings, model config, algorithm family) and ``actor`` (the
state dict of the policy that is evaluated: the SAC actor, or the greedy Q-value actor of DQN / D3QN).
Training adds the rest of its state (critics, optimizers, replay, counters) under other keys.
``policy_meta`` written before the DQN baselines has no ``algo``/``dueling`` entries and means a SAC actor.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

import torch
from tensordict.nn import TensorDictModuleBase

from rsac_rl.models.policy import build_policy


def atomic_write(path: str | Path, write: Callable[[BinaryIO], object]) -> None:
    """Call ``write(f)`` on a temp file in ``path``'s directory, sync it, then rename it to ``path``: a crash
    mid-write leaves the previous file intact (and at most a ``.<name>.*.tmp`` file behind)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_save(obj: Any, path: str | Path) -> None:
    """``torch.save`` through :func:`atomic_write`."""
    atomic_write(path, lambda f: torch.save(obj, f))


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    """The contents of checkpoint ``path`` (``policy_meta``, ``actor``, and ``cfg`` / ``loss`` / ... when saved).

    Raises:
        ValueError: the file is missing or is not an rsac_rl checkpoint.
    """
    p = Path(path)
    if not p.is_file():
        raise ValueError(f"checkpoint: file {str(p)!r} does not exist")
    try:
        ckpt = torch.load(p, map_location="cpu", weights_only=False)
    except Exception as e:  # noqa: BLE001 - any unreadable file gets the same clear answer
        raise ValueError(f"checkpoint: cannot read {str(p)!r}: {e}") from None
    if not isinstance(ckpt, dict) or "policy_meta" not in ckpt or "actor" not in ckpt:
        raise ValueError(f"checkpoint: {str(p)!r} is not an rsac_rl checkpoint (no policy_meta/actor)")
    return ckpt


def load_policy(source: str | Path | dict[str, Any]) -> tuple[TensorDictModuleBase, dict[str, Any]]:
    """The actor saved in a checkpoint (its path, or what :func:`read_checkpoint` returned) and its
    ``policy_meta``.

    Raises:
        ValueError: the file is missing or is not an rsac_rl checkpoint.
    """
    ckpt = source if isinstance(source, dict) else read_checkpoint(source)
    actor = build_policy(ckpt["policy_meta"])
    actor.load_state_dict(ckpt["actor"])
    actor.eval()
    return actor, ckpt["policy_meta"]


def trained_env(ckpt: dict[str, Any]) -> dict[str, Any] | None:
    """The ``env`` config a checkpoint (:func:`read_checkpoint`) was trained with; None when it has no config."""
    cfg = ckpt.get("cfg")
    return cfg.get("env") if isinstance(cfg, dict) else None
