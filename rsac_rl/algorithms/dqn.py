"""DQN and dueling double DQN (D3QN), the paper's value-based baselines, from TorchRL parts.

The Q-network is a greedy :class:`~torchrl.modules.QValueActor` from
:func:`rsac_rl.models.builders.make_qnet` (``dueling=True``: ``Q = V + A - mean(A)``); the loss is
TorchRL's ``DQNLoss`` with a delayed target network (``delay_value=True``) and a TD(0) value estimator.
Per sample, with ``k = steps_to_next_obs`` (1 without n-step replay, ``<= n`` with ``MultiStepTransform``)::

    DQN:         y = R + gamma**k * (1 - terminated) * max_a Q_target(s', a)
    double DQN:  y = R + gamma**k * (1 - terminated) * Q_target(s', argmax_a Q_online(s', a))
    loss = mean_B l(Q_online(s, a) - y)        (l2 by default; PER weights applied when present)

``DQNLoss`` writes ``td_error = (Q_online(s, a) - y)**2`` with shape ``[B, 1]`` into the sample;
:func:`dqn_priority` turns it into the ``|TD error|`` ``[B]`` the replay priorities use (as for SAC).

Exploration is epsilon-greedy: ``TensorDictSequential(qnet, EGreedyModule(...))`` goes to the collector,
``EGreedyModule.step(frames)`` anneals epsilon, and evaluation / checkpoints use the greedy ``qnet``
(under ``ExplorationType.DETERMINISTIC`` the e-greedy module is a no-op anyway).
"""

from __future__ import annotations

from typing import Any

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.data import OneHot, TensorSpec
from torchrl.modules import EGreedyModule, QValueActor
from torchrl.objectives import DQNLoss, HardUpdate, SoftUpdate

from rsac_rl.algorithms.base import Algorithm, Relabel
from rsac_rl.algorithms.pretrain import fit_supervised
from rsac_rl.algorithms.updater import ForeachSoftUpdate, Updater, adam, copy_targets
from rsac_rl.config_checks import check_epsilon, check_section
from rsac_rl.configs import DQNConfig
from rsac_rl.data.expert_dataset import mc_returns
from rsac_rl.models.builders import per_robot_action_spec
from rsac_rl.models.policy import build_policy

__all__ = [
    "DQN",
    "dqn_priority",
    "make_dqn_exploration",
    "make_dqn_loss",
    "make_dqn_optimizer",
    "pretrain_qnet",
    "q_margin_loss",
]


def make_dqn_loss(
    qnet: QValueActor,
    gamma: float,
    *,
    double: bool,
    tau: float | None = 0.005,
    hard_update_interval: int | None = None,
    loss_function: str = "l2",
    action_space: str | None = None,
) -> tuple[DQNLoss, SoftUpdate | HardUpdate]:
    """``DQNLoss(delay_value=True, double_dqn=double)`` with a TD(0) estimator and its target updater.

    Args:
        qnet: greedy Q-value actor (``observation -> action_value [*B, n]``, ``action``).
        gamma: discount (must equal the replay's n-step gamma; ``gamma**steps_to_next_obs`` bootstraps).
        double: double-DQN target (online argmax, target evaluation).
        tau: ``SoftUpdate`` rate of the target network (ignored when ``hard_update_interval`` is set).
        hard_update_interval: copy the online network into the target after every this many updater
            steps (``HardUpdate``) instead of Polyak averaging.
        loss_function: ``"l2"``, ``"l1"`` or ``"smooth_l1"`` (Huber) on ``Q(s, a) - y``.
        action_space: ``"categorical"`` (int64 ``[B]`` actions, the FieldEnv's discrete mode) or
            ``"one-hot"``; ``None`` infers it from ``qnet.spec``.

    Returns:
        ``(loss, target_updater)``; ``loss(sample [B])`` returns ``{"loss": []}`` and writes
        ``sample["td_error"] [B, 1]``.
    """
    if action_space is None:
        spec = getattr(qnet, "spec", None)
        act = spec["action"] if spec is not None and "action" in spec.keys() else spec
        action_space = "one-hot" if isinstance(act, OneHot) else "categorical"
    loss = DQNLoss(
        qnet,
        loss_function=loss_function,
        delay_value=True,
        double_dqn=bool(double),
        action_space=action_space,
    )
    loss.make_value_estimator(gamma=float(gamma))
    check_section(DQNConfig, {"hard_update_interval": hard_update_interval, "target_update": tau}, "algo")
    if hard_update_interval is not None:
        # TorchRL 0.14.1's HardUpdate copies on every (interval + 1)-th step (its counter runs 0..interval);
        # interval - 1 makes the copy happen after every ``hard_update_interval`` updates
        updater: SoftUpdate | HardUpdate = HardUpdate(loss, value_network_update_interval=int(hard_update_interval) - 1)
    else:
        if tau is None:
            raise ValueError("make_dqn_loss: tau is required without hard_update_interval")
        updater = ForeachSoftUpdate(loss, tau=float(tau))
    return loss, updater


def make_dqn_optimizer(
    loss: DQNLoss,
    lr: float,
    *,
    weight_decay: float = 0.0,
    eps: float = 1e-8,
    fused: bool | None = None,
) -> torch.optim.Adam:
    """Adam over the online Q-network's parameters (the target network is not trained)."""
    params = list(loss.value_network_params.flatten_keys().values())
    return adam(params, lr, eps=eps, fused=fused, weight_decay=weight_decay)


def make_dqn_exploration(
    qnet: QValueActor,
    action_spec: TensorSpec,
    eps_init: float = 1.0,
    eps_end: float = 0.05,
    annealing_num_steps: int = 10_000,
) -> tuple[TensorDictSequential, EGreedyModule]:
    """Epsilon-greedy behaviour policy ``TensorDictSequential(qnet, EGreedyModule(...))``.

    ``action_spec`` may be per robot (``env.action_spec_unbatched``) or batched. Call
    ``egreedy.step(frames)`` after each collected batch: epsilon falls linearly from ``eps_init`` to
    ``eps_end`` over ``annealing_num_steps`` frames. Returns ``(explore, egreedy)``.
    """
    ranges = {"eps_init": eps_init, "eps_end": eps_end, "eps_annealing_frames": annealing_num_steps}
    check_section(DQNConfig, ranges, "algo")
    check_epsilon(eps_init, eps_end)
    egreedy = EGreedyModule(
        spec=per_robot_action_spec(action_spec),
        eps_init=float(eps_init),
        eps_end=float(eps_end),
        annealing_num_steps=int(annealing_num_steps),
    )
    return TensorDictSequential(qnet, egreedy), egreedy


def dqn_priority(td_error: torch.Tensor) -> torch.Tensor:
    """``|TD error|`` ``[B]`` from DQNLoss' squared TD error ``[B, 1]`` (the replay priorities' scale)."""
    return td_error.reshape(td_error.shape[0], -1)[:, 0].clamp_min(0).sqrt()


def _q_values(loss: DQNLoss, td: TensorDictBase) -> torch.Tensor:
    """Online ``Q(s, .)`` ``[B, n]`` of ``td["observation"]`` through the loss' functional parameters."""
    with loss.value_network_params.to_module(loss.value_network):
        return loss.value_network(td.select(*loss.value_network.in_keys).clone(False)).get("action_value")


def q_margin_loss(q: torch.Tensor, expert_action: torch.Tensor, margin: float) -> torch.Tensor:
    """Large-margin classification loss of DQfD (Hester et al. 2018), per sample ``[B]``:
    ``max_a [Q(s, a) + margin * (a != a_E)] - Q(s, a_E)`` (zero once the expert heading wins by ``margin``).
    """
    a_e = expert_action.reshape(-1, 1).long()
    bonus = torch.full_like(q, float(margin)).scatter(-1, a_e, 0.0)
    return (q + bonus).amax(-1) - q.gather(-1, a_e).squeeze(-1)


def pretrain_qnet(
    loss: DQNLoss,
    demos: TensorDictBase,
    returns: torch.Tensor,
    complete: torch.Tensor,
    steps: int,
    batch_size: int,
    lr: float,
    margin: float = 0.8,
    seed: int = 0,
    progress: bool = True,
) -> list[float]:
    """Supervised Q pre-training on flat expert demos ``[M]`` (the DQN counterpart of BC + MC for SAC).

    Per batch: the large-margin loss (:func:`q_margin_loss`) against ``demos["expert_action"]`` on every
    row, plus ``(Q(s, a) - G)**2`` of the executed action on rows whose Monte-Carlo return ``returns`` is
    exact (``complete`` ``[M]`` bool), which puts Q on the reward scale. Call the target updater's
    ``init_()`` afterwards. Returns the per-step losses.
    """
    params = list(loss.value_network_params.flatten_keys().values())
    mask_all = complete.reshape(-1).float()

    def objective(idx: torch.Tensor) -> torch.Tensor:
        batch = demos[idx]
        q = _q_values(loss, batch)
        m = mask_all[idx]
        q_a = q.gather(-1, batch.get("action").reshape(-1, 1).long()).squeeze(-1)
        mc = ((q_a - returns[idx]).pow(2) * m).sum() / m.sum().clamp(min=1.0)
        return q_margin_loss(q, batch.get("expert_action"), margin).mean() + mc

    return fit_supervised(
        params, objective, demos.shape[0], steps, batch_size, lr, seed, "pretrain Q (margin + MC)", progress, 10.0
    )


class DQN(Algorithm):
    """DQN / D3QN (``algo.name`` ``dqn`` or ``d3qn``; ``algo.double``, ``algo.dueling``) on discrete headings.

    The evaluated actor is the greedy Q-value actor (``observation [*B, D] -> action [*B]`` int64,
    ``action_value [*B, n]``); the collector runs it behind an epsilon-greedy module annealed by
    :meth:`on_batch`. Expert pre-training (off by default) is DQfD's large-margin + MC regression.
    """

    def __init__(self, algo: DictConfig, model: DictConfig, obs_dim: int, action_spec: Any, num_headings: int) -> None:
        super().__init__(algo, model, obs_dim, action_spec, num_headings)
        if self.action_mode != "discrete":
            raise ValueError(f"algo.name={algo.name} needs env.action=discrete, got {self.action_mode!r}")
        self.actor = build_policy(self.meta())
        self.loss, self.target_updater = make_dqn_loss(
            self.actor,
            algo.gamma,
            double=algo.double,
            tau=algo.target_update,
            hard_update_interval=algo.hard_update_interval,
            loss_function=algo.loss_function,
        )
        self.behaviour, self.egreedy = make_dqn_exploration(
            self.actor, action_spec, algo.eps_init, algo.eps_end, algo.eps_annealing_frames
        )

    def make_updater(self, with_demos: bool) -> Updater:
        """DQNLoss' one term (demo rows, if any, are plain TD rows: no BC term)."""
        a = self.cfg
        optimizer = make_dqn_optimizer(self.loss, a.lr, fused=a.fused)
        return Updater(
            self.loss,
            optimizer,
            self.target_updater,
            loss_keys=["loss"],
            max_grad_norm=a.grad_clip,
            td_error_fn=dqn_priority,
            compile=a.compile,
        )

    def priority(self, td_error: torch.Tensor) -> torch.Tensor:
        """DQNLoss writes ``(Q - y)**2`` ``[B, 1]``; priorities are ``|Q - y|`` ``[B]`` as for SAC."""
        return dqn_priority(td_error)

    def on_batch(self, frames: int) -> dict[str, float]:
        """Anneal epsilon by ``frames`` collected robot-steps."""
        self.egreedy.step(frames)
        return {"train/eps": float(self.egreedy.eps)}

    def pretrain(
        self, demos: TensorDictBase, seed: int, relabel: Relabel | None = None, rounds: int = 0, round_steps: int = 0
    ) -> tuple[TensorDictBase, list[dict[str, float]]]:
        """Large-margin + MC pre-training of the Q-network (no DAgger); the target starts as a copy."""
        a = self.cfg
        g = mc_returns(demos, a.gamma).reshape(-1)
        keep = demos["episode_complete"].reshape(-1)
        ql = pretrain_qnet(self.loss, demos.reshape(-1), g, keep, a.pretrain_steps, a.batch_size, a.lr, a.margin, seed)
        copy_targets(self.target_updater)  # the target network starts as a copy of the pre-trained one
        return demos, [{"pretrain/q_loss": ql[-1]}]

    def extra_state(self) -> dict[str, Any]:
        state: dict[str, Any] = {"exploration": self.egreedy.state_dict()}  # current epsilon
        if isinstance(self.target_updater, HardUpdate):  # updates since the last copy (in no state dict)
            state["target_update_counter"] = int(self.target_updater.counter)
        return state

    def load_extra_state(self, state: dict[str, Any]) -> None:
        if "exploration" in state:
            self.egreedy.load_state_dict(state["exploration"])
        if "target_update_counter" in state and isinstance(self.target_updater, HardUpdate):
            self.target_updater.counter = int(state["target_update_counter"])
