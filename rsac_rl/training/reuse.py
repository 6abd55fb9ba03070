"""Reusing a finished run of the same config and code instead of training it again (``reuse_runs``).

The grids of ``make paper`` overlap: the ablation's Full arm, the n-step grid's n = 5, the comparison's R-SAC
in the static field and ``paper_static`` at (500, 500) are one config with different ``experiment`` / ``arm``
tags, and so are a few more pairs. A run that gets ``reuse_runs=DIR`` looks below ``DIR`` for a finished run
(an ``eval.json`` beside a ``fingerprint.json``) with its own fingerprint and, if one is there, copies its
outputs instead of training (checkpoints hard-linked where the file system allows, the rest copied);
``reused.json`` names the source. Its ``.hydra/`` (with its own tags) and its ``train.log`` stay its own.

The fingerprint (:func:`run_fingerprint`) hashes the resolved config without the tags and the run-control
keys (``experiment``, ``arm``, ``reuse_runs``, ``resume``), the source of the ``rsac_rl`` package, the torch
version and the CPU: the same config and code give the same numbers on one machine, not across machines
(README, "Crashes, resume and determinism"), so a copy is what training again would have written. A run dir
without ``fingerprint.json`` (older code) is never reused.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import platform
import shutil
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

log = logging.getLogger(__name__)

__all__ = ["FINGERPRINT_FILE", "REUSED_FILE", "find_reusable_run", "reuse_run", "run_fingerprint"]

FINGERPRINT_FILE = "fingerprint.json"
REUSED_FILE = "reused.json"
#: Config keys that tag or steer a run without changing what it computes.
_RUN_CONTROL_KEYS = ("experiment", "arm", "reuse_runs", "resume")
#: What a reusing run keeps of its own: Hydra's record of its config and overrides, and its log file.
_OWN_FILES = (".hydra", "train.log", "eval.json", REUSED_FILE)


def _code_digest() -> str:
    """sha256 over the ``rsac_rl`` package's Python sources (path and content of each file, sorted)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def _cpu() -> str:
    """The CPU model (``/proc/cpuinfo``; the architecture where that file is missing)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.machine()


def run_fingerprint(cfg: DictConfig) -> dict[str, Any]:
    """``{"config": sha256, "code": sha256, "torch": version, "cpu": model}`` of a run's config (module
    docstring: the tags and run-control keys are left out of the config's hash)."""
    container = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(container, dict)
    for key in _RUN_CONTROL_KEYS:
        container.pop(key, None)
    config = hashlib.sha256(json.dumps(container, sort_keys=True, default=str).encode()).hexdigest()
    return {"config": config, "code": _code_digest(), "torch": torch.__version__, "cpu": _cpu()}


def find_reusable_run(root: str | Path, fingerprint: dict[str, Any], exclude: Path) -> Path | None:
    """The first finished run dir below ``root`` (sorted by path) whose ``fingerprint.json`` equals
    ``fingerprint``, other than ``exclude``; None when there is none (or ``root`` does not exist)."""
    root = Path(root)
    if not root.is_dir():
        log.warning("reuse_runs=%s is not a directory: nothing to reuse", root)
        return None
    for f in sorted(root.rglob(FINGERPRINT_FILE)):
        run = f.parent
        if run.resolve() == exclude.resolve() or not (run / "eval.json").is_file():
            continue
        try:
            if json.loads(f.read_text()) == fingerprint:
                return run
        except (OSError, json.JSONDecodeError):
            continue
    return None


def _link_or_copy(src: str, dst: str) -> str:
    """Hard-link checkpoints (``.pt``: large, only ever replaced by a rename, never written in place); copy
    everything else."""
    if src.endswith(".pt"):
        try:
            os.link(src, dst)
            return dst
        except OSError:
            pass
    shutil.copy2(src, dst)
    return dst


def reuse_run(src: Path, dst: Path) -> dict[str, Any]:
    """Copy the outputs of the finished run ``src`` into ``dst`` (checkpoints hard-linked where possible; ``eval.json``
    copied last, so an interrupted copy is not a finished run) and write ``reused.json``. Returns the
    ``eval.json`` content."""
    dst.mkdir(parents=True, exist_ok=True)
    for item in sorted(src.iterdir()):
        if item.name in _OWN_FILES:
            continue
        target = dst / item.name
        if item.is_dir():
            shutil.copytree(item, target, dirs_exist_ok=True, copy_function=_link_or_copy)
        elif not target.exists():
            _link_or_copy(str(item), str(target))
    (dst / REUSED_FILE).write_text(json.dumps({"source": str(src.resolve())}, indent=1) + "\n")
    shutil.copy2(src / "eval.json", dst / "eval.json")
    return json.loads((dst / "eval.json").read_text())
