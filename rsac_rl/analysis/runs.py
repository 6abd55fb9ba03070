"""Loading the output directories of ``rsac-train`` / ``rsac-eval`` (for ``rsac-report`` and notebooks).

A *run dir* is any directory holding an ``eval.json``; a Hydra multirun dir (``multirun/DATE/TIME/`` with
``multirun.yaml`` and job dirs ``0/``, ``1/``, ...) holds several. What a run dir contains:

- ``.hydra/config.yaml``: the composed config (Hydra saves it unresolved: interpolations such as the
  ``arm: ${algo.name}`` tag of ``conf/experiment/compare.yaml`` resolve when read, see :attr:`Run.arm`);
  ``.hydra/overrides.yaml``: the job's command-line overrides.
- ``eval.json``: ``{"targets": {"x,y" | "random": row}, "train_wall_s", "env_frames", "algo", ...}`` with
  per-target rows (``success_rate``, ``mean_steps``, ``mean_path_length``, ``optimal_path_length``, ...).
- ``curves.json``: ``{metric: [[step, value], ...]}`` (``train/episode_reward``, ``train/td_error``, ...).
- ``rollouts.pt``: ``{target_key: dict of tensors}`` of the evaluated episodes (see :func:`load_rollouts`).
- ``eval_pretrained.json`` (with ``eval.pretrained=true``): ``eval.json``'s evaluation of the policy before RL
  (see :func:`load_pretrained_eval`).

Example::

    from rsac_rl.analysis.runs import find_runs, load_run
    runs = [load_run(p) for p in find_runs("multirun/2026-01-01/12-00-00")]
    runs[0].eval["targets"]["500,500"]["mean_path_length"], runs[0].curves["train/td_error"].shape  # (n, 2)
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict

log = logging.getLogger(__name__)

__all__ = [
    "PRETRAINED_EVAL",
    "REWARD_METRIC",
    "TD_METRIC",
    "Run",
    "find_runs",
    "load_curves",
    "load_pretrained_eval",
    "load_rollouts",
    "load_run",
]

#: The ``curves.json`` metrics of the report's training-curve figures.
REWARD_METRIC = "train/episode_reward"
TD_METRIC = "train/td_error"
#: The file of a run dir with the evaluation of its policy before RL (``eval.pretrained=true``).
PRETRAINED_EVAL = "eval_pretrained.json"


@dataclass
class Run:
    """One run dir, loaded.

    Attributes:
        path: the run dir.
        config: the composed config (``.hydra/config.yaml``); an empty config when the file is missing.
        eval: the content of ``eval.json``.
        curves: ``{metric: array [n, 2]}`` of ``(step, value)`` rows sorted by step (empty when
            ``curves.json`` is missing or unreadable).
        rollouts: ``{target_key: TensorDict [N]}`` (see :func:`load_rollouts`), or None when not loaded
            or ``rollouts.pt`` is missing.
        overrides: the job's command-line overrides (``.hydra/overrides.yaml``), ``[]`` when missing.
    """

    path: Path
    config: DictConfig
    eval: dict[str, Any]
    curves: dict[str, np.ndarray] = field(default_factory=dict)
    rollouts: dict[str, TensorDict] | None = None
    overrides: list[str] = field(default_factory=list)

    @property
    def seed(self) -> int | None:
        """``config.seed`` (None when the config has none)."""
        s = self.config.get("seed") if self.config is not None else None
        return None if s is None else int(s)

    @property
    def targets(self) -> dict[str, dict[str, Any]]:
        """``eval["targets"]``: ``{target_key: metric row}``."""
        return dict(self.eval.get("targets", {}))

    @property
    def has_config(self) -> bool:
        """Whether ``.hydra/config.yaml`` was found."""
        return len(self.config) > 0

    @property
    def experiment(self) -> str | None:
        """The ``experiment`` tag (``conf/experiment/*.yaml``), resolved; None when unset."""
        return self._tag("experiment")

    @property
    def arm(self) -> str | None:
        """The ``arm`` tag (``conf/arm/*.yaml`` or an experiment's interpolation such as ``${algo.name}``),
        resolved; ``"expert"`` for ``rsac-eval policy=expert`` runs; None when unset."""
        if self._tag("policy") == "expert":
            return "expert"
        return self._tag("arm")

    def _tag(self, key: str) -> str | None:
        try:
            v = self.config.get(key)
        except Exception as e:  # an interpolation that does not resolve outside the Hydra app
            log.warning("%s: cannot resolve %s (%s)", self.path, key, e)
            return None
        return None if v is None else str(v)


def _natural_key(path: Path) -> list[Any]:
    """Sort ``.../2/`` before ``.../10/``: digit runs compare as numbers."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(path))]


def find_runs(*dirs: str | Path) -> list[Path]:
    """Every run dir (a directory holding ``eval.json``) at or below each of ``dirs``.

    Hidden directories (``.hydra``, ...) and ``checkpoints/`` are not searched. Returns unique, resolved
    paths in natural order (multirun jobs ``0, 1, ..., 10``), in the order of ``dirs``.
    """
    out: list[Path] = []
    seen: set[Path] = set()
    for d in dirs:
        root = Path(d).expanduser()
        if not root.is_dir():
            continue
        found = []
        for p in root.rglob("eval.json"):
            rel = p.parent.relative_to(root).parts
            if any(part.startswith(".") or part == "checkpoints" for part in rel):
                continue
            found.append(p.parent.resolve())
        for p in sorted(found, key=_natural_key):
            if p not in seen:
                seen.add(p)
                out.append(p)
    return out


def load_curves(path: str | Path) -> dict[str, np.ndarray]:
    """``curves.json`` as ``{metric: float array [n, 2]}`` of ``(step, value)`` sorted by step.

    Non-finite values (e.g. ``Infinity`` path lengths before the first success) are kept. A missing or
    unreadable file gives ``{}``.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "curves.json"
    if not p.is_file():
        return {}
    try:
        raw = json.loads(p.read_text())
    except (OSError, ValueError) as e:
        log.warning("cannot read %s: %s", p, e)
        return {}
    out = {}
    for k, rows in raw.items():
        a = np.asarray([(float(s), float("nan") if v is None else float(v)) for s, v in rows], dtype=float)
        a = a.reshape(-1, 2)
        out[k] = a[np.argsort(a[:, 0], kind="stable")]
    return out


def load_rollouts(path: str | Path) -> dict[str, TensorDict]:
    """``rollouts.pt`` (a file, or a run dir holding one) as ``{target_key: TensorDict}`` with batch ``[N]``.

    Entries per target (``N`` episodes, ``K`` obstacles, ``T`` the longest episode's steps):
    ``start``, ``target`` ``[N, 2]``; ``obstacles_start``, ``obstacles_end`` ``[N, K, 4]`` (x, y, w, h at the
    first and at the last step); ``steps`` ``[N]`` long; ``path_length``, ``reward_sum``,
    ``optimal_path_length`` ``[N]`` float; ``success``, ``collision``, ``out_of_field``, ``timeout`` ``[N]``
    bool; ``positions`` ``[N, T + 1, 2]`` (frozen after the episode ended: episode ``i`` is
    ``positions[i, : steps[i] + 1]``); ``rewards`` ``[N, T]``.
    """
    p = Path(path)
    if p.is_dir():
        p = p / "rollouts.pt"
    raw = torch.load(p, weights_only=False, map_location="cpu")
    out: dict[str, TensorDict] = {}
    for key, d in raw.items():
        if isinstance(d, TensorDict):
            out[str(key)] = d
            continue
        n = int(torch.as_tensor(d["steps"]).shape[0])
        out[str(key)] = TensorDict({k: torch.as_tensor(v) for k, v in d.items()}, batch_size=[n])
    return out


def load_run(path: str | Path, rollouts: bool = True) -> Run:
    """Load one run dir (see the module docstring); ``rollouts=False`` skips ``rollouts.pt``.

    Raises:
        FileNotFoundError: no ``eval.json`` in ``path``.
        ValueError: ``eval.json`` is not valid JSON.
    """
    p = Path(path).expanduser().resolve()
    ev_path = p / "eval.json"
    if not ev_path.is_file():
        raise FileNotFoundError(f"{p} is not a run dir: no eval.json")
    try:
        ev = json.loads(ev_path.read_text())
    except ValueError as e:
        raise ValueError(f"{ev_path}: invalid JSON ({e})") from e
    cfg_path = p / ".hydra" / "config.yaml"
    cfg = OmegaConf.create({})
    if cfg_path.is_file():
        loaded = OmegaConf.load(cfg_path)
        if isinstance(loaded, DictConfig):
            cfg = loaded
    over_path = p / ".hydra" / "overrides.yaml"
    overrides: list[str] = []
    if over_path.is_file():
        o = OmegaConf.load(over_path)
        overrides = [str(x) for x in o] if not isinstance(o, DictConfig) else []
    ro = None
    if rollouts and (p / "rollouts.pt").is_file():
        try:
            ro = load_rollouts(p / "rollouts.pt")
        except Exception as e:  # a corrupt file must not hide the run's table row
            log.warning("cannot read %s: %s", p / "rollouts.pt", e)
    return Run(path=p, config=cfg, eval=ev, curves=load_curves(p), rollouts=ro, overrides=overrides)


def load_pretrained_eval(path: str | Path) -> dict[str, Any] | None:
    """A run dir's ``eval_pretrained.json`` (``eval.json``'s evaluation of the policy before RL, written with
    ``eval.pretrained=true``), or None where the run has none (no such option, or no pre-training).

    Raises:
        ValueError: the file is not valid JSON.
    """
    p = Path(path).expanduser() / PRETRAINED_EVAL
    if not p.is_file():
        return None
    try:
        return json.loads(p.read_text())
    except ValueError as e:
        raise ValueError(f"{p}: invalid JSON ({e})") from e
