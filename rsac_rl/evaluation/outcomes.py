"""How an evaluated episode ends: :data:`OUTCOMES`, :func:`outcome_of` one episode, and the colour the path
figures (:mod:`rsac_rl.evaluation.figures`) draw each outcome in (:data:`OUTCOME_COLORS`).

Episode results are :func:`rsac_rl.evaluation.rollout.rollout`'s format (a TensorDict ``[N]``, or a dict of
tensors as in ``rollouts.pt``) with the flags ``success`` and ``collision``. The outcome filters, counts and
tables over many episodes are in :mod:`rsac_rl.analysis.episodes`, which re-exports these names.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from tensordict import TensorDictBase

__all__ = ["OUTCOMES", "OUTCOME_COLORS", "outcome_of"]

#: The ways an episode ends (exclusive and exhaustive: a timeout is any episode that neither reached the
#: target nor collided before its step limit).
OUTCOMES: tuple[str, ...] = ("success", "collision", "timeout")
#: Path colours by outcome in the figures.
OUTCOME_COLORS: dict[str, str] = {"success": "tab:blue", "collision": "tab:red", "timeout": "tab:orange"}


def outcome_of(res: TensorDictBase | Mapping[str, Any], index: int) -> str:
    """The outcome (one of :data:`OUTCOMES`) of episode ``index`` of episode results ``res`` ``[N]``."""
    if bool(res["success"][index]):
        return "success"
    return "collision" if bool(res["collision"][index]) else "timeout"
