"""Learners: SAC (continuous R-SAC and discrete SAC) and the shared gradient-step updater."""

from rsac_rl.agents.common import Updater
from rsac_rl.agents.sac import make_discrete_sac_loss, make_optimizer, make_sac_loss

__all__ = ["Updater", "make_discrete_sac_loss", "make_optimizer", "make_sac_loss"]
