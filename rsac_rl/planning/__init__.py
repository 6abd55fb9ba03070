"""The exact planner: shortest collision-free paths among rectangles (visibility graph).

:func:`shortest_path` gives one robot's whole path; :func:`plan_batch` gives the length and the next
waypoint for a batch of robots at once (the expert re-plans with it every step).
"""

from rsac_rl.planning.visgraph import BatchPlan, PlanResult, blocked_reason, plan_batch, shortest_path

__all__ = ["BatchPlan", "PlanResult", "blocked_reason", "plan_batch", "shortest_path"]
