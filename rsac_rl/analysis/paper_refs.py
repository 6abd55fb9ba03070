"""Which of the paper's numbers (Tables 3-7, :mod:`rsac_rl.paper`) an arm's measurements are compared with."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from rsac_rl import paper
from rsac_rl.analysis.grouping import ALGO_NAMES, ARM_LABELS

__all__ = ["PaperRef", "ablation_label", "paper_reference", "paper_start"]

_WITHOUT = ("w/o Expert Experience", "w/o Residual-like Network", "w/o Multi-step TD-error")


@dataclass(frozen=True)
class PaperRef:
    """The paper's (steps, path length) for one arm and target, and where it is printed."""

    steps: float
    path_length: float
    source: str


def ablation_label(c: dict[str, Any]) -> str | None:
    """The paper's Table 7 label of flat config ``c`` (:func:`~rsac_rl.analysis.grouping.arm_config`): from
    its ``arm`` tag when that is an ablation arm (``conf/arm/``), else from the mechanisms of an R-SAC/SAC
    config (``algo.expert_pretrain``, ``model.residual``, ``algo.n_step > 1``): all on -> ``"Full"``,
    exactly one off -> ``"w/o ..."``; None otherwise (two or more off, DQN, the expert, ...)."""
    arm = c.get("arm")
    if arm in ("full", "no_expert", "no_residual", "no_multistep"):
        return ARM_LABELS[arm]
    if c.get("policy") is not None or c.get("algo.name", "rsac") not in ("rsac", "sac"):
        return None
    n = c.get("algo.n_step", 1)
    on = (
        bool(c.get("algo.expert_pretrain", False)),
        bool(c.get("model.residual", False)),
        n is not None and int(n) > 1,
    )
    off = [name for name, o in zip(_WITHOUT, on, strict=True) if not o]
    if not off:
        return "Full"
    return off[0] if len(off) == 1 else None


def paper_start(c: dict[str, Any], target: str) -> bool:
    """Whether flat config ``c`` evaluates ``target`` ("x,y") on the paper's map from the paper's start."""
    if c.get("env.layout", "paper") != "paper" or target not in paper.OPTIMAL_LENGTH:
        return False
    start = c.get("eval.start") or c.get("env.start", (0, 0))
    try:
        return tuple(float(v) for v in start) == paper.START
    except (TypeError, ValueError):
        return False


def paper_reference(config: dict[str, Any], target: str, dynamic: bool | None = None) -> PaperRef | None:
    """The paper's numbers for an arm (its flat config) at ``target`` ("x,y"), or None.

    R-SAC with every mechanism on: Table 3 (static) / Table 5 (dynamic) for the 7 paper targets (also in
    Tables 4/6/7 at (500, 500)); DQN and D3QN: Table 4 / Table 6 at (500, 500); an ablation arm
    (:func:`ablation_label`): Table 7 at (500, 500), static only. Only for the paper's map and start (0, 0),
    and not for ``rsac-eval`` runs of the expert or of a checkpoint (``policy`` / ``checkpoint`` set).
    """
    if dynamic is None:
        dynamic = bool(config.get("env.dynamic", False))
    if not paper_start(config, target) or config.get("policy") is not None or config.get("checkpoint"):
        return None
    name = config.get("algo.name")
    abl = ablation_label(config)
    at_500 = target == "500,500"
    if name in ("dqn", "d3qn"):
        if not at_500:
            return None
        s, p = (paper.COMPARE_DYNAMIC if dynamic else paper.COMPARE_STATIC)[ALGO_NAMES[str(name)]]
        return PaperRef(s, p, "Table 6" if dynamic else "Table 4")
    if abl == "Full" and name in ("rsac", None):
        s, p = (paper.RSAC_DYNAMIC if dynamic else paper.RSAC_STATIC)[target]
        src = ("Tables 5, 6" if dynamic else "Tables 3, 4, 7") if at_500 else ("Table 5" if dynamic else "Table 3")
        return PaperRef(s, p, src)
    if abl in paper.ABLATION and not dynamic and at_500:
        s, p = paper.ABLATION[abl]
        return PaperRef(s, p, "Table 7")
    return None
