"""Residual-like MLP (paper Fig. 3), dueling Q-net and the spec-driven builders."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torch import nn
from torchrl.data import Bounded, Categorical, Composite, OneHot, Unbounded
from torchrl.envs.utils import ExplorationType, set_exploration_type

from rsac_rl.models import (
    DuelingHead,
    DuelingQNet,
    ResidualMLP,
    make_discrete_actor,
    make_discrete_critic,
    make_qnet,
    make_sac_actor,
    make_sac_critic,
)

OBS = 7


def _last_preact(net: ResidualMLP, x: torch.Tensor, zero_earlier: bool) -> torch.Tensor:
    """Pre-activation of the last hidden layer; optionally zero the earlier hidden layers' outputs."""
    seen: dict[str, torch.Tensor] = {}
    handles = [net.layers[-1].register_forward_hook(lambda m, i, o: seen.__setitem__("z", o.detach()))]
    if zero_earlier:
        for layer in net.layers[:-1]:
            handles.append(layer.register_forward_hook(lambda m, i, o: torch.zeros_like(o)))
    try:
        net(x)
    finally:
        for h in handles:
            h.remove()
    return seen["z"]


@pytest.mark.parametrize("depth", [2, 3, 4])
def test_residual_weight_shapes(depth: int) -> None:
    net = ResidualMLP(OBS, 3, hidden=16, depth=depth, residual=True)
    assert len(net.layers) == depth
    assert net.layers[0].weight.shape == (16, OBS)
    for layer in net.layers[1:]:
        assert layer.weight.shape == (16, 16 + OBS)  # raw input fed to every hidden layer k >= 2
    assert net.out.weight.shape == (3, 16)

    plain = ResidualMLP(OBS, 3, hidden=16, depth=depth, residual=False)
    assert [tuple(layer.weight.shape) for layer in plain.layers] == [(16, OBS)] + [(16, 16)] * (depth - 1)
    assert sum(p.numel() for p in plain.parameters()) < sum(p.numel() for p in net.parameters())


def test_residual_skip_is_functional() -> None:
    torch.manual_seed(0)
    x = torch.randn(5, OBS)
    x2 = x + torch.randn_like(x)
    net = ResidualMLP(OBS, 3, hidden=16, depth=3, residual=True)
    # earlier hidden activations held at zero: the last hidden layer still sees x through the skip
    z1, z2 = _last_preact(net, x, zero_earlier=True), _last_preact(net, x2, zero_earlier=True)
    assert not torch.allclose(z1, z2)
    bias = net.layers[-1].bias.detach()
    expected = x @ net.layers[-1].weight.detach()[:, 16:].T + bias  # W_L [0, x] + b
    assert torch.allclose(z1, expected, atol=1e-6)

    plain = ResidualMLP(OBS, 3, hidden=16, depth=3, residual=False)
    p1, p2 = _last_preact(plain, x, zero_earlier=True), _last_preact(plain, x2, zero_earlier=True)
    assert torch.allclose(p1, p2)  # no path from x once the earlier layers are cut
    assert torch.allclose(p1, plain.layers[-1].bias.detach().expand_as(p1))


def test_residual_forward_matches_hand_and_concatenates_inputs() -> None:
    torch.manual_seed(0)
    net = ResidualMLP(OBS + 2, 1, hidden=8, depth=3, activation=nn.Tanh)
    obs, act = torch.randn(4, OBS), torch.randn(4, 2)
    x = torch.cat([obs, act], -1)
    h = torch.tanh(net.layers[0](x))
    for layer in net.layers[1:]:
        h = torch.tanh(layer(torch.cat([h, x], -1)))
    assert torch.allclose(net(obs, act), net.out(h))
    assert torch.allclose(net(obs, act), net(x))
    assert net(torch.randn(2, 3, OBS + 2)).shape == (2, 3, 1)
    assert ResidualMLP(OBS, None, hidden=8, depth=2)(torch.randn(4, OBS)).shape == (4, 8)


def test_residual_vmap_over_stacked_params() -> None:
    from tensordict import from_modules

    nets = [ResidualMLP(OBS, 2, hidden=8, depth=3) for _ in range(2)]
    params = from_modules(*nets, as_module=True)
    x = torch.randn(5, OBS)

    def call(p: TensorDict, x: torch.Tensor) -> torch.Tensor:
        with p.to_module(nets[0]):
            return nets[0](x)

    y = torch.vmap(call, (0, None))(params, x)
    assert y.shape == (2, 5, 2)
    assert torch.allclose(y[1], nets[1](x), atol=1e-6)


def test_dueling_head_by_hand() -> None:
    head = DuelingHead(2, 3)
    with torch.no_grad():
        head.value.weight.copy_(torch.tensor([[1.0, 0.0]]))
        head.value.bias.fill_(0.5)
        head.advantage.weight.copy_(torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]))
        head.advantage.bias.zero_()
    h = torch.tensor([[1.0, 2.0]])
    v = 1.0 + 0.5
    adv = torch.tensor([1.0, 2.0, 3.0])
    assert torch.allclose(head(h), (v + adv - adv.mean()).unsqueeze(0))

    net = DuelingQNet(OBS, 4, hidden=8, depth=2)
    x = torch.randn(6, OBS)
    feat = net.trunk(x)
    a = net.head.advantage(feat)
    assert torch.allclose(net(x), net.head.value(feat) + a - a.mean(-1, keepdim=True))
    assert torch.allclose(net(x).mean(-1, keepdim=True), net.head.value(feat), atol=1e-6)


def _td(batch: int, obs: int = OBS) -> TensorDict:
    return TensorDict({"observation": torch.randn(batch, obs)}, batch_size=[batch])


@pytest.mark.parametrize("batched", [False, True])
def test_sac_actor_and_critic_from_specs(batched: bool) -> None:
    spec = Bounded(-2.0, 2.0, shape=(3, 2) if batched else (2,))
    obs_spec = Composite(observation=Unbounded(shape=(3, OBS)), shape=(3,))
    actor = make_sac_actor(obs_spec, spec, hidden=16, depth=3)
    critic = make_sac_critic(OBS, spec, hidden=16, depth=3)
    assert critic.module.layers[1].in_features == 16 + OBS + 2
    td = actor(_td(64))
    assert td["action"].shape == (64, 2) and td["action"].abs().max() <= 2.0
    assert td["loc"].shape == td["scale"].shape == (64, 2)
    assert critic(td)["state_action_value"].shape == (64, 1)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        a1 = actor(td.select("observation"))["action"]
        a2 = actor(td.select("observation"))["action"]
    assert torch.equal(a1, a2)


def test_discrete_builders_from_specs() -> None:
    cat = Categorical(5, shape=(3,))  # batched: 3 robots
    actor, critic = make_discrete_actor(OBS, cat, 16, 2), make_discrete_critic(OBS, cat, 16, 2)
    td = critic(actor(_td(10)))
    assert td["action"].shape == (10,) and td["action"].dtype == torch.int64
    assert td["logits"].shape == td["action_value"].shape == (10, 5)
    onehot = make_discrete_actor(OBS, OneHot(5), 16, 2)(_td(10))["action"]
    assert onehot.shape == (10, 5) and torch.all(onehot.sum(-1) == 1)

    for dueling in (False, True):
        q = make_qnet(OBS, Categorical(5), 16, 2, dueling=dueling)
        td = q(_td(10))
        assert td["action"].shape == (10,)
        assert torch.equal(td["action"], td["action_value"].argmax(-1))
        assert isinstance(q.module[0].module, DuelingQNet if dueling else ResidualMLP)


def test_target_bearing_appends_the_unit_vector_by_hand() -> None:
    """``bearing_at=2``: the input is ``[x, u]`` with ``u`` the unit vector of ``x[..., 2:4]`` (every layer's
    skip carries it too); the twin critics' stacked forward (bmm and loop) agrees with the module's."""
    torch.manual_seed(0)
    net = ResidualMLP(OBS, 3, hidden=8, depth=3, activation=nn.Tanh, bearing_at=2)
    assert net.layers[0].in_features == OBS + 2 and net.layers[1].in_features == 8 + OBS + 2
    x = torch.randn(5, OBS)
    x[0, 2:4] = torch.tensor([3e-3, -4e-3])  # 5 mm over a 1 m field: the unit vector is (0.6, -0.8)
    u = x[:, 2:4] / x[:, 2:4].norm(dim=-1, keepdim=True)
    assert torch.allclose(u[0], torch.tensor([0.6, -0.8]))
    xa = torch.cat([x, u], -1)
    h = torch.tanh(net.layers[0](xa))
    for layer in net.layers[1:]:
        h = torch.tanh(layer(torch.cat([h, xa], -1)))
    assert torch.allclose(net(x), net.out(h), atol=1e-6)
    params = [torch.stack([p, p + 0.1]) for p in net.parameters()]
    assert torch.allclose(net.forward_stacked(params, x)[0], net(x), atol=1e-5)
    assert torch.allclose(net.forward_stacked(params, x, loop=True), net.forward_stacked(params, x), atol=1e-5)
    with pytest.raises(ValueError, match="bearing_at"):
        ResidualMLP(OBS, 1, bearing_at=OBS - 1)


def test_target_bearing_in_builders_and_checkpoints() -> None:
    """The builders pass ``bearing_at`` to every network; ``policy_meta`` keeps it, ``build_policy`` rebuilds it."""
    from rsac_rl.models.policy import build_policy, policy_meta

    spec = Bounded(low=-1.0, high=1.0, shape=(2,))
    actor = make_sac_actor(OBS, spec, hidden=8, depth=2, bearing_at=2)
    critic = make_sac_critic(OBS, spec, hidden=8, depth=2, bearing_at=2)
    assert actor.module[0].module[0].bearing_at == 2 and critic.module.layers[0].in_features == OBS + 2 + 2
    meta = policy_meta(OBS, "continuous", 8, {"residual": True, "hidden": 8, "depth": 2, "bearing_at": 2})
    rebuilt = build_policy(meta)
    rebuilt.load_state_dict(actor.state_dict())
    assert rebuilt.module[0].module[0].bearing_at == 2
    assert (
        build_policy({**meta, "model": {"residual": True, "hidden": 8, "depth": 2}}).module[0].module[0].bearing_at
        is None
    )


def test_the_trainer_resolves_target_bearing_for_the_robot() -> None:
    """``model.target_bearing=true``: the vector to the target starts at 2 (holonomic) or 4 (steering)."""
    from fixtures.configs import compose_config

    from rsac_rl.envs import FieldEnv
    from rsac_rl.training.trainer import model_for

    cfg = compose_config("model.target_bearing=true")
    assert model_for(cfg.model, FieldEnv(num_envs=1)).bearing_at == 2
    steer = FieldEnv(num_envs=1, robot={"kinematics": "unicycle"})
    assert model_for(cfg.model, steer).bearing_at == 4
    assert "bearing_at" not in model_for(compose_config().model, steer)
