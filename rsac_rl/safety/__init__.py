"""Safety: a shield any policy can wear (action replacement before each step) and a stuck recovery."""

from typing import Any

from omegaconf import DictConfig

from rsac_rl.configs import RECOVERY_BY
from rsac_rl.safety.recovery import StuckRecovery
from rsac_rl.safety.shield import SafetyShield

__all__ = ["RECOVERY_BY", "SafetyShield", "StuckRecovery", "safety_record", "wear"]

#: Decisions the planner drives a stuck robot (``eval.recovery_by=expert``): more than any episode, so once the
#: monitor trips the planner finishes the episode.
EXPERT_ESCAPE = 1_000_000


def wear(policy: Any, shield: bool, recovery: bool, recovery_by: str = "sample") -> Any:
    """``policy`` as evaluated with ``eval.shield`` / ``eval.recovery`` / ``eval.recovery_by``: the recovery
    inside the shield, so the shield also checks the recovery's actions. ``recovery_by="sample"``: the
    policy's own sampled actions for 20 decisions; ``"expert"``: the exact planner's (clearance 0, the shortest
    path; the shield keeps it clear of obstacles), until the episode ends
    (:class:`~rsac_rl.safety.recovery.StuckRecovery`)."""
    if recovery_by not in RECOVERY_BY:
        raise ValueError(f"eval.recovery_by={recovery_by!r} is invalid: one of {', '.join(RECOVERY_BY)}")
    if recovery and recovery_by == "expert":
        from rsac_rl.planning.expert import EnvBoundExpert

        policy = StuckRecovery(policy, escape_steps=EXPERT_ESCAPE, fallback=EnvBoundExpert("exact"))
    elif recovery:
        policy = StuckRecovery(policy)
    return SafetyShield(policy) if shield else policy


def safety_record(ev: DictConfig) -> dict[str, Any]:
    """What ``eval.json`` records of the safety layers an ``eval`` config section puts on the policy."""
    return {"shield": ev.shield, "recovery": ev.recovery, "recovery_by": ev.recovery_by if ev.recovery else None}
