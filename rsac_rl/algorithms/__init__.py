"""Learners: SAC (continuous R-SAC and discrete SAC), DQN / D3QN baselines and the shared updater."""

from rsac_rl.algorithms.dqn import (
    dqn_priority,
    make_dqn_exploration,
    make_dqn_loss,
    make_dqn_optimizer,
    pretrain_qnet,
    q_margin_loss,
)
from rsac_rl.algorithms.sac import make_discrete_sac_loss, make_optimizer, make_sac_loss
from rsac_rl.algorithms.updater import Updater

__all__ = [
    "Updater",
    "dqn_priority",
    "make_discrete_sac_loss",
    "make_dqn_exploration",
    "make_dqn_loss",
    "make_dqn_optimizer",
    "make_optimizer",
    "make_sac_loss",
    "pretrain_qnet",
    "q_margin_loss",
]
