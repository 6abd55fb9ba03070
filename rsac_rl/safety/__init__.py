"""Safety: a shield any policy can wear (action replacement before each step) and a stuck recovery."""

from typing import Any

from rsac_rl.safety.recovery import StuckRecovery
from rsac_rl.safety.shield import SafetyShield

__all__ = ["SafetyShield", "StuckRecovery", "wear"]


def wear(policy: Any, shield: bool, recovery: bool) -> Any:
    """``policy`` as evaluated with ``eval.shield`` / ``eval.recovery``: the recovery inside the shield, so
    the shield also checks the recovery's sampled actions."""
    if recovery:
        policy = StuckRecovery(policy)
    return SafetyShield(policy) if shield else policy
