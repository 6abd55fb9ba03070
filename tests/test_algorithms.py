"""One learner step per algorithm, in process: priorities written back, target nets moved by tau, counters
advanced, epsilon annealed; and the Trainer's phases on a tiny budget."""

from __future__ import annotations

import pytest
import torch
from fixtures.batches import random_actions, random_transitions
from fixtures.budgets import tiny_overrides
from hydra import compose, initialize_config_dir

from rsac_rl.algorithms import DQN, SAC, make_algorithm
from rsac_rl.config_checks import validate
from rsac_rl.configs import conf_dir, register_configs
from rsac_rl.training.trainer import Trainer

register_configs()


def make_cfg(*overrides: str):
    """The composed, validated config of ``rsac-train <tiny budget> <overrides>`` (no plots, memory logger)."""
    tiny = tiny_overrides(eval__plots="false", logger__backend="''")
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("config", overrides=[*tiny, *overrides])
    validate(cfg)
    return cfg


ALGOS = {
    "rsac": ["algo.utd_ratio=0.05"],
    "sac": ["algo.utd_ratio=0.05", "collector.init_random_frames=0"],
    "discrete_sac": ["env.action=discrete", "algo.utd_ratio=0.05"],
    "dqn": ["algo=dqn", "algo.prioritized=true", "algo.utd_ratio=0.05"],
    "d3qn": ["algo=d3qn", "algo.prioritized=true", "algo.n_step=3", "algo.utd_ratio=0.05"],
}


def _target_and_online(algo) -> tuple[list[torch.Tensor], list[torch.Tensor]]:
    loss = algo.loss
    if isinstance(algo, DQN):
        online, target = loss.value_network_params, loss.target_value_network_params
    else:
        online, target = loss.qvalue_network_params, loss.target_qvalue_network_params
    flat = lambda td: [v.detach().clone() for v in td.flatten_keys().values()]  # noqa: E731
    return flat(target), flat(online)


@pytest.mark.parametrize("name", list(ALGOS))
def test_one_learner_step(tmp_path, name):
    cfg = make_cfg(*ALGOS[name])
    trainer = Trainer(cfg, tmp_path)
    assert isinstance(trainer.algo, DQN if cfg.algo.name in ("dqn", "d3qn") else SAC)
    trainer.expert_data()
    trainer.pretrain()
    trainer._build_learner()
    with torch.no_grad():  # as in the Collector
        data = trainer.env.rollout(32, trainer.algo.behaviour, break_when_any_done=False)  # [N, T]
    assert data.batch_size == torch.Size([cfg.collector.num_envs, 32])
    trainer.replay.extend(data)
    batch = trainer.batches.sample(1)[0]
    if cfg.algo.prioritized:
        assert torch.allclose(batch["priority_weight"], torch.ones_like(batch["priority_weight"]))
    target0, _ = _target_and_online(trainer.algo)
    out = trainer.updater(batch)
    target1, online1 = _target_and_online(trainer.algo)
    tau = cfg.algo.target_update
    for t0, t1, o1 in zip(target0, target1, online1, strict=True):  # SoftUpdate: t1 = t0 + tau (o1 - t0)
        torch.testing.assert_close(t1, t0 + tau * (o1 - t0), rtol=1e-5, atol=1e-6)
    assert any(not torch.equal(a, b) for a, b in zip(target0, target1, strict=True))
    assert torch.isfinite(out["loss"]) and out["td_error"] > 0
    if cfg.algo.prioritized:  # the written-back priorities differ per row: the next IS weights are not all 1
        trainer.batches.update_priorities(0, batch, trainer.algo.priority)
        w = trainer.batches.sample(2)["priority_weight"]
        assert w.min() < 0.999 and w.max() <= 1.0 + 1e-6


def test_parallel_pretraining_gives_the_sequential_networks(tmp_path):
    """algo.pretrain_parallel: the critics' MC regression in a second thread beside BC ends with the same
    weights, bit for bit, as BC then MC (disjoint parameters, one generator each)."""
    weights = {}
    for parallel in (False, True):
        trainer = Trainer(make_cfg(f"algo.pretrain_parallel={str(parallel).lower()}"), tmp_path / str(parallel))
        trainer.expert_data()
        trainer.pretrain()
        weights[parallel] = {k: v.detach().clone() for k, v in trainer.algo.loss.state_dict().items()}
        logged = trainer.logger.history
        assert "pretrain/critic_loss" in logged and "pretrain/bc_loss" in logged
    assert weights[False].keys() == weights[True].keys()
    for key, value in weights[False].items():
        assert torch.equal(value, weights[True][key]), key


def test_a_stopped_pretraining_loop_ends_at_the_next_step():
    """fit_supervised checks its stop event before every step (how the critics' thread ends when the BC
    thread fails or is interrupted): set after 3 steps, the loop makes exactly 3."""
    import threading

    from rsac_rl.algorithms.pretrain import fit_supervised

    w, stop, calls = torch.nn.Parameter(torch.ones(4)), threading.Event(), []

    def objective(idx: torch.Tensor) -> torch.Tensor:
        calls.append(idx)
        if len(calls) == 3:
            stop.set()
        return (w * idx.float()).pow(2).mean()

    losses = fit_supervised([w], objective, 10, 50, 4, 0.1, 0, "t", progress=False, stop=stop)
    assert len(losses) == len(calls) == 3


def test_epsilon_annealed_per_batch():
    cfg = make_cfg("algo=dqn", "algo.eps_init=1.0", "algo.eps_end=0.1", "algo.eps_annealing_frames=1000")
    algo = make_algorithm(cfg.algo, cfg.model, 21, _discrete_spec(8), 8)
    assert algo.on_batch(250)["train/eps"] == pytest.approx(1.0 - 0.9 * 0.25, abs=1e-4)
    assert algo.on_batch(250)["train/eps"] == pytest.approx(1.0 - 0.9 * 0.5, abs=1e-4)
    assert algo.on_batch(10_000)["train/eps"] == pytest.approx(0.1, abs=1e-6)  # then held
    assert algo.extra_state()["exploration"]["eps"] == pytest.approx(0.1, abs=1e-6)


def _discrete_spec(n: int):
    from torchrl.data import Categorical

    return Categorical(n=n, shape=(), dtype=torch.int64)


def test_trainer_counters_advance_and_resume(tmp_path):
    cfg = make_cfg("collector.total_frames=128", "checkpoint_interval=1")
    first = Trainer(cfg, tmp_path)
    first.expert_data()
    first.pretrain()
    first.learn()
    assert (first.state.frames, first.state.iteration) == (128, 2)
    assert first.state.best is not None and first.state.learn_s > 0
    assert (tmp_path / "checkpoints" / "pretrained.pt").is_file()
    saved = torch.load(tmp_path / "checkpoints" / "state.pt", weights_only=False)
    assert (saved["frames"], saved["iteration"]) == (128, 2)
    # a second Trainer in the same run dir with a larger budget resumes from the counters and the weights
    more = make_cfg("collector.total_frames=192", "checkpoint_interval=1")
    second = Trainer(more, tmp_path)
    assert second.resumed is not None
    second.expert_data()
    second.pretrain()
    second._build_learner()
    second._restore(second.resumed)
    assert (second.state.frames, second.state.iteration) == (128, 2)
    actor0 = first.algo.actor.state_dict()
    for k, v in second.algo.actor.state_dict().items():
        torch.testing.assert_close(v, actor0[k])


@pytest.mark.parametrize("discrete", [False, True])
def test_bc_online_labels_collected_states_and_the_bc_term_covers_them(tmp_path, discrete):
    """``algo.bc_online``: every stored online row carries the (noise-free) expert's action for its state and
    ``bc_label``; with no expert rows in the batch (``expert_ratio=0``) the BC term is then the mean BC loss of
    the online rows (positive: the actor is not the expert), and the same rows unlabelled give none."""
    from rsac_rl.planning.expert import ExpertPolicy

    over = ["algo.expert_ratio=0", "algo.utd_ratio=0.05", "algo.bc_online=true", "algo.prioritized=false"]
    cfg = make_cfg(*over, *(["env.action=discrete"] if discrete else []))
    trainer = Trainer(cfg, tmp_path)
    trainer.expert_data()
    trainer.pretrain()
    trainer._build_learner()
    with torch.no_grad():
        data = trainer.env.rollout(16, trainer.algo.behaviour, break_when_any_done=False)  # [N, T]
    trainer._learner_iteration(data.clone())
    stored = trainer.replay[:]  # [N, T - n]: the first steps of each robot (n-step replay holds the rest back)
    assert bool(stored["bc_label"].all())
    assert torch.equal(stored["observation"], data["observation"][:, : stored.shape[1]])
    expert = ExpertPolicy.for_env(trainer.base, clearance=cfg.expert.clearance, noise=0.0)
    kept = data[:, : stored.shape[1]].reshape(-1).select("position", "target", "obstacles").clone()  # their states
    want = expert(kept)["expert_action"].reshape(stored["expert_action"].shape)
    torch.testing.assert_close(stored["expert_action"].to(want.dtype), want)
    batch = trainer.batches.sample(1)[0]
    assert not batch["is_expert"].any() and batch["bc_label"].all()
    loss = trainer.algo.loss
    out = loss(batch.clone())
    with loss.actor_network_params.to_module(loss.actor_network):
        dist = loss.actor_network.get_dist(batch.clone())
    if discrete:
        per = torch.nn.functional.cross_entropy(dist.logits, batch["expert_action"].long(), reduction="none")
    else:
        per = (dist.deterministic_sample - batch["expert_action"]).pow(2).sum(-1)
    assert float(out["loss_bc"]) > 0 and float(per.mean()) > 0  # the actor does not yet act as the expert
    batch.set("bc_label", torch.zeros_like(batch["bc_label"]))  # the same rows, unlabelled: nothing to clone
    assert float(loss(batch)["loss_bc"]) == 0.0


def test_bc_online_rejects_what_cannot_label():
    from rsac_rl.configs import ConfigError

    with pytest.raises(ConfigError, match="algo.bc_online"):
        make_cfg("algo.bc_online=true", "algo.bc_weight=0")
    with pytest.raises(ConfigError, match="stateless expert"):
        make_cfg("algo.bc_online=true", "expert.kind=bug")


# ---------------------------------------------------------------------------------------------------------
# the SAC losses' forward on plain tensors == TorchRL's forward, bit for bit
def _torchrl_reference(discrete: bool):
    """The reference: TorchRL 0.14.1's forward (TensorDicts, ``to_module``, vmapped critics) with the BC term
    taken from its actor pass, as ``BCSACLoss`` / ``BCDiscreteSACLoss`` computed it before the plain tensors."""
    from tensordict import TensorDictBase
    from torchrl.envs.utils import ExplorationType, set_exploration_type
    from torchrl.objectives import DiscreteSACLoss, SACLoss
    from torchrl.objectives.sac import compute_rsample_log_prob

    from rsac_rl.algorithms.sac_bc import BCDiscreteSACLoss, BCSACLoss

    class TorchRLBCSACLoss(BCSACLoss):
        def actor_loss(self, tensordict: TensorDictBase):
            weights = self._maybe_get_priority_weight(tensordict)
            with (
                set_exploration_type(ExplorationType.RANDOM),
                self.actor_network_params.to_module(self.actor_network, preserve_module_state=False),
            ):
                dist = self.actor_network.get_dist(tensordict)
                a_reparm, log_prob = compute_rsample_log_prob(dist)
            td_q = tensordict.select(*self.qvalue_network.in_keys, strict=False)
            td_q.set(self.tensor_keys.action, a_reparm)
            td_q = self._vmap_qnetworkN0(td_q, self._cached_detached_qvalue_params)
            min_q = td_q.get(self.tensor_keys.state_action_value).min(0)[0].squeeze(-1)
            if self._wants_bc(tensordict):
                err = (dist.deterministic_sample - tensordict.get("expert_action")).pow(2).sum(-1)
                self._bc_term(err, min_q, tensordict)
            loss_actor = self._reduce_loss(self._alpha * log_prob - min_q, tensordict=tensordict, weights=weights)
            return loss_actor, {"log_prob": log_prob.detach()}

        def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
            return self._with_bc(SACLoss.forward(self, tensordict))

    class TorchRLBCDiscreteSACLoss(BCDiscreteSACLoss):
        _compute_target = DiscreteSACLoss._compute_target
        qvalue_loss = DiscreteSACLoss.qvalue_loss

        def actor_loss(self, tensordict: TensorDictBase):
            weights = self._maybe_get_priority_weight(tensordict)
            with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
                dist = self.actor_network.get_dist(tensordict.clone(False))
            prob, log_prob = dist.probs, dist.logits
            td_q = tensordict.select(*self.qvalue_network.in_keys, strict=False)
            td_q = self._vmap_qnetworkN0(td_q, self._cached_detached_qvalue_params)
            min_q = td_q.get(self.tensor_keys.action_value).min(0)[0]
            if self._wants_bc(tensordict):
                target = tensordict.get("expert_action").reshape(-1).long()
                ce = torch.nn.functional.cross_entropy(
                    log_prob.reshape(-1, log_prob.shape[-1]), target, reduction="none"
                )
                self._bc_term(ce, (prob * min_q).sum(-1), tensordict)
            loss = (prob * (self._alpha * log_prob - min_q)).sum(-1)
            loss = self._reduce_loss(loss, tensordict=tensordict, weights=weights)
            return loss, {"log_prob": (log_prob * prob).sum(-1).detach()}

    return TorchRLBCDiscreteSACLoss if discrete else TorchRLBCSACLoss


def _sac_batch(i: int, batch: int, obs: int, training: bool, discrete: bool):
    g = torch.Generator().manual_seed(1000 + i)
    td = random_transitions(batch, obs, g, discrete, num_actions=5)
    if training:  # what a training batch carries: IS weights, n-step counts, expert rows and their labels
        td["priority_weight"] = torch.rand(batch, generator=g) + 0.5
        td["steps_to_next_obs"] = torch.randint(1, 6, (batch, 1), generator=g)
        td["is_expert"] = td["bc_label"] = torch.rand(batch, generator=g) < 0.5
        td["expert_action"] = random_actions(batch, discrete, 5, g)
    return td


@pytest.mark.parametrize(
    ("discrete", "residual", "depth", "vmap", "training", "alpha_bounds"),
    [
        (False, True, 3, True, True, False),
        (False, False, 2, True, False, False),
        (False, True, 3, False, True, True),
        (True, True, 3, True, True, False),
        (True, True, 2, False, False, True),
    ],
    ids=["rsac-vmap", "plain_sac-vmap", "rsac-pseudo_vmap-bounded_alpha", "discrete-vmap", "discrete-pseudo_vmap"],
)
def test_lean_sac_forward_gives_torchrl_s_numbers_bit_for_bit(discrete, residual, depth, vmap, training, alpha_bounds):
    """The SAC losses' forward (plain tensors, stacked critics) against TorchRL's forward over 12 updates of the
    Updater (clipping, fused Adam, soft targets): the same outputs, td_error, gradients and weights, bit for bit."""
    from torchrl.data import Bounded, Categorical

    from rsac_rl.algorithms import Updater, make_optimizer
    from rsac_rl.algorithms.sac import make_sac_loss
    from rsac_rl.models import make_discrete_actor, make_discrete_critic, make_sac_actor, make_sac_critic

    spec, obs, hidden = (Categorical(5) if discrete else Bounded(-1.0, 1.0, shape=(2,))), 9, 32
    actor_fn, critic_fn = (make_discrete_actor, make_discrete_critic) if discrete else (make_sac_actor, make_sac_critic)
    runs = {}
    for name in ("lean", "torchrl"):
        torch.manual_seed(0)
        actor, critic = actor_fn(obs, spec, hidden, depth, residual), critic_fn(obs, spec, hidden, depth, residual)
        kw = {"min_alpha": 0.02, "max_alpha": 5.0} if alpha_bounds else {}
        loss, target = make_sac_loss(actor, critic, spec, 0.95, alpha_init=0.5, deactivate_vmap=not vmap, **kw)
        if name == "torchrl":
            loss.__class__ = _torchrl_reference(discrete)  # the same construction, the reference's forward
        loss.bc_weight = 0.4 if training else 0.0
        up = Updater(loss, make_optimizer(loss, 1e-2, fused=True), target, max_grad_norm=1.0)
        torch.manual_seed(7)
        steps = []
        for i in range(12):
            sample = _sac_batch(i, 48, obs, training, discrete)
            metrics = up(sample)
            steps.append((metrics, sample["td_error"], [p.detach().clone() for p in loss.parameters()]))
        runs[name] = (steps, loss.state_dict())
    for (m_a, e_a, w_a), (m_b, e_b, w_b) in zip(runs["lean"][0], runs["torchrl"][0], strict=True):
        assert list(m_a.keys()) == list(m_b.keys())
        assert all(torch.equal(m_a[k], m_b[k]) for k in m_a.keys()), (m_a, m_b)
        assert torch.equal(e_a, e_b) and all(torch.equal(a, b) for a, b in zip(w_a, w_b, strict=True))
    assert ("loss_bc" in runs["lean"][0][-1][0].keys()) == training
    lean, ref = runs["lean"][1], runs["torchrl"][1]
    assert lean.keys() == ref.keys() and all(torch.equal(lean[k], ref[k]) for k in lean)


@pytest.mark.parametrize("vmap", [True, False], ids=["vmap", "pseudo_vmap"])
def test_stacked_critics_give_the_vmapped_critics_numbers(vmap):
    """``ResidualMLP.forward_stacked`` against TorchRL's vmapped critic call (``_vmap_qnetworkN0``), values
    and gradients (to the stacked weights, and to a shared input through every residual skip), bit for bit;
    and the pre-training pieces (BC loss, every critic's Q) against their TensorDict forms."""
    from tensordict import TensorDict
    from torchrl.data import Bounded

    from rsac_rl.algorithms.pretrain import _q_all, bc_loss
    from rsac_rl.algorithms.sac import make_sac_loss
    from rsac_rl.models import make_sac_actor, make_sac_critic

    spec = Bounded(-1.0, 1.0, shape=(2,))
    torch.manual_seed(0)
    loss, _ = make_sac_loss(make_sac_actor(9, spec, 24, 3), make_sac_critic(9, spec, 24, 3), spec, 0.9)
    loss.deactivate_vmap = not vmap
    loss._make_vmap()
    g = torch.Generator().manual_seed(3)
    obs, action = torch.randn(40, 9, generator=g), (torch.rand(40, 2, generator=g) * 2 - 1).requires_grad_(True)
    td = TensorDict({"observation": obs, "action": action, "expert_action": torch.rand(40, 2, generator=g)}, [40])
    params = loss.critic_params()
    for wrt, p_in, p_td in ((params, params, loss.qvalue_network_params), ([action], [p.detach() for p in params],
                            loss.qvalue_network_params.detach())):  # fmt: skip
        ref = loss._vmap_qnetworkN0(td.select("observation", "action"), p_td).get("state_action_value")
        mine = loss.critics(p_in, td)
        assert torch.equal(ref, mine)
        grads = [torch.autograd.grad((q.pow(2) + q).sum(), wrt) for q in (ref, mine)]  # every copy gets a gradient
        assert all(torch.equal(a, b) for a, b in zip(*grads, strict=True))
    with loss.actor_network_params.to_module(loss.actor_network):
        dist = loss.actor_network.get_dist(td)
    assert torch.equal(bc_loss(loss, td, True), (dist.deterministic_sample - td["expert_action"]).pow(2).sum(-1))
    ref = loss._vmap_qnetworkN0(td.select("observation", "action"), loss.qvalue_network_params)
    assert torch.equal(_q_all(loss, td, True), ref.get("state_action_value").squeeze(-1))
