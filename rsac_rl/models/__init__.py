"""Residual-like MLP (paper Fig. 3) and the actor / critic / Q-network builders sized from specs."""

from rsac_rl.models.builders import (
    make_discrete_actor,
    make_discrete_critic,
    make_qnet,
    make_sac_actor,
    make_sac_critic,
)
from rsac_rl.models.residual import DuelingHead, DuelingQNet, ResidualMLP

__all__ = [
    "DuelingHead",
    "DuelingQNet",
    "ResidualMLP",
    "make_discrete_actor",
    "make_discrete_critic",
    "make_qnet",
    "make_sac_actor",
    "make_sac_critic",
]
