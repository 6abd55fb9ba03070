"""The TorchRL / tensordict internals ``rsac_rl`` relies on (``rsac_rl/torchrl_compat.py``), checked against the
installed releases: each test fails with the versions and what changed, so a new torch / torchrl / tensordict
release that breaks one says where to look. Fast (tiny networks and envs, no training)."""

from __future__ import annotations

import copy
import inspect
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
import torch
from fixtures.batches import random_transitions
from tensordict import TensorDict, TensorDictBase
from torchrl.collectors import Collector
from torchrl.data import Bounded, Categorical, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import EnvBase
from torchrl.envs.transforms import MultiStepTransform
from torchrl.objectives import SoftUpdate
from torchrl.objectives.value import TD0Estimator

from rsac_rl import torchrl_compat as compat
from rsac_rl.algorithms import make_sac_loss
from rsac_rl.algorithms.updater import copy_targets
from rsac_rl.envs import FieldEnv
from rsac_rl.models import make_discrete_actor, make_discrete_critic, make_sac_actor, make_sac_critic

OBS, B = 6, 8


@contextmanager
def relied_on(what: str) -> Iterator[None]:
    """Turn a failure inside into one line: the installed versions, what ``rsac_rl`` relies on, where."""
    try:
        yield
    except (AssertionError, AttributeError, TypeError, KeyError, ValueError) as e:
        pytest.fail(
            f"{compat.versions()}: {what} changed ({type(e).__name__}: {e}); rsac_rl relies on it in "
            "rsac_rl/torchrl_compat.py (checked with torchrl 0.14.1, tensordict 0.14.3)",
            pytrace=False,
        )


def _sample(discrete: bool = False, weights: bool = False) -> TensorDict:
    g = torch.Generator().manual_seed(1)
    td = random_transitions(B, OBS, g, discrete, num_actions=4, term_prob=0.3)
    if weights:
        td["priority_weight"] = torch.rand(B, generator=g) + 0.5
    return td


def _sac(discrete: bool = False, **kw):
    """Our SAC loss (a TorchRL ``SACLoss`` / ``DiscreteSACLoss`` subclass) on tiny networks."""
    torch.manual_seed(0)
    if discrete:
        spec = Categorical(4)
        actor, critic = make_discrete_actor(OBS, spec, 8, 2, True), make_discrete_critic(OBS, spec, 8, 2)
    else:
        spec = Bounded(-1.0, 1.0, shape=(2,))
        actor, critic = make_sac_actor(OBS, spec, 8, 2, True), make_sac_critic(OBS, spec, 8, 2, True)
    return make_sac_loss(actor, critic, spec, 0.9, **kw)[0]


def test_sac_loss_internals():
    loss = _sac()
    with relied_on("SACLoss._version (2 without a value network)"):
        assert compat.sac_version(loss) == 2
    with relied_on("SACLoss._alpha (exp(log_alpha), detached)"):
        alpha = compat.loss_alpha(loss)
        assert torch.equal(alpha, loss.log_alpha.exp()) and not alpha.requires_grad
    log_prob = torch.randn(B)
    with relied_on("SACLoss._alpha_loss(log_prob) (-log_alpha * (log_prob + target_entropy))"):
        expected = -loss.log_alpha * (log_prob + loss.target_entropy)
        assert torch.allclose(compat.alpha_loss(loss, log_prob), expected)
    x = torch.rand(B)
    with relied_on("LossModule._maybe_get_priority_weight / _reduce_loss (weighted mean sum(w l) / sum(w))"):
        assert compat.priority_weight(loss, _sample()) is None
        td = _sample(weights=True)
        w = compat.priority_weight(loss, td)
        assert torch.equal(w, td["priority_weight"])
        assert torch.allclose(compat.reduce_loss(loss, x, td, w), (w * x).sum() / w.sum())
        assert torch.allclose(compat.reduce_loss(loss, x, td, None), x.mean())


def test_sac_alpha_is_clamped_in_place_to_its_bounds():
    loss = _sac(min_alpha=0.5, max_alpha=2.0)
    loss.log_alpha.data.fill_(5.0)
    with relied_on("SACLoss._alpha clamping log_alpha in place to [min_alpha, max_alpha]"):
        assert torch.allclose(compat.loss_alpha(loss), torch.tensor(2.0))
        assert torch.allclose(loss.log_alpha.detach(), torch.tensor(2.0).log())


def test_rsample_and_the_pieces_the_plain_tensor_forward_reads():
    loss = _sac()
    net, prob = loss.actor_network.module
    with relied_on("ProbabilisticTensorDictModule.dist_keys / distribution_class / distribution_kwargs"):
        params = net.module(_sample()["observation"])
        kwargs = {(k[-1] if isinstance(k, tuple) else k): p for k, p in zip(prob.dist_keys, params, strict=True)}
        dist = prob.distribution_class(**kwargs, **prob.distribution_kwargs)
    with relied_on("torchrl.objectives.sac.compute_rsample_log_prob (a reparametrised draw and its log-prob)"):
        action, log_prob = compat.rsample_log_prob(dist)
        assert action.requires_grad and action.shape == (B, 2) and log_prob.shape == (B,)
        assert torch.allclose(log_prob, dist.log_prob(action), atol=1e-5)
    est = loss.value_estimator
    with relied_on("TD0Estimator (type, gamma, average_rewards, tensor_keys.steps_to_next_obs)"):
        assert type(est) is TD0Estimator and not est.average_rewards
        assert torch.allclose(est.gamma, torch.tensor(0.9)) and est.tensor_keys.steps_to_next_obs == "steps_to_next_obs"


def test_discrete_sac_forward_calls_the_methods_we_override():
    loss = _sac(discrete=True)
    calls = []
    for name in ("qvalue_loss", "actor_loss"):
        original = getattr(loss, name)

        def spy(td, _original=original, _name=name):
            calls.append(_name)
            return _original(td)

        setattr(loss, name, spy)
    with relied_on("DiscreteSACLoss.forward calling self.qvalue_loss and self.actor_loss (BCDiscreteSACLoss)"):
        out = loss(_sample(discrete=True))
        assert sorted(calls) == ["actor_loss", "qvalue_loss"] and "loss_alpha" in out.keys()
        assert torch.equal(compat.loss_alpha(loss), out["alpha"])


def test_soft_update_internals_give_torchrls_step():
    loss = _sac()
    updaters = [SoftUpdate(loss, tau=0.25), SoftUpdate(copy.deepcopy(loss), tau=0.25)]
    for u in updaters:
        copy_targets(u)  # init_() (the loss' targets were initialised by make_sac_loss's own updater)
        with torch.no_grad():
            for p in u.loss_module.qvalue_network_params.flatten_keys().values():
                p.add_(1.0)
    updaters[0].step()
    with relied_on("SoftUpdate._target_names / _sources / _targets (the parameters its step lerps)"):
        sources, targets = compat.soft_update_pairs(updaters[1])
        assert len(sources) == len(targets) == len(list(loss.target_qvalue_network_params.flatten_keys().values()))
        compat.foreach_lerp_(targets, sources, 1 - updaters[1].eps)
        done, ours = (list(u.loss_module.target_qvalue_network_params.flatten_keys().values()) for u in updaters)
        assert all(torch.equal(a, b) for a, b in zip(done, ours, strict=True))


def test_collector_carrier_and_trajectory_counter():
    env = FieldEnv(num_envs=2, max_steps=5, seed=0)
    collector = Collector(env, None, frames_per_batch=8, total_frames=32, track_traj_ids=True)
    batches = iter(collector)
    next(batches)
    with relied_on("Collector._carrier (the TensorDict the next batch starts from)"):
        carrier = compat.collector_carrier(collector)
        assert isinstance(carrier, TensorDictBase) and carrier.batch_size == env.batch_size
        start = carrier["observation"].clone()
        assert torch.equal(next(batches)["observation"][:, 0], start)
    with relied_on("Collector._traj_pool.state_dict / load_state_dict (with track_traj_ids)"):
        state = compat.traj_pool_state(collector)
        assert state is not None
        other = Collector(FieldEnv(num_envs=2, max_steps=5, seed=0), None, frames_per_batch=8, total_frames=8)
        compat.load_traj_pool_state(other, state)  # a fresh collector continues the counter
        assert compat.traj_pool_state(other) == state
        compat.load_traj_pool_state(collector, state)
        assert compat.traj_pool_state(collector) == state
    collector.shutdown()
    other.shutdown()


def _steps(start: int, n: int = 2, t: int = 5) -> TensorDict:
    obs = torch.arange(start, start + n * (t + 1), dtype=torch.float32).reshape(n, t + 1, 1)
    false = torch.zeros(n, t, 1, dtype=torch.bool)
    nxt = {"observation": obs[:, 1:], "reward": torch.ones(n, t, 1), "done": false, "terminated": false,
           "truncated": false}  # fmt: skip
    return TensorDict({"observation": obs[:, :-1], "next": nxt}, batch_size=[n, t])


def test_multistep_transform_holds_back_its_last_steps():
    def replay() -> TensorDictReplayBuffer:
        t = MultiStepTransform(n_steps=2, gamma=0.9, done_keys=["done", "truncated"])
        return TensorDictReplayBuffer(storage=LazyTensorStorage(100, ndim=2), transform=t, batch_size=4)

    with relied_on("ReplayBuffer._transform holding the MultiStepTransform, and MultiStepTransform._buffer"):
        rb, resumed = replay(), replay()
        nstep = compat.multistep_transform(rb)
        assert isinstance(nstep, MultiStepTransform) and compat.multistep_buffer(nstep) is None
        rb.extend(_steps(0))
        held = compat.multistep_buffer(nstep)
        assert held.batch_size == (2, 2) and len(rb) == 2 * 3  # the first extend stores T - n steps
        assert torch.equal(held["observation"], _steps(0)["observation"][:, -2:])
        compat.set_multistep_buffer(compat.multistep_transform(resumed), held.clone())
        rb.extend(_steps(100))
        resumed.extend(_steps(100))  # continues as the uninterrupted buffer does
        assert len(rb) == len(resumed) + 6
        a, b = rb.storage[3:], resumed.storage[:]  # [time, env] storage: rb's rows after its first 3 steps
        for key in b.exclude("index").keys(True, True):  # "index": where each row was written
            assert torch.equal(a[key], b[key]), key


def test_tensordict_fast_paths():
    x, y = torch.rand(2, 3), torch.rand(2, 1)
    td = TensorDict({"a": x}, batch_size=[2])
    with relied_on("TensorDictBase._get_str / _set_str(validated=, inplace=, non_blocking=)"):
        assert compat.td_get_str(td, "a") is x and compat.td_get_str(td, "missing") is None
        compat.td_set_str_unchecked(td, "b", y)
        compat.td_set_str_unchecked(td, "a", y.expand(2, 3))
        assert td.get("b") is y and not torch.equal(x, td.get("a"))  # replaced, not written into x
    with relied_on("TensorDict._new_unsafe(source, batch_size=, device=)"):
        new = compat.new_tensordict_unchecked({"a": x}, torch.Size([2]), None)
        assert isinstance(new, TensorDict) and new.batch_size == (2,) and new.get("a") is x


def test_env_base_internals_of_the_plain_step():
    env = FieldEnv(num_envs=2, seed=0)
    with relied_on("EnvBase._simple_done / _post_step_mdp_hooks / the __dict__ flags of its special paths"):
        assert compat.env_simple_done(env) and not compat.env_has_post_step_hooks(env)
        assert not compat.env_takes_special_step_path(env)
        source = inspect.getsource(EnvBase.step_and_maybe_reset) + inspect.getsource(EnvBase._step_and_maybe_reset)
        for name in ("_post_step_mdp_hooks", "_torchrl_native_autoreset", "_compiled_step_and_maybe_reset"):
            assert name in source, f"EnvBase.step_and_maybe_reset no longer reads {name}"
    td = env.reset()
    td["action"] = torch.zeros(2, 2)
    td = env.step(td)
    with relied_on("EnvBase._step_mdp (the next root: 'next''s entries moved up)"):
        root = compat.env_step_mdp(env, td)
        assert torch.equal(root["observation"], td["next", "observation"]) and "next" not in root.keys()
