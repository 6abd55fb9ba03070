"""Grouping runs into arms by their ``experiment`` / ``arm`` tags, and arms into sections by field mode.

Every ``conf/experiment/*.yaml`` sets ``experiment: <name>`` and every ``conf/arm/*.yaml`` sets
``arm: <name>``; grids whose arms are sweep axes tag them by interpolation (``compare``: ``arm:
${algo.name}``, ``nstep``: ``arm: n_step=${algo.n_step}``, ``paper_static``: ``arm: ${algo.name}``, the
target being a table row). Runs with the same ``(experiment, arm)`` tags and field mode (``env.dynamic``)
are one arm, whatever else their configs say (a warning names the keys that differ within an arm).

Untagged runs (plain multiruns without ``+experiment``, older runs) fall back to their configs: runs whose
configs agree up to the seed and :data:`IGNORED_KEYS` are one arm; a lone untagged arm is named by its
algorithm (``R-SAC``, ...), several by the ``key=value`` pairs that differ between them.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from omegaconf import DictConfig, OmegaConf

from rsac_rl import paper
from rsac_rl.analysis.runs import Run

log = logging.getLogger(__name__)

__all__ = ["ALGO_NAMES", "ARM_LABELS", "IGNORED_KEYS", "Arm", "Section", "arm_config", "group_runs"]

#: Config keys (and prefixes: ``"logger"`` drops ``logger.*``) that never separate untagged arms: the seed,
#: devices, bookkeeping, and the keys that only choose which evaluation rows a run writes.
IGNORED_KEYS: tuple[str, ...] = (
    "seed",
    "device",
    "threads",
    "resume",
    "reuse_runs",
    "logger",
    "checkpoint_interval",
    "eval.plots",
    "eval.targets",
    "hydra",
)
#: ``algo.name`` -> the paper's algorithm name.
ALGO_NAMES: dict[str, str] = {"dqn": "DQN", "d3qn": "D3QN", "sac": "SAC", "rsac": "R-SAC"}
#: ``arm`` tag -> its label: the paper's ablation labels (Table 7), the expert, and the algorithm names.
ARM_LABELS: dict[str, str] = {
    "no_expert": "w/o Expert Experience",
    "no_residual": "w/o Residual-like Network",
    "no_multistep": "w/o Multi-step TD-error",
    "full": "Full",
    "expert": "Expert",
    **ALGO_NAMES,
}
#: Row order of the paper's tables.
LABEL_ORDER: tuple[str, ...] = (*paper.ABLATION, "Expert", "DQN", "D3QN", "SAC", "R-SAC")
#: Keys listed first when naming untagged arms by ``key=value`` (the rest follow alphabetically).
KEY_PRIORITY: tuple[str, ...] = ("policy", "checkpoint", "algo.name", "algo.n_step", "model.residual")


def flatten_config(cfg: DictConfig | dict[str, Any] | None) -> dict[str, Any]:
    """A config as ``{"dotted.key": value}``, interpolations resolved, lists and dicts turned into tuples."""
    if cfg is None:
        return {}
    if isinstance(cfg, DictConfig):
        try:
            cfg = OmegaConf.to_container(cfg, resolve=True)
        except Exception:  # interpolations that need Hydra's runtime (e.g. ${hydra:...})
            cfg = OmegaConf.to_container(cfg, resolve=False)
    out: dict[str, Any] = {}

    def frozen(v: Any) -> Any:
        if isinstance(v, list | tuple):
            return tuple(frozen(x) for x in v)
        if isinstance(v, dict):
            return tuple(sorted((str(k), frozen(x)) for k, x in v.items()))
        return v

    def walk(d: dict[str, Any], prefix: str) -> None:
        for k, v in d.items():
            if isinstance(v, dict) and v:
                walk(v, f"{prefix}{k}.")
            else:
                out[f"{prefix}{k}"] = frozen(v)

    walk(dict(cfg), "")  # type: ignore[arg-type]
    return out


def arm_config(run: Run, ignore: Sequence[str] = ()) -> dict[str, Any]:
    """A run's flat config without the seed and :data:`IGNORED_KEYS` (plus ``ignore``); a fixed
    ``env.target`` becomes ``"fixed"`` (the target is a table row, not an arm). A run without
    ``.hydra/config.yaml`` gives ``{"run": <dir name>}``."""
    if not run.has_config:
        return {"run": run.path.name}
    skip = (*IGNORED_KEYS, *ignore)
    flat = {
        k: v for k, v in flatten_config(run.config).items() if not any(k == s or k.startswith(s + ".") for s in skip)
    }
    if isinstance(flat.get("env.target"), tuple):
        flat["env.target"] = "fixed"
    return flat


def differing_keys(configs: Sequence[dict[str, Any]]) -> list[str]:
    """Keys whose value (missing counts as a value) is not the same in every config, in naming priority."""
    keys = sorted({k for c in configs for k in c})
    diff = [k for k in keys if len({repr(c.get(k, "<unset>")) for c in configs}) > 1]
    rank = {k: i for i, k in enumerate(KEY_PRIORITY)}
    return sorted(diff, key=lambda k: (rank.get(k, len(rank)), k))


def fmt_value(v: Any) -> str:
    """A config value as it is written in a Hydra override (``true``, ``null``, ``[500,500]``, ``0.0005``)."""
    if isinstance(v, bool) or v is None:
        return str(v).lower() if isinstance(v, bool) else "null"
    if isinstance(v, tuple):
        return "[" + ",".join(fmt_value(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


@dataclass
class Arm:
    """The runs (all seeds) of one arm.

    Attributes:
        config: the flat config of its first run (:func:`arm_config`).
        runs: its runs, by seed.
        label: its name in tables and figures.
        experiment, tag: its ``experiment`` and ``arm`` tags (None for untagged runs).
    """

    config: dict[str, Any]
    runs: list[Run] = field(default_factory=list)
    label: str = ""
    experiment: str | None = None
    tag: str | None = None

    @property
    def dynamic(self) -> bool:
        """Whether its field has moving obstacles (``env.dynamic``)."""
        return bool(self.config.get("env.dynamic", False))

    @property
    def seeds(self) -> list[int | None]:
        """The seeds of its runs, in order."""
        return [r.seed for r in self.runs]


@dataclass
class Section:
    """The arms of one field mode (static or dynamic obstacles)."""

    dynamic: bool
    arms: list[Arm]

    @property
    def title(self) -> str:
        """``"Static obstacles"`` or ``"Dynamic obstacles"``."""
        return "Dynamic obstacles" if self.dynamic else "Static obstacles"

    @property
    def slug(self) -> str:
        """``"static"`` or ``"dynamic"``."""
        return "dynamic" if self.dynamic else "static"


def _sortable(v: Any) -> tuple[int, Any]:
    """A config value as a sort key: booleans and null first, then numbers by value, then the rest as text."""
    if isinstance(v, bool) or v is None:
        return (0, str(v))
    if isinstance(v, int | float):
        return (1, float(v))
    return (2, str(v))


def _untagged_labels(arms: Sequence[Arm]) -> None:
    """Label untagged arms: one by its algorithm, several by the ``key=value`` pairs that differ."""
    if len(arms) == 1:
        c = arms[0].config
        arms[0].label = str(c["run"]) if "run" in c else ALGO_NAMES.get(str(c.get("algo.name")), "run")
        return
    diff = differing_keys([a.config for a in arms])
    for a in arms:
        a.label = ", ".join(f"{k}={fmt_value(a.config.get(k))}" for k in diff)


def _label_section(arms: Sequence[Arm]) -> list[Arm]:
    """Label the arms of a section (tags, else :func:`_untagged_labels`; a label shared by arms of several
    experiments gets the experiment appended) and order them (paper table order, experiment, config values)."""
    for a in arms:
        if a.tag is not None:
            a.label = ARM_LABELS.get(a.tag, a.tag)
    _untagged_labels([a for a in arms if a.tag is None])
    for label in {a.label for a in arms}:
        same = [a for a in arms if a.label == label]
        if len(same) > 1:
            for a in same:
                a.label = f"{label} ({a.experiment or 'untagged'})"
    rank = {lab: i for i, lab in enumerate(LABEL_ORDER)}
    diff = differing_keys([a.config for a in arms])

    def order(a: Arm) -> tuple[Any, ...]:
        values = tuple(_sortable(a.config.get(k)) for k in diff)
        return (rank.get(a.label.split(" (")[0], len(rank)), a.experiment or "", values, a.label)

    return sorted(arms, key=order)


def group_runs(runs: Sequence[Run], ignore: Sequence[str] = ()) -> list[Section]:
    """Group runs into arms by ``(experiment, arm)`` tags and field mode (untagged runs by config, see the
    module docstring) and arms into sections (static first); arms labelled and ordered, runs by seed.
    ``ignore``: more config keys (or prefixes) that do not separate untagged runs."""
    arms: dict[Any, Arm] = {}
    for r in runs:
        cfg = arm_config(r, ignore)
        dyn = bool(cfg.get("env.dynamic", False))
        key = (dyn, r.experiment, r.arm) if r.arm is not None else (dyn, repr(sorted(cfg.items())))
        if key not in arms:
            arms[key] = Arm(config=cfg, experiment=r.experiment, tag=r.arm)
        elif r.arm is not None and cfg != arms[key].config:
            diff = differing_keys([arms[key].config, cfg])
            log.warning("arm %s/%s: %s differs from its first run in %s", r.experiment, r.arm, r.path, diff)
        arms[key].runs.append(r)
    sections = []
    for dyn in (False, True):
        sec_arms = [a for a in arms.values() if a.dynamic == dyn]
        for a in sec_arms:
            a.runs.sort(key=lambda r: (r.seed is None, r.seed or 0, str(r.path)))
            a.config = arm_config(a.runs[0], ignore)
        if sec_arms:
            sections.append(Section(dyn, _label_section(sec_arms)))
    return sections
