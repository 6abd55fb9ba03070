"""Safety: a shield any policy can wear (action replacement before each step)."""

from rsac_rl.safety.shield import SafetyShield

__all__ = ["SafetyShield"]
