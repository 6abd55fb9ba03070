"""Safety: a shield any policy can wear (action replacement before each step) and a stuck recovery."""

from typing import Any

from rsac_rl.safety.recovery import StuckRecovery
from rsac_rl.safety.shield import SafetyShield

__all__ = ["RECOVERY_BY", "SafetyShield", "StuckRecovery", "wear"]

#: Decisions the planner drives a stuck robot (``eval.recovery_by=expert``): more than any episode, so once the
#: monitor trips the planner finishes the episode.
EXPERT_ESCAPE = 1_000_000


#: ``eval.recovery_by``: what a stuck robot acts on during its escape.
RECOVERY_BY = ("sample", "expert")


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
