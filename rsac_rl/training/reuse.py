"""Reusing a finished run of the same config and code instead of training it again (``reuse_runs``).

The grids of ``make paper`` overlap: the ablation's Full arm, the n-step grid's n = 5, the comparison's R-SAC
in the static field and ``paper_static`` at (500, 500) are one config with different ``experiment`` / ``arm``
tags, and so are a few more pairs. A run that gets ``reuse_runs=DIR`` looks below ``DIR`` for a finished run
(an ``eval.json`` beside a ``fingerprint.json``) with its own fingerprint and, if one is there, copies its
outputs instead of training (checkpoints hard-linked where the file system allows, the rest copied);
``reused.json`` names the source. Its ``.hydra/`` (with its own tags) and its ``train.log`` stay its own.

The fingerprint (:func:`run_fingerprint`) hashes the resolved config without the tags and the run-control
keys (``experiment``, ``arm``, ``reuse_runs``, ``resume``), the files the config names (expert dataset,
layout file), the source of the ``rsac_rl`` package, the versions of torch, torchrl, tensordict and numpy, and
the CPU: the same config and code give the same numbers on one machine, not across machines (README,
"Crashes, resume and determinism"), so a copy is what training again would have written.

What counts as a source: a run trained here from its start to its end. ``fingerprint.json`` is written
(atomically) after its last output, so a crashed or running run is no source; a run resumed from a mid-run
``state.pt`` gets none (a ``state.pt`` of code before the rollout state, ``rollout_state.py``, restarted its
robots' episodes, so such a run is not bit for bit the uninterrupted one); copies
(``reused.json``) are never sources; run dirs of older code have no ``fingerprint.json``.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import os
import platform
import shutil
from collections.abc import Callable
from importlib import metadata
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf

from rsac_rl.evaluation.checkpoint import atomic_write
from rsac_rl.training.state import RUN_CONTROL_KEYS, STATE_FILE

log = logging.getLogger(__name__)

__all__ = [
    "FINGERPRINT_FILE",
    "REUSED_FILE",
    "find_reusable_run",
    "find_run",
    "link_or_copy",
    "read_json",
    "reuse_or_train",
    "reuse_run",
    "run_fingerprint",
    "write_json",
]

FINGERPRINT_FILE = "fingerprint.json"
REUSED_FILE = "reused.json"
#: What a reusing run keeps of its own: Hydra's record of its config and overrides, and its log file.
_OWN_FILES = (".hydra", "train.log")
#: Packages whose versions enter the fingerprint (besides torch).
_PACKAGES = ("torchrl", "tensordict", "numpy")


@functools.cache
def _code_digest() -> str:
    """sha256 over the ``rsac_rl`` package's Python sources (path and content of each file, sorted)."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


@functools.cache
def _cpu() -> str:
    """The CPU model (``/proc/cpuinfo``; the architecture where that file is missing)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.machine()


def _named_files(cfg: DictConfig) -> dict[str, str]:
    """sha256 of the files the config names (``expert.dataset``, a layout file as ``env.layout``)."""
    paths = {"expert.dataset": cfg.get("expert", {}).get("dataset"), "env.layout": cfg.get("env", {}).get("layout")}
    return {
        key: hashlib.sha256(Path(p).read_bytes()).hexdigest()
        for key, p in paths.items()
        if isinstance(p, str) and Path(p).is_file()
    }


def _drop(container: dict[str, Any], dotted: str) -> None:
    """Remove the key ``a.b.c`` from a nested dict (nothing when a level is missing)."""
    *parents, last = dotted.split(".")
    for key in parents:
        container = container.get(key)  # type: ignore[assignment]
        if not isinstance(container, dict):
            return
    container.pop(last, None)


def run_fingerprint(cfg: DictConfig, drop: tuple[str, ...] = ()) -> dict[str, Any]:
    """``{"config", "files", "code", "torch", "packages", "cpu"}`` of a run's config (module docstring: the
    tags and run-control keys are left out of the config's hash, and so are the dotted keys ``drop``)."""
    container = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(container, dict)
    for key in (*RUN_CONTROL_KEYS, *drop):
        _drop(container, key)
    config = hashlib.sha256(json.dumps(container, sort_keys=True, default=str).encode()).hexdigest()
    packages = {name: metadata.version(name) for name in _PACKAGES}
    return {
        "config": config,
        "files": _named_files(cfg),
        "code": _code_digest(),
        "torch": torch.__version__,
        "packages": packages,
        "cpu": _cpu(),
    }


def read_json(path: Path) -> dict[str, Any] | None:
    """The content of a JSON file, or None when it is missing or unreadable."""
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def find_run(
    root: Path, record_file: str, accept: Callable[[Path, dict[str, Any]], bool], exclude: Path
) -> tuple[Path, dict[str, Any]] | None:
    """The first run dir below ``root`` (sorted by path), other than ``exclude``, whose readable
    ``record_file`` makes ``accept(run_dir, record)`` true, with that record; None when there is none."""
    for f in sorted(root.rglob(record_file)) if root.is_dir() else ():
        run, record = f.parent, read_json(f)
        if record is not None and run.resolve() != exclude.resolve() and accept(run, record):
            return run, record
    return None


def find_reusable_run(root: str | Path, fingerprint: dict[str, Any], exclude: Path) -> Path | None:
    """The first finished run dir below ``root`` (sorted by path) whose ``fingerprint.json`` equals
    ``fingerprint``, other than ``exclude``; None when there is none (or ``root`` does not exist)."""
    root = Path(root)
    if not root.is_dir():
        log.warning("reuse_runs=%s is not a directory: nothing to reuse", root)
        return None

    def finished_source(run: Path, record: dict[str, Any]) -> bool:
        return record == fingerprint and not (run / REUSED_FILE).exists() and (run / "eval.json").is_file()

    found = find_run(root, FINGERPRINT_FILE, finished_source, exclude)
    return None if found is None else found[0]


def link_or_copy(src: str, dst: str) -> str:
    """Hard-link the checkpoints (``checkpoints/*.pt``: large, and only ever replaced by a rename, never
    written in place); copy everything else. A file already at ``dst`` (an interrupted copy) is replaced."""
    if os.path.lexists(dst):
        os.unlink(dst)
    if Path(src).parent.name == "checkpoints" and src.endswith(".pt"):
        try:
            os.link(src, dst)
            return dst
        except OSError:
            pass
    shutil.copyfile(src, dst)
    return dst


def write_json(path: Path, content: dict[str, Any]) -> None:
    """Write ``content`` to ``path`` atomically (:func:`~rsac_rl.evaluation.checkpoint.atomic_write`)."""
    atomic_write(path, lambda f: f.write((json.dumps(content, indent=1) + "\n").encode()))


def _clear_outputs(run_dir: Path) -> None:
    """Remove everything but the run's own :data:`_OWN_FILES` (a stale or half-made copy)."""
    for item in run_dir.iterdir():
        if item.name not in _OWN_FILES:
            shutil.rmtree(item) if item.is_dir() else item.unlink()


def reuse_run(src: Path, dst: Path, fingerprint: dict[str, Any]) -> dict[str, Any]:
    """Copy the outputs of the finished run ``src`` into the empty-but-own-files run dir ``dst`` (checkpoints
    hard-linked where possible), then write ``reused.json`` (source and fingerprint) last: without it the
    copy is unfinished. Returns the ``eval.json`` content."""
    dst.mkdir(parents=True, exist_ok=True)
    for item in sorted(src.iterdir()):
        if item.name in (*_OWN_FILES, FINGERPRINT_FILE, REUSED_FILE) or item.name.endswith(".tmp"):
            continue
        if item.is_dir():
            shutil.copytree(item, dst / item.name, dirs_exist_ok=True, copy_function=link_or_copy)
        else:
            link_or_copy(str(item), str(dst / item.name))
    write_json(dst / REUSED_FILE, {"source": str(src.resolve()), "fingerprint": fingerprint})
    return json.loads((dst / "eval.json").read_text())


def reuse_or_train(cfg: DictConfig, run_dir: Path, train: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """The ``eval.json`` content of ``run_dir``'s run: copied from a source below ``cfg.reuse_runs`` with the
    same fingerprint, or ``train()`` (the Trainer, which resumes from a ``state.pt`` there).

    With ``resume`` (the default), a run dir that holds a finished copy of the same fingerprint, or a finished
    run of its own with the same fingerprint, is returned as it is: re-running a grid after a crash trains only
    the runs that had not finished, instead of evaluating every finished one again. (A finished run without a
    ``fingerprint.json``, one resumed mid-way or of older code, still resumes from its last ``state.pt`` and is
    evaluated again.) With ``resume=false`` both start over. A run dir with a copy of another fingerprint is
    emptied (its own ``.hydra`` and log kept) and starts over. A run
    dir with its own training (``state.pt`` or ``eval.json``) is never replaced by a copy. After ``train()``,
    ``fingerprint.json`` is written unless the run resumed from a ``state.pt`` whose run had another (or no)
    fingerprint (module docstring: what counts as a source).
    """
    run_dir.mkdir(parents=True, exist_ok=True)
    fingerprint = run_fingerprint(cfg)
    if (run_dir / REUSED_FILE).is_file():
        done = (read_json(run_dir / REUSED_FILE) or {}).get("fingerprint") == fingerprint
        if done and (run_dir / "eval.json").is_file() and cfg.get("resume", True):
            log.info("this run dir holds a finished copy of the same config already (%s): not trained", REUSED_FILE)
            return json.loads((run_dir / "eval.json").read_text())
        _clear_outputs(run_dir)
    fp_file = run_dir / FINGERPRINT_FILE
    before = read_json(fp_file)
    if cfg.get("resume", True) and before == fingerprint and (run_dir / "eval.json").is_file():
        log.info("this run dir holds a finished run of the same config and code (%s): not trained", fp_file.name)
        return json.loads((run_dir / "eval.json").read_text())
    has_state = (run_dir / "checkpoints" / STATE_FILE).is_file()
    if not (has_state or (run_dir / "eval.json").is_file()) and cfg.get("reuse_runs"):
        src = find_reusable_run(cfg.reuse_runs, fingerprint, exclude=run_dir)
        if src is not None:
            log.info("reusing %s (the same config, tags aside, and code): not trained", src)
            return reuse_run(src, run_dir, fingerprint)
    fp_file.unlink(missing_ok=True)
    resumed = bool(cfg.get("resume", True)) and has_state
    out = train()
    if not resumed or before == fingerprint:
        write_json(fp_file, fingerprint)
    return out
