"""``rsac-report DIR [DIR ...] [--out OUT]``: tables like the paper's Tables 3-7 and its figures, from run dirs.

Every directory holding an ``eval.json`` at or below each ``DIR`` is a run (single ``rsac-train`` runs,
Hydra multirun sweeps, ``rsac-eval`` outputs; see :mod:`rsac_rl.analysis.runs`). Runs are grouped into *arms*: the
composed config with the seed (and keys that only pick evaluation rows or bookkeeping, see
:data:`IGNORED_KEYS`) removed. Arms are split by field mode (``env.dynamic``) into sections, and named by
what differs between them (:func:`arm_labels`): the paper's ablation labels when the arms are the paper's
ablation (Table 7), algorithm names (DQN / D3QN / SAC / R-SAC) when ``algo.name`` separates them, otherwise
the differing ``key=value`` pairs.

``OUT`` (default: the first ``DIR``) receives:

- ``report.md``: the arms; per section a steps / path-length table (mean and 95 % bootstrap CI over seeds,
  the paper's numbers and the exact optimum beside them) and an outcome / path-quality table (success,
  collision, out-of-field and timeout rates, optimality ratio, SPL); the figures; the list of runs.
- ``report.json``: the same numbers, machine-readable (``rows``: one per section x target x arm).
- ``paths.png`` (``paths_static.png`` and ``paths_dynamic.png`` when both field modes are present): one
  row per arm, one panel per target, the first evaluation episode of the arm's first run (lowest seed)
  over the obstacles (dynamic: obstacles at the last step, start positions dashed), like Figs. 7/8/10/11.
- ``reward_curves.png`` (``train/episode_reward``) and ``td_error_curves.png`` (``train/td_error``): per arm
  the mean over seeds on a common step grid with a 95 % bootstrap band, one panel per field mode, like
  Figs. 9/12/13/15 and 14/16.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from rsac_rl import paper
from rsac_rl.analysis.runs import Run, find_runs, load_rollouts, load_run

log = logging.getLogger(__name__)

#: Config keys (and prefixes: ``"logger"`` drops ``logger.*``) that never separate arms: the seed, devices,
#: bookkeeping, and the keys that only choose which evaluation rows a run writes (the target is a table row).
IGNORED_KEYS: tuple[str, ...] = (
    "seed",
    "device",
    "threads",
    "logger",
    "checkpoint_interval",
    "eval.plots",
    "eval.targets",
    "hydra",
)
#: ``algo.name`` -> the paper's algorithm name.
ALGO_NAMES: dict[str, str] = {"dqn": "DQN", "d3qn": "D3QN", "sac": "SAC", "rsac": "R-SAC"}
#: ``arm`` config key (``conf/arm/*.yaml``) -> the paper's ablation label (Table 7).
ARM_LABELS: dict[str, str] = {
    "no_expert": "w/o Expert Experience",
    "no_residual": "w/o Residual-like Network",
    "no_multistep": "w/o Multi-step TD-error",
    "full": "Full",
}
#: Row order of the paper's tables.
LABEL_ORDER: tuple[str, ...] = (*paper.ABLATION, "DQN", "D3QN", "SAC", "R-SAC")
#: Keys preferred when naming arms by ``key=value`` (the rest follow alphabetically).
KEY_PRIORITY: tuple[str, ...] = (
    "policy",
    "checkpoint",
    "algo.name",
    "arm",
    "experiment",
    "algo.n_step",
    "model.residual",
    "algo.expert_pretrain",
    "algo.prioritized",
    "env.action",
    "env.target",
    "collector.total_frames",
    "model.hidden",
)
REWARD_METRIC = "train/episode_reward"
TD_METRIC = "train/td_error"
MISSING = "—"
#: Config keys shown per arm in the report's arm table (all of them go to report.json).
MAX_ARM_KEYS = 12


# ----------------------------------------------------------------------------------------------- statistics
def bootstrap_ci(
    values: Iterable[float], n_resamples: int = 2000, alpha: float = 0.05, seed: int = 0
) -> tuple[float, float, float]:
    """Mean and percentile-bootstrap ``1 - alpha`` confidence interval of the mean: ``(mean, lo, hi)``.

    Non-finite values (None, NaN, inf) are dropped first. One value gives ``lo = hi = mean``; no value gives
    ``(nan, nan, nan)``. The interval is widened to contain the mean if resampling round-off puts it outside.
    Deterministic for a given ``seed``.
    """
    x = np.asarray([np.nan if v is None else float(v) for v in values], dtype=float).ravel()
    x = x[np.isfinite(x)]
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    m = float(x.mean())
    if x.size == 1 or np.all(x == x[0]):
        return (m, m, m)
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(int(n_resamples), x.size))].mean(axis=1)
    lo, hi = np.quantile(means, [alpha / 2, 1 - alpha / 2])
    return (m, min(float(lo), m), max(float(hi), m))


def _rolling_mean(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average (the first points average what is there)."""
    if window <= 1 or y.size == 0:
        return y
    c = np.cumsum(np.insert(y, 0, 0.0))
    i = np.arange(1, y.size + 1)
    lo = np.maximum(i - window, 0)
    return (c[i] - c[lo]) / (i - lo)


def curve_band(
    curves: Sequence[np.ndarray],
    n_points: int = 200,
    smooth: int = 1,
    n_resamples: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """Mean and bootstrap band of several ``[n, 2]`` ``(step, value)`` curves (one per seed).

    Each curve (non-finite rows dropped, optionally smoothed by a trailing ``smooth``-point moving average)
    is linearly interpolated onto a common grid of at most ``n_points`` steps spanning all curves; outside
    its own step range a curve is missing, so each grid point averages the seeds that cover it.

    Returns ``{"x", "mean", "lo", "hi", "n"}``, 1-D arrays of one length (``n``: seeds per point); empty
    arrays when no curve has a finite point.
    """
    cs = []
    for c in curves:
        c = np.asarray(c, dtype=float).reshape(-1, 2)
        c = c[np.isfinite(c).all(axis=1)]
        if len(c):
            c = c[np.argsort(c[:, 0], kind="stable")]
            cs.append(np.column_stack([c[:, 0], _rolling_mean(c[:, 1], smooth)]))
    empty = np.zeros(0)
    if not cs:
        return {"x": empty, "mean": empty, "lo": empty, "hi": empty, "n": empty.astype(int)}
    x0, x1 = min(c[0, 0] for c in cs), max(c[-1, 0] for c in cs)
    g = max(2, min(int(n_points), max(len(c) for c in cs)))
    grid = np.linspace(x0, x1, g) if x1 > x0 else np.array([x0])
    Y = np.full((len(cs), grid.size), np.nan)
    for i, c in enumerate(cs):
        inside = (grid >= c[0, 0] - 1e-9) & (grid <= c[-1, 0] + 1e-9)
        Y[i, inside] = np.interp(grid[inside], c[:, 0], c[:, 1])
    stats = [bootstrap_ci(Y[:, j], n_resamples, alpha, seed) for j in range(grid.size)]
    keep = np.array([math.isfinite(s[0]) for s in stats])
    arr = np.array(stats, dtype=float).reshape(-1, 3)
    return {
        "x": grid[keep],
        "mean": arr[keep, 0],
        "lo": arr[keep, 1],
        "hi": arr[keep, 2],
        "n": np.isfinite(Y).sum(axis=0)[keep],
    }


# --------------------------------------------------------------------------------------------- arms, labels
def flatten_config(cfg: DictConfig | dict[str, Any] | None) -> dict[str, Any]:
    """A config as ``{"dotted.key": value}`` with lists turned into tuples (hashable)."""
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
            key = f"{prefix}{k}"
            if isinstance(v, dict) and v:
                walk(v, key + ".")
            else:
                out[key] = frozen(v)

    walk(dict(cfg), "")  # type: ignore[arg-type]
    return out


def _ignored(key: str, extra: Sequence[str] = ()) -> bool:
    return any(key == k or key.startswith(k + ".") for k in (*IGNORED_KEYS, *extra))


def arm_config(run: Run, ignore: Sequence[str] = ()) -> dict[str, Any]:
    """The flat config that defines a run's arm: without the seed and :data:`IGNORED_KEYS` (plus ``ignore``);
    a fixed ``env.target`` becomes ``"fixed"`` (the target is a table row, not an arm). A run without
    ``.hydra/config.yaml`` is its own arm, ``{"run": <dir name>}``."""
    if not run.has_config:
        return {"run": run.path.name}
    flat = {k: v for k, v in flatten_config(run.config).items() if not _ignored(k, ignore)}
    if isinstance(flat.get("env.target"), tuple):
        flat["env.target"] = "fixed"
    return flat


def algo_label(c: dict[str, Any]) -> str:
    """The algorithm name of flat config ``c``: ``Expert`` for ``rsac-eval policy=expert`` runs, else the
    paper's name of ``algo.name`` (``R-SAC``, ``SAC``, ``DQN``, ``D3QN``; other names as they are)."""
    if c.get("policy") == "expert":
        return "Expert"
    name = c.get("algo.name")
    return ALGO_NAMES.get(str(name), str(name)) if name is not None else "run"


def _mechanisms(c: dict[str, Any]) -> tuple[bool, bool, bool]:
    """(expert experience, residual-like network, multi-step TD) switched on in flat config ``c``."""
    n = c.get("algo.n_step", 1)
    return (
        bool(c.get("algo.expert_pretrain", False)),
        bool(c.get("model.residual", False)),
        n is not None and int(n) > 1,
    )


def ablation_label(c: dict[str, Any]) -> str | None:
    """The paper's Table 7 label of flat config ``c``: from its ``arm`` key (``conf/arm/``) if set, else from
    the mechanisms of an R-SAC/SAC config (``algo.expert_pretrain``, ``model.residual``, ``algo.n_step > 1``):
    all on -> ``"Full"``, exactly one off -> ``"w/o ..."``; None otherwise (two or more off, DQN, ...)."""
    arm = c.get("arm")
    if isinstance(arm, str) and arm:
        return ARM_LABELS.get(arm, arm)
    if c.get("policy") is not None or c.get("algo.name", "rsac") not in ("rsac", "sac"):
        return None
    names = ("w/o Expert Experience", "w/o Residual-like Network", "w/o Multi-step TD-error")
    off = [name for name, on in zip(names, _mechanisms(c), strict=True) if not on]
    if not off:
        return "Full"
    return off[0] if len(off) == 1 else None


def differing_keys(configs: Sequence[dict[str, Any]]) -> list[str]:
    """Keys whose value (missing counts as a value) is not the same in every config, in naming priority."""
    keys = sorted({k for c in configs for k in c})
    diff = [k for k in keys if len({_hashable(c.get(k, "<unset>")) for c in configs}) > 1]
    rank = {k: i for i, k in enumerate(KEY_PRIORITY)}
    return sorted(diff, key=lambda k: (rank.get(k, len(rank)), k))


def _hashable(v: Any) -> Any:
    try:
        hash(v)
        return v
    except TypeError:
        return repr(v)


def _fmt_value(v: Any) -> str:
    if isinstance(v, bool) or v is None:
        return str(v).lower() if isinstance(v, bool) else "null"
    if isinstance(v, tuple):
        return "[" + ",".join(_fmt_value(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def _distinguishing(configs: Sequence[dict[str, Any]], candidates: Sequence[str]) -> list[str]:
    """A small subset of ``candidates`` (greedy, in order on ties) whose values tell ``configs`` apart."""
    chosen: list[str] = []

    def groups(keys: list[str]) -> int:
        return len({tuple(_hashable(c.get(k, "<unset>")) for k in keys) for c in configs})

    target = groups(list(candidates))
    while groups(chosen) < target:
        best = max((k for k in candidates if k not in chosen), key=lambda k: groups([*chosen, k]))
        chosen.append(best)
    return [k for k in candidates if k in chosen]


def _kv_label(c: dict[str, Any], keys: Sequence[str]) -> str:
    return ", ".join(f"{k}={_fmt_value(c.get(k))}" for k in keys)


def arm_labels(configs: Sequence[dict[str, Any]]) -> list[str]:
    """Names of arms given their flat configs (:func:`arm_config`), in the same order.

    - One arm: its ablation label from an explicit ``arm`` key, else its algorithm name (``R-SAC``, ...).
    - The paper's ablation, i.e. every arm has a Table 7 label (:func:`ablation_label`), ``Full`` is among
      them, and more than ``algo.n_step`` varies (a pure n-step sweep is the paper's multi-step comparison
      and keeps ``algo.n_step=...`` names) or ``arm`` keys are set: the paper's labels.
    - Otherwise, when ``algo.name`` differs: the algorithm names (DQN, D3QN, SAC, R-SAC).
    - Otherwise: the differing ``key=value`` pairs (a small subset that tells the arms apart).

    Arms that still share a name get the ``key=value`` pairs that tell them apart appended in parentheses.
    """
    configs = list(configs)
    if not configs:
        return []
    if len(configs) == 1:
        c = configs[0]
        if isinstance(c.get("arm"), str):
            return [ablation_label(c) or str(c["arm"])]
        if "run" in c and len(c) == 1:
            return [str(c["run"])]
        return [algo_label(c)]
    diff = differing_keys(configs)
    abl = [ablation_label(c) for c in configs]
    explicit = any(isinstance(c.get("arm"), str) for c in configs)
    if all(abl) and "Full" in abl and len(set(abl)) > 1 and (explicit or set(diff) - {"algo.n_step"}):
        base = [str(a) for a in abl]
        implied = {"arm", "algo.n_step", "model.residual", "algo.expert_pretrain"}
    elif "algo.name" in diff or "policy" in diff:
        base = [algo_label(c) for c in configs]
        implied = {"algo.name"}
    else:
        base = [""] * len(configs)
        implied = set()
    labels = list(base)
    for name in set(base):
        idx = [i for i, b in enumerate(base) if b == name]
        if len(idx) < 2 and name:
            continue
        sub = [configs[i] for i in idx]
        cand = [k for k in differing_keys(sub) if k not in implied] or differing_keys(sub)
        keys = _distinguishing(sub, cand) if len(sub) > 1 else []
        for i in idx:
            kv = _kv_label(configs[i], keys)
            labels[i] = f"{name} ({kv})" if name and kv else (name or kv or "run")
    return labels


# -------------------------------------------------------------------------------------------- paper numbers
@dataclass(frozen=True)
class PaperRef:
    """The paper's (steps, path length) for one arm and target, and where it is printed."""

    steps: float
    path_length: float
    source: str


def _paper_start_ok(c: dict[str, Any], target: str) -> bool:
    if c.get("env.layout", "paper") != "paper" or target not in paper.OPTIMAL_LENGTH:
        return False
    start = c.get("eval.start") or c.get("env.start", (0, 0))
    try:
        return tuple(float(v) for v in start) == paper.START
    except (TypeError, ValueError):
        return False


def paper_reference(config: dict[str, Any], target: str, dynamic: bool | None = None) -> PaperRef | None:
    """The paper's numbers for an arm (flat config, see :func:`flatten_config`) at ``target`` ("x,y"), or None.

    R-SAC with every mechanism on: Table 3 (static) / Table 5 (dynamic) for the 7 paper targets (also in
    Tables 4/6/7 at (500, 500)); DQN and D3QN: Table 4 / Table 6 at (500, 500); an ablation arm
    (:func:`ablation_label`): Table 7 at (500, 500), static only. Only for the paper's map and start (0, 0),
    and not for ``rsac-eval`` runs of the expert or of a checkpoint (``policy`` / ``checkpoint`` set).
    """
    if dynamic is None:
        dynamic = bool(config.get("env.dynamic", False))
    if not _paper_start_ok(config, target) or config.get("policy") is not None or config.get("checkpoint"):
        return None
    name = config.get("algo.name")
    abl = ablation_label(config)
    at_500 = target == "500,500"
    if name in ("dqn", "d3qn"):
        if not at_500:
            return None
        table = paper.COMPARE_DYNAMIC if dynamic else paper.COMPARE_STATIC
        s, p = table[ALGO_NAMES[str(name)]]
        return PaperRef(s, p, "Table 6" if dynamic else "Table 4")
    if abl == "Full" and name in ("rsac", None):
        s, p = (paper.RSAC_DYNAMIC if dynamic else paper.RSAC_STATIC)[target]
        src = ("Tables 5, 6" if dynamic else "Tables 3, 4, 7") if at_500 else ("Table 5" if dynamic else "Table 3")
        return PaperRef(s, p, src)
    if abl in paper.ABLATION and not dynamic and at_500:
        s, p = paper.ABLATION[abl]
        return PaperRef(s, p, "Table 7")
    return None


# -------------------------------------------------------------------------------------------------- grouping
@dataclass
class Arm:
    """Runs of one config (all seeds). ``config``: the flat arm config (:func:`arm_config`)."""

    config: dict[str, Any]
    runs: list[Run] = field(default_factory=list)
    label: str = ""

    @property
    def dynamic(self) -> bool:
        return bool(self.config.get("env.dynamic", False))

    @property
    def seeds(self) -> list[int | None]:
        return [r.seed for r in self.runs]


@dataclass
class Section:
    """The arms of one field mode (static or dynamic obstacles)."""

    dynamic: bool
    arms: list[Arm]

    @property
    def title(self) -> str:
        return "Dynamic obstacles" if self.dynamic else "Static obstacles"

    @property
    def slug(self) -> str:
        return "dynamic" if self.dynamic else "static"


def _sortable(v: Any) -> tuple[int, Any]:
    if isinstance(v, bool) or v is None:
        return (0, str(v))
    if isinstance(v, int | float):
        return (1, float(v))
    return (2, str(v))


#: Values of a config key that mean "this feature is off" (see :func:`drop_neutral_new_keys`).
NEUTRAL_VALUES: tuple[Any, ...] = (None, False, 0, (), "")


def drop_neutral_new_keys(configs: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Configs with the keys that only some runs have removed where their value is neutral (None, false,
    0, empty): a key added to ``conf/`` after older runs were made, left at its do-nothing default, does not
    split those runs into two arms. A key set to anything else in some run still separates it."""
    configs = [dict(c) for c in configs]
    every = set.intersection(*(set(c) for c in configs)) if configs else set()
    for c in configs:
        for k in [k for k in c if k not in every]:
            v = c[k]
            if any(v is n or (type(v) is type(n) and v == n) for n in NEUTRAL_VALUES):
                del c[k]
    return configs


def group_runs(runs: Sequence[Run], ignore: Sequence[str] = ()) -> list[Section]:
    """Group runs into arms (same :func:`arm_config`) and sections (static first), label and order the arms
    (the paper's table order for paper labels, else by the differing config values), runs by seed."""
    arms: dict[Any, Arm] = {}
    configs = drop_neutral_new_keys([arm_config(r, ignore) for r in runs])
    for r, cfg in zip(runs, configs, strict=True):
        key = tuple(sorted((k, _hashable(v)) for k, v in cfg.items()))
        arms.setdefault(key, Arm(config=cfg)).runs.append(r)
    sections = []
    for dyn in (False, True):
        sec_arms = [a for a in arms.values() if a.dynamic == dyn]
        if not sec_arms:
            continue
        for a, lab in zip(sec_arms, arm_labels([a.config for a in sec_arms]), strict=True):
            a.label = lab
            a.runs.sort(key=lambda r: (r.seed is None, r.seed or 0, str(r.path)))
        diff = differing_keys([a.config for a in sec_arms])
        rank = {lab: i for i, lab in enumerate(LABEL_ORDER)}

        def order(a: Arm, diff: list[str] = diff, rank: dict[str, int] = rank) -> tuple[Any, ...]:
            base = a.label.split(" (")[0]
            return (rank.get(base, len(rank)), tuple(_sortable(a.config.get(k)) for k in diff), a.label)

        sections.append(Section(dyn, sorted(sec_arms, key=order)))
    return sections


def _target_order(keys: Iterable[str]) -> list[str]:
    paper_keys = [paper.target_key(t) for t in paper.TARGETS]
    keys = set(keys)
    return [k for k in paper_keys if k in keys] + sorted(k for k in keys if k not in paper_keys)


def _target_title(key: str) -> str:
    return f"({key.replace(',', ', ')})" if key != "random" else "random"


# ---------------------------------------------------------------------------------------------------- tables
def summarize_section(section: Section, n_resamples: int = 2000, seed: int = 0) -> list[dict[str, Any]]:
    """One row per target x arm: ``{"section", "target", "arm", "seeds", "metrics": {name: {"mean", "lo",
    "hi", "n"}}, "paper": {...} | None, "optimum": float | None}``.

    Metrics (each run's ``eval.json`` row is one sample; steps and path lengths are over successful
    episodes, so a run without a success contributes none): ``steps``, ``path_length``, ``success_rate``,
    ``collision_rate``, ``out_of_field_rate``, ``timeout_rate``, ``optimality_ratio``, ``spl``,
    ``optimal_path_length`` (ours, to the goal disk) and ``episodes`` (summed, as ``mean``)."""
    metric_keys = {
        "steps": "mean_steps",
        "path_length": "mean_path_length",
        "success_rate": "success_rate",
        "collision_rate": "collision_rate",
        "out_of_field_rate": "out_of_field_rate",
        "timeout_rate": "timeout_rate",
        "optimality_ratio": "optimality_ratio",
        "spl": "spl",
        "optimal_path_length": "optimal_path_length",
    }
    rows = []
    targets = _target_order({t for a in section.arms for r in a.runs for t in r.targets})
    for t in targets:
        for a in section.arms:
            evals = [r.targets[t] for r in a.runs if t in r.targets]
            if not evals:
                continue
            metrics = {}
            for name, key in metric_keys.items():
                vals = [e.get(key) for e in evals]
                m, lo, hi = bootstrap_ci(vals, n_resamples=n_resamples, seed=seed)
                n = int(sum(v is not None and math.isfinite(float(v)) for v in vals))
                metrics[name] = {"mean": m, "lo": lo, "hi": hi, "n": n}
            ref = paper_reference(a.config, t, section.dynamic)
            rows.append(
                {
                    "section": section.slug,
                    "target": t,
                    "arm": a.label,
                    "seeds": len(evals),
                    "episodes": int(sum(int(e.get("episodes", 0) or 0) for e in evals)),
                    "metrics": metrics,
                    "paper": None
                    if ref is None
                    else {"steps": ref.steps, "path_length": ref.path_length, "source": ref.source},
                    "optimum": paper.OPTIMAL_LENGTH.get(t) if _paper_start_ok(a.config, t) else None,
                }
            )
    return rows


def _num(x: float | None, nd: int) -> str:
    return MISSING if x is None or not math.isfinite(x) else f"{x:.{nd}f}"


def format_cell(stat: dict[str, Any], nd: int, seeds: int | None = None) -> str:
    """``mean [lo, hi]`` (95 % bootstrap CI over seeds), a plain ``mean`` for one seed, ``—`` for none;
    ``(k/n)`` appended when only ``k`` of ``n`` seeds had a value."""
    n = stat["n"]
    if n == 0:
        return MISSING
    s = (
        _num(stat["mean"], nd)
        if n == 1
        else f"{_num(stat['mean'], nd)} [{_num(stat['lo'], nd)}, {_num(stat['hi'], nd)}]"
    )
    if seeds is not None and n < seeds:
        s += f" ({n}/{seeds})"
    return s


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in rows]
    return out


def steps_table(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Markdown: Target | Arm | Seeds | Steps | Path length | Paper steps | Paper path length | Paper source |
    Optimum (the paper's format, Tables 3-7, with our CI and the exact optimum)."""
    body = []
    for r in rows:
        m, p = r["metrics"], r["paper"]
        body.append(
            [
                _target_title(r["target"]),
                r["arm"],
                str(r["seeds"]),
                format_cell(m["steps"], 1, r["seeds"]),
                format_cell(m["path_length"], 2, r["seeds"]),
                MISSING if p is None else f"{p['steps']:g}",
                MISSING if p is None else f"{p['path_length']:.2f}",
                MISSING if p is None else p["source"],
                _num(r["optimum"], 2),
            ]
        )
    header = ["Target", "Arm", "Seeds", "Steps", "Path length", "Paper steps", "Paper path length", "Paper source"]
    return _md_table([*header, "Optimum"], body)


def quality_table(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Markdown: Target | Arm | Seeds | Episodes | Success | Collision | Out of field | Timeout |
    Optimality ratio | SPL | Optimum to goal disk | Paper ratio."""
    body = []
    for r in rows:
        m, p = r["metrics"], r["paper"]
        paper_ratio = MISSING
        if p is not None and r["optimum"]:
            paper_ratio = f"{p['path_length'] / r['optimum']:.3f}"
        body.append(
            [
                _target_title(r["target"]),
                r["arm"],
                str(r["seeds"]),
                str(r["episodes"]),
                format_cell(m["success_rate"], 2),
                format_cell(m["collision_rate"], 2),
                format_cell(m["out_of_field_rate"], 2),
                format_cell(m["timeout_rate"], 2),
                format_cell(m["optimality_ratio"], 3, r["seeds"]),
                format_cell(m["spl"], 3),
                format_cell(m["optimal_path_length"], 2),
                paper_ratio,
            ]
        )
    header = ["Target", "Arm", "Seeds", "Episodes", "Success", "Collision", "Out of field", "Timeout"]
    header += ["Optimality ratio", "SPL", "Optimum to goal disk (ours)", "Paper ratio"]
    return _md_table(header, body)


# --------------------------------------------------------------------------------------------------- figures
def _field(run: Run | None) -> tuple[float, float, float]:
    """(width, height, robot_radius) of a run's field (the paper's 600 x 600 unless its layout says else)."""
    env_cfg = run.config.get("env") if run is not None and run.has_config else None
    if env_cfg is None:
        return (*paper.FIELD_SIZE, 0.0)
    radius = float(env_cfg.get("robot_radius", 0.0) or 0.0)
    layout = env_cfg.get("layout", "paper")
    if layout in ("paper", None):
        return (*paper.FIELD_SIZE, radius)
    try:
        from rsac_rl.configs import env_kwargs
        from rsac_rl.envs import FieldEnv

        env = FieldEnv(**{**env_kwargs(env_cfg), "num_envs": 1})
        return (float(env.width), float(env.height), radius)
    except Exception as e:  # the figure falls back to the paper's field size
        log.warning("field size of layout %r unknown (%s): using %s", layout, e, paper.FIELD_SIZE)
        return (*paper.FIELD_SIZE, radius)


def _first_episodes(arm: Arm) -> dict[str, tuple[Run, Any]]:
    """Per target, the first evaluation episode (a TensorDict ``[1]``) of the arm's first run (lowest seed)
    whose ``rollouts.pt`` holds that target (sweeps over ``env.target`` evaluate one target per run)."""
    out: dict[str, tuple[Run, Any]] = {}
    for r in arm.runs:
        want = set(r.targets) - set(out)
        if not want and r.targets:
            continue
        ro = r.rollouts
        if ro is None and (r.path / "rollouts.pt").is_file():
            try:
                ro = load_rollouts(r.path)
            except Exception as e:  # a broken file: try the next seed
                log.warning("cannot read %s: %s", r.path / "rollouts.pt", e)
        for t, td in (ro or {}).items():
            if t not in out and td.batch_size[0] > 0:
                out[t] = (r, td[:1].clone())
    return out


def path_figure(section: Section, path: Path) -> Path:
    """Write the path grid of a section (rows: arms, columns: targets) to ``path``."""
    from rsac_rl.analysis.figures import plot_path_grid

    episodes = [_first_episodes(a) for a in section.arms]
    targets = _target_order(
        {t for e in episodes for t in e} | {t for a in section.arms for r in a.runs for t in r.targets}
    )
    panels, labels = [], []
    first = next((run for e in episodes for run, _ in e.values()), section.arms[0].runs[0] if section.arms else None)
    width, height, radius = _field(first)
    for a, eps in zip(section.arms, episodes, strict=True):
        evaluated = {t for r in a.runs for t in r.targets} | set(eps)
        row: list[tuple[str, Any] | None] = []
        for t in targets:
            if t not in evaluated:
                row.append(None)
            elif t not in eps:
                row.append((_target_title(t), None))
            else:
                run, res = eps[t]
                ok = bool(res["success"][0])
                status = "reached" if ok else ("collision" if bool(res["collision"][0]) else "not reached")
                title = (
                    f"{_target_title(t)}, seed {run.seed if run.seed is not None else '?'}: {status}\n"
                    f"{int(res['steps'][0])} steps, path {float(res['path_length'][0]):.1f}"
                )
                row.append((title, res))
        panels.append(row)
        labels.append(a.label)
    return plot_path_grid(
        panels,
        path,
        labels,
        width=width,
        height=height,
        dynamic=section.dynamic,
        robot_radius=radius,
        suptitle=f"{section.title}: first evaluation episode of each arm"
        + (" (obstacles at the last step, start positions dashed)" if section.dynamic else ""),
    )


def curve_figure(
    sections: Sequence[Section],
    metric: str,
    path: Path,
    ylabel: str,
    smooth: int = 1,
    n_resamples: int = 2000,
    seed: int = 0,
    logy: bool = False,
) -> tuple[Path, dict[str, int]]:
    """Write mean curves with 95 % bootstrap bands of ``metric`` per arm (one panel per section).
    Returns the path and ``{arm label: seeds with the metric}``."""
    from rsac_rl.analysis.figures import plot_curve_bands

    groups: dict[str, list[dict[str, Any]]] = {}
    counts: dict[str, int] = {}
    for sec in sections:
        series = []
        for a in sec.arms:
            curves = [r.curves[metric] for r in a.runs if metric in r.curves and len(r.curves[metric])]
            band = curve_band(curves, smooth=smooth, n_resamples=n_resamples, seed=seed)
            counts[f"{sec.slug}/{a.label}"] = len(curves)
            if band["x"].size:
                series.append({"label": f"{a.label} ({len(curves)} seed{'s' if len(curves) > 1 else ''})", **band})
        groups[sec.title] = series
    title = f"{metric}: mean over seeds, 95 % bootstrap band" + (
        f", {smooth}-point moving average" if smooth > 1 else ""
    )
    return plot_curve_bands(groups, path, ylabel, suptitle=title, logy=logy), counts


# ---------------------------------------------------------------------------------------------------- report
def _rel(p: Path, base: Path) -> str:
    try:
        return str(p.resolve().relative_to(base.resolve()))
    except ValueError:
        return str(p)


def _json_safe(o: Any) -> Any:
    if isinstance(o, dict):
        return {str(k): _json_safe(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_json_safe(v) for v in o]
    if isinstance(o, float | np.floating):
        return float(o) if math.isfinite(float(o)) else None
    if isinstance(o, np.integer):
        return int(o)
    return o


def build_report(
    dirs: Sequence[str | Path],
    out: str | Path | None = None,
    n_resamples: int = 2000,
    seed: int = 0,
    smooth: int = 1,
    ignore: Sequence[str] = (),
) -> Path:
    """Build ``report.md``, ``report.json`` and the figures in ``out`` (default: ``dirs[0]``) from every run
    below ``dirs`` (see the module docstring). Returns the path of ``report.md``.

    Raises:
        FileNotFoundError: a dir does not exist or holds no run (no ``eval.json``).
    """
    if not dirs:
        raise FileNotFoundError("no run dirs given")
    paths: list[Path] = []
    for d in dirs:
        if not Path(d).is_dir():
            raise FileNotFoundError(f"{d}: no such directory")
        found = find_runs(d)
        if not found:
            raise FileNotFoundError(f"{d}: no runs found (no eval.json at or below it)")
        paths += [p for p in found if p not in paths]
    out_dir = Path(out if out is not None else dirs[0])
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = []
    for p in paths:
        try:
            runs.append(load_run(p, rollouts=False))
        except (OSError, ValueError) as e:
            log.warning("skipping %s: %s", p, e)
    if not runs:
        raise FileNotFoundError(f"no readable runs under {', '.join(map(str, dirs))}")
    sections = group_runs(runs, ignore)

    lines = ["# R-SAC report", ""]
    lines += [
        f"{len(runs)} run(s) in {sum(len(s.arms) for s in sections)} arm(s) from "
        + ", ".join(f"`{d}`" for d in dirs)
        + ".",
        "",
        "How to read the tables:",
        "",
        "- **Steps** and **Path length**: each run's mean over its *successful* evaluation episodes; the cell is "
        f"the mean over seeds and, with two or more seeds, its 95 % percentile-bootstrap CI ({n_resamples} "
        "resamples) as `mean [lo, hi]`; `(k/n)`: only k of the n seeds reached the target. Rates, optimality "
        "ratio and SPL are aggregated over seeds the same way.",
        "- **Paper**: the paper's R-SAC numbers per target (Table 3 static, Table 5 dynamic), DQN / D3QN / R-SAC "
        "at (500, 500) (Tables 4 / 6) and the ablation arms (Table 7, static, (500, 500)); `—` where the paper "
        "has no number for that arm. The paper reports a single run.",
        "- **Optimum**: the exact shortest collision-free path from (0, 0) to the target point on the paper's map "
        "(visibility graph, `rsac_rl.paper.OPTIMAL_LENGTH`). Our `optimal_path_length` in `eval.json` "
        "(**Optimum to goal disk**) ends where the path enters the goal disk, i.e. optimum − `env.goal_radius` "
        "(5 by default), the same finish line our robot has; our **Optimality ratio** (path length / that "
        "optimum, ≥ 1 in static fields) and **SPL** (success weighted by path length) use it. **Paper ratio**: "
        "the paper's path length / the exact optimum.",
        "",
    ]
    # arms
    lines += ["## Arms", ""]
    body = []
    for sec in sections:
        diff = differing_keys([a.config for a in sec.arms])
        shown = [
            *diff,
            *(k for k in ("algo.name", "algo.n_step", "model.residual", "algo.expert_pretrain") if k not in diff),
        ]
        for a in sec.arms:
            kv = [f"`{k}={_fmt_value(a.config.get(k))}`" for k in shown if k in a.config]
            more = len(kv) - MAX_ARM_KEYS
            cfg = ", ".join(kv[:MAX_ARM_KEYS]) + (f" … (+{more} more in report.json)" if more > 0 else "")
            cfg = cfg or MISSING
            seeds = ", ".join(MISSING if s is None else str(s) for s in a.seeds)
            body.append([a.label, sec.slug, str(len(a.runs)), seeds, cfg])
    lines += _md_table(["Arm", "Field", "Runs", "Seeds", "Config (differing keys first)"], body)
    lines.append("")

    all_rows: list[dict[str, Any]] = []
    figures: dict[str, str] = {}
    for sec in sections:
        rows = summarize_section(sec, n_resamples, seed)
        all_rows += rows
        lines += [f"## {sec.title}", ""]
        lines += ["### Steps and path length (the paper's Tables 3-7)", ""]
        lines += steps_table(rows) + [""]
        lines += ["### Outcomes and path quality", ""]
        lines += quality_table(rows) + [""]
        name = "paths.png" if len(sections) == 1 else f"paths_{sec.slug}.png"
        try:
            path_figure(sec, out_dir / name)
            figures[f"paths_{sec.slug}"] = name
            lines += [
                "### Paths",
                "",
                f"![paths]({name})",
                "",
                "One row per arm, one panel per target: the first evaluation episode of the arm's first run "
                "(lowest seed) over the obstacles (blue: reached the target, red: did not; black dashed: the "
                "exact optimum"
                + (
                    "; obstacles where they were at the episode's last step, start positions dashed, like the "
                    "paper's Figs. 10/11)."
                    if sec.dynamic
                    else "), like the paper's Figs. 7/8."
                ),
                "",
            ]
        except Exception as e:
            log.exception("path figure of %s failed", sec.slug)
            lines += [f"Path figure failed: {e}", ""]

    lines += ["## Training curves", ""]
    for metric, fname, ylabel, figs, logy in (
        (REWARD_METRIC, "reward_curves.png", "episode reward", "Figs. 9/12/13/15", False),
        (TD_METRIC, "td_error_curves.png", "TD error", "Figs. 14/16", False),
    ):
        _, counts = curve_figure(sections, metric, out_dir / fname, ylabel, smooth, n_resamples, seed, logy)
        figures[metric] = fname
        missing = [k for k, v in counts.items() if v == 0]
        lines += [
            f"![{ylabel}]({fname})",
            "",
            f"`{metric}` per arm (like the paper's {figs}): the mean over seeds on a common step grid (env frames "
            "after pre-training; each seed's curve interpolated linearly) with a 95 % bootstrap band across seeds"
            + (f"; each curve smoothed by a {smooth}-point moving average" if smooth > 1 else "")
            + "."
            + (f" No `{metric}` logged by: {', '.join(missing)}." if missing else ""),
            "",
        ]

    lines += ["## Runs", ""]
    body = []
    label_of = {id(r): a.label for s in sections for a in s.arms for r in a.runs}
    for r in runs:
        ev = r.eval
        body.append(
            [
                f"`{_rel(r.path, out_dir)}`",
                label_of.get(id(r), MISSING),
                MISSING if r.seed is None else str(r.seed),
                ", ".join(_target_title(t) for t in _target_order(r.targets)) or MISSING,
                str(ev.get("env_frames", MISSING)),
                str(ev.get("train_wall_s", MISSING)),
                "yes" if r.curves else "no",
                "yes" if (r.path / "rollouts.pt").is_file() else "no",
            ]
        )
    lines += _md_table(["Run dir", "Arm", "Seed", "Targets", "Env frames", "Train s", "Curves", "Rollouts"], body)
    lines.append("")

    report = out_dir / "report.md"
    report.write_text("\n".join(lines))
    data = {
        "dirs": [str(d) for d in dirs],
        "n_resamples": n_resamples,
        "arms": [
            {
                "label": a.label,
                "section": s.slug,
                "seeds": a.seeds,
                "runs": [str(r.path) for r in a.runs],
                "config": {k: _fmt_value(v) for k, v in a.config.items()},
            }
            for s in sections
            for a in s.arms
        ],
        "rows": all_rows,
        "figures": figures,
    }
    (out_dir / "report.json").write_text(json.dumps(_json_safe(data), indent=1))
    log.info("wrote %s", report)
    return report


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``rsac-report DIR [DIR ...] [--out OUT]``; returns the exit status (2: no runs)."""
    ap = argparse.ArgumentParser(
        prog="rsac-report",
        description="Tables (like the paper's Tables 3-7) and figures (paths, reward and TD-error curves) "
        "from rsac-train run dirs and multirun sweeps.",
    )
    ap.add_argument("dirs", nargs="+", help="run dirs or multirun sweep dirs (searched for eval.json)")
    ap.add_argument("--out", default=None, help="output dir for report.md and the PNGs (default: the first DIR)")
    ap.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples (default 2000)")
    ap.add_argument("--seed", type=int, default=0, help="bootstrap RNG seed (default 0)")
    ap.add_argument("--smooth", type=int, default=1, help="moving-average window of the curves (default 1: raw)")
    ap.add_argument(
        "--ignore",
        action="append",
        default=[],
        metavar="KEY",
        help="config key (or prefix) that does not separate arms, besides seed (repeatable)",
    )
    ap.add_argument("-v", "--verbose", action="store_true", help="log progress")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(message)s")
    try:
        report = build_report(args.dirs, args.out, args.resamples, args.seed, args.smooth, args.ignore)
    except FileNotFoundError as e:
        print(f"rsac-report: error: {e}", file=sys.stderr)  # noqa: T201
        return 2
    print(report)  # noqa: T201
    return 0


if __name__ == "__main__":
    sys.exit(main())
