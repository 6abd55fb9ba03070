"""A command that fails in its check phase leaves the run dir as it found it.

Hydra makes the job's run dir, writes ``.hydra/`` (config, hydra config, overrides) and opens the job log
before the task runs, so a config or input rejected by the task's checks would leave a half-made run dir
(or, in a run dir that existed, a ``.hydra/`` describing a command that never ran). :class:`RunDirGuard`, a
Hydra callback that :func:`rsac_rl.cli.common.hydra_app` adds to every run, notes before Hydra touches
anything whether the run dir exists and, if it does, the bytes of its ``.hydra/`` files and the size of its
top-level ``*.log`` files. :func:`undo_run_dir` (called by the check phase's failure) then puts it back:

- a run dir this command created: its ``.hydra/`` and log files are removed, then the dir and the parents
  this command created, each only if empty (so nothing else is ever deleted);
- a run dir that existed: ``.hydra/`` files get their bytes and times back (new ones are removed), logs are
  cut back to their old size. Nothing else is touched: a ``state.pt`` is never deleted, and a crash mid-run
  (no check failure) keeps everything for a resume.

Multirun: the sweep dir and its job dirs (direct children) are noted when the sweep starts; only the failing
job's own dir is put back (the sweep dir itself goes too when this command created it and it holds nothing
but Hydra's ``multirun.yaml``). Jobs that run in other processes (joblib, submitit launchers) or below a
nested ``hydra.sweep.subdir`` are left as they are: what was there before is not known there.
"""

from __future__ import annotations

import logging
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

__all__ = ["RunDirGuard", "forget", "undo_run_dir"]

#: Hydra's record of a multirun in the sweep dir.
_MULTIRUN_FILE = "multirun.yaml"


@dataclass
class _Before:
    """A run dir as it was before this command: whether it existed, the top-most of its parents that did not
    (removed when empty), the bytes and times of its ``.hydra/`` files, and the sizes of its ``*.log`` files."""

    path: Path
    existed: bool
    first_new: Path | None = None
    had_hydra: bool = False
    hydra_files: dict[str, tuple[bytes, int, int]] = field(default_factory=dict)
    logs: dict[str, int] = field(default_factory=dict)


#: What the callback noted for this process's command: ``run`` (a ``_Before``) or ``sweep`` (path, whether it
#: existed, the ``_Before`` of each existing job dir).
_NOTED: dict[str, Any] = {}


def _first_new(path: Path) -> Path | None:
    """The top-most of ``path`` and its parents that does not exist (None when ``path`` exists)."""
    new = None
    for p in (path, *path.parents):
        if p.exists():
            break
        new = p
    return new


def _note(path: Path) -> _Before:
    """What :func:`_restore` needs to put ``path`` back as it is now."""
    if not path.is_dir():
        return _Before(path, False, _first_new(path))
    hydra = path / ".hydra"
    before = _Before(path, True, had_hydra=hydra.is_dir())
    for f in sorted(hydra.iterdir()) if hydra.is_dir() else ():
        if f.is_file():
            st = f.stat()
            before.hydra_files[f.name] = (f.read_bytes(), st.st_atime_ns, st.st_mtime_ns)
    before.logs = {f.name: f.stat().st_size for f in path.glob("*.log") if f.is_file()}
    return before


def _close_logs_in(path: Path) -> None:
    """Close and drop the root logger's file handlers writing below ``path`` (Hydra's job log)."""
    root = logging.getLogger()
    for h in list(root.handlers):
        if isinstance(h, logging.FileHandler) and Path(h.baseFilename).resolve().is_relative_to(path.resolve()):
            root.removeHandler(h)
            h.close()


def _restore(before: _Before) -> None:
    """Put the run dir back as :func:`_note` saw it (the module docstring says what that touches)."""
    path, hydra = before.path, before.path / ".hydra"
    _close_logs_in(path)
    if not before.existed:
        if hydra.is_dir():
            shutil.rmtree(hydra)
        for f in path.glob("*.log"):
            f.unlink()
        top = before.first_new or path
        for p in (path, *path.parents):
            if not p.is_dir() or any(p.iterdir()):
                break
            p.rmdir()
            if p == top:
                break
        return
    if hydra.is_dir() and not before.had_hydra:
        shutil.rmtree(hydra)
    for f in hydra.iterdir() if hydra.is_dir() else ():
        if f.is_file() and f.name not in before.hydra_files:
            f.unlink()
    for name, (data, atime, mtime) in before.hydra_files.items():
        (hydra / name).write_bytes(data)
        os.utime(hydra / name, ns=(atime, mtime))
    for f in path.glob("*.log"):
        if f.name not in before.logs:
            f.unlink()
        elif f.stat().st_size > before.logs[f.name]:
            os.truncate(f, before.logs[f.name])


class RunDirGuard(Callback):
    """Hydra callback: notes the run dir (or the sweep dir and its job dirs) before Hydra makes or writes it."""

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        """Note the run dir (``hydra.run.dir``, resolved on the config Hydra then uses: the same timestamp)."""
        _NOTED.clear()
        _NOTED["run"] = _note(Path(os.path.abspath(str(OmegaConf.select(config, "hydra.run.dir")))))

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        """Note the sweep dir and each job dir already in it."""
        _NOTED.clear()
        sweep = Path(os.path.abspath(str(OmegaConf.select(config, "hydra.sweep.dir"))))
        jobs = {p.name: _note(p) for p in sweep.iterdir() if p.is_dir()} if sweep.is_dir() else {}
        _NOTED["sweep"] = (sweep, sweep.is_dir(), jobs, _first_new(sweep))


def forget() -> None:
    """Drop what was noted (a new command in this process starts with nothing noted)."""
    _NOTED.clear()


def undo_run_dir(output_dir: str | Path) -> None:
    """Put the job dir ``output_dir`` back as it was before this command (the module docstring); nothing when
    this process did not note it."""
    out = Path(os.path.abspath(str(output_dir)))
    run = _NOTED.get("run")
    if run is not None and run.path == out:
        _restore(run)
        return
    if "sweep" not in _NOTED:
        return
    sweep, existed, jobs, first_new = _NOTED["sweep"]
    if out.parent != sweep:
        return
    _restore(jobs.get(out.name) or _Before(out, False, out))
    left = [p.name for p in sweep.iterdir()] if sweep.is_dir() else []
    if not existed and left in ([], [_MULTIRUN_FILE]):
        (sweep / _MULTIRUN_FILE).unlink(missing_ok=True)
        _restore(_Before(sweep, False, first_new))
