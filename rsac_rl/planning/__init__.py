"""The exact planner: shortest collision-free paths among rectangles (visibility graph), and the experts.

:func:`shortest_path` gives one robot's whole path; :func:`plan_batch` gives the length and the next
waypoint for a batch of robots at once (the expert re-plans with it every step). The experts of
``expert.kind`` (:func:`make_expert`: the exact planner, its noisy and 8-heading variants in
:mod:`~rsac_rl.planning.expert`, the reactive bug expert in :mod:`~rsac_rl.planning.reactive`) are loaded
on first use, so the planner alone imports no env code.
"""

from __future__ import annotations

import importlib
from typing import Any

from rsac_rl.planning.visgraph import BatchPlan, PlanResult, blocked_reason, plan_batch, shortest_path

_LAZY = {
    "EXPERT_KINDS": "expert",
    "EnvBoundExpert": "expert",
    "ExpertPolicy": "expert",
    "make_expert": "expert",
    "BugExpert": "reactive",
}

__all__ = ["BatchPlan", "PlanResult", "blocked_reason", "plan_batch", "shortest_path", *_LAZY]


def __getattr__(name: str) -> Any:
    """The expert names of :data:`_LAZY`, imported from their module on first access."""
    if name in _LAZY:
        return getattr(importlib.import_module(f"rsac_rl.planning.{_LAZY[name]}"), name)
    raise AttributeError(f"module 'rsac_rl.planning' has no attribute {name!r}")
