"""Learning algorithms behind one interface (:class:`Algorithm`): SAC (continuous R-SAC and discrete SAC)
and the DQN / D3QN baselines, their TorchRL loss factories, expert pre-training and the shared updater."""

from typing import Any

from omegaconf import DictConfig

from rsac_rl.algorithms.base import Algorithm, Relabel
from rsac_rl.algorithms.dqn import (
    DQN,
    dqn_priority,
    make_dqn_exploration,
    make_dqn_loss,
    make_dqn_optimizer,
    pretrain_qnet,
    q_margin_loss,
)
from rsac_rl.algorithms.sac import SAC, make_optimizer, make_sac_loss
from rsac_rl.algorithms.updater import Updater

#: ``algo.name`` -> implementation. R-SAC and plain SAC are one class; they differ by config keys only.
ALGORITHMS: dict[str, type[Algorithm]] = {"rsac": SAC, "sac": SAC, "dqn": DQN, "d3qn": DQN}


def make_algorithm(algo: DictConfig, model: DictConfig, obs_dim: int, action_spec: Any, num_headings: int) -> Algorithm:
    """The :class:`Algorithm` named by ``algo.name``, with freshly initialised networks for an env with
    ``obs_dim`` observations and the per-robot ``action_spec``."""
    if algo.name not in ALGORITHMS:
        raise ValueError(f"algo.name={algo.name!r} is invalid: one of {', '.join(ALGORITHMS)}")
    return ALGORITHMS[algo.name](algo, model, obs_dim, action_spec, num_headings)


__all__ = [
    "ALGORITHMS",
    "DQN",
    "SAC",
    "Algorithm",
    "Relabel",
    "Updater",
    "dqn_priority",
    "make_algorithm",
    "make_dqn_exploration",
    "make_dqn_loss",
    "make_dqn_optimizer",
    "make_optimizer",
    "make_sac_loss",
    "pretrain_qnet",
    "q_margin_loss",
]
