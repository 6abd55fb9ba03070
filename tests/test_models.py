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
