"""SAC / discrete SAC losses, optimizer groups, gradient isolation and the shared Updater."""

from __future__ import annotations

import math

import pytest
import torch
from fixtures.batches import random_transitions
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical

from rsac_rl.algorithms import Updater, make_optimizer, make_sac_loss
from rsac_rl.models import make_discrete_actor, make_discrete_critic, make_sac_actor, make_sac_critic

OBS, B, N_ACT = 6, 32, 4
CONT = Bounded(-1.0, 1.0, shape=(2,))
DISC = Categorical(N_ACT)


def _sample(discrete: bool, batch: int = B) -> TensorDict:
    return random_transitions(batch, OBS, torch.Generator().manual_seed(1), discrete, N_ACT, term_prob=0.2)


def _build(discrete: bool, residual: bool = True, **kw):
    torch.manual_seed(0)
    if discrete:
        actor, critic = (
            make_discrete_actor(OBS, DISC, 16, 3, residual),
            make_discrete_critic(OBS, DISC, 16, 3),
        )
        return make_sac_loss(actor, critic, DISC, gamma=0.9, **kw)
    actor, critic = make_sac_actor(OBS, CONT, 16, 3, residual), make_sac_critic(OBS, CONT, 16, 3, residual)
    return make_sac_loss(actor, critic, CONT, gamma=0.9, **kw)


def _grads(params) -> list[torch.Tensor | None]:
    return [p.grad for p in params.flatten_keys().values()]


def _all_none_or_zero(grads: list[torch.Tensor | None]) -> bool:
    return all(g is None or not g.abs().gt(0).any() for g in grads)


def _any_nonzero(grads: list[torch.Tensor | None]) -> bool:
    return any(g is not None and g.abs().gt(0).any() for g in grads)


@pytest.mark.parametrize("discrete", [False, True], ids=["sac", "discrete_sac"])
def test_gradient_isolation(discrete: bool) -> None:
    loss, _ = _build(discrete)
    targets = list(loss.target_qvalue_network_params.flatten_keys().values())
    assert targets and all(not t.requires_grad for t in targets)

    loss(_sample(discrete))["loss_actor"].backward()
    assert _any_nonzero(_grads(loss.actor_network_params))
    assert _all_none_or_zero(_grads(loss.qvalue_network_params))
    assert loss.log_alpha.grad is None
    loss.zero_grad(set_to_none=True)

    loss(_sample(discrete))["loss_qvalue"].backward()
    assert _any_nonzero(_grads(loss.qvalue_network_params))
    assert _all_none_or_zero(_grads(loss.actor_network_params))
    assert loss.log_alpha.grad is None
    loss.zero_grad(set_to_none=True)

    loss(_sample(discrete))["loss_alpha"].backward()
    assert loss.log_alpha.grad is not None and loss.log_alpha.grad.abs() > 0
    assert _all_none_or_zero(_grads(loss.actor_network_params) + _grads(loss.qvalue_network_params))
    assert all(t.grad is None for t in targets)


def test_loss_configuration() -> None:
    loss, updater = _build(False)
    assert loss.num_qvalue_nets == 2 and loss.loss_function == "l2" and loss.delay_qvalue
    assert loss.target_entropy.item() == -2.0
    assert loss.value_estimator.gamma.item() == pytest.approx(0.9)
    assert float(updater.eps) == pytest.approx(0.995)
    # twin critics are stacked (vmapped): leading dim 2 on every critic parameter
    assert all(p.shape[0] == 2 for p in loss.qvalue_network_params.flatten_keys().values())

    dloss, _ = _build(True, tau=0.01)
    assert dloss.action_space == "categorical"
    assert dloss.target_entropy.item() == pytest.approx(0.6 * math.log(N_ACT))


@pytest.mark.parametrize("discrete", [False, True], ids=["sac", "discrete_sac"])
def test_optimizer_groups_cover_trainable_params(discrete: bool) -> None:
    loss, _ = _build(discrete)
    opt = make_optimizer(loss, 1e-3, critic_lr=2e-3, alpha_lr=3e-3)
    assert [g["lr"] for g in opt.param_groups] == [1e-3, 2e-3, 3e-3]
    in_opt = {id(p) for g in opt.param_groups for p in g["params"]}
    trainable = {id(p) for p in loss.parameters() if p.requires_grad}
    assert in_opt == trainable

    fixed, _ = _build(discrete, fixed_alpha=True)
    assert len(make_optimizer(fixed, 1e-3).param_groups) == 2
    assert all(g["fused"] for g in make_optimizer(loss, 1e-3, fused=True).param_groups)


@pytest.mark.parametrize("discrete", [False, True], ids=["sac", "discrete_sac"])
def test_updater_step(discrete: bool) -> None:
    loss, target_updater = _build(discrete)
    up = Updater(loss, make_optimizer(loss, 1e-2), target_updater)
    online = loss.qvalue_network_params.flatten_keys().clone().detach()
    target = loss.target_qvalue_network_params.flatten_keys().clone()
    actor = loss.actor_network_params.flatten_keys().clone().detach()
    sample = _sample(discrete)
    metrics = up.update(sample)

    assert up.loss_keys == ("loss_actor", "loss_qvalue", "loss_alpha")
    assert {"loss_actor", "loss_qvalue", "loss_alpha", "alpha", "entropy", "loss", "td_error"} <= set(metrics.keys())
    assert all(not v.requires_grad and v.shape == () for v in metrics.values())
    assert sample["td_error"].shape == (B,)
    assert metrics["td_error"].item() == pytest.approx(sample["td_error"].abs().mean().item())
    total = metrics["loss_actor"] + metrics["loss_qvalue"] + metrics["loss_alpha"]
    assert metrics["loss"].item() == pytest.approx(total.item(), rel=1e-5)

    new_online = loss.qvalue_network_params.flatten_keys()
    new_target = loss.target_qvalue_network_params.flatten_keys()
    for key in online.keys():
        assert not torch.equal(new_online[key], online[key])  # optimizer stepped
        expected = target[key] + 0.005 * (new_online[key].detach() - target[key])  # SoftUpdate after step
        assert torch.allclose(new_target[key], expected, atol=1e-6)
    assert any(not torch.equal(v, actor[k]) for k, v in loss.actor_network_params.flatten_keys().items())
    assert all(p.grad is None for p in loss.parameters())  # zero_grad(set_to_none=True)


def test_updater_grad_clipping_and_priority_weights() -> None:
    loss, target_updater = _build(False)
    up = Updater(loss, make_optimizer(loss, 1e-3), target_updater, max_grad_norm=1e-3)
    sample = _sample(False)
    sample["priority_weight"] = torch.rand(B)  # what a prioritized buffer adds; the loss weights by it
    metrics = up(sample)
    assert metrics["grad_norm"].item() > 1e-3  # pre-clip norm is reported
    assert torch.isfinite(metrics["loss"])

    no_clip = Updater(loss, make_optimizer(loss, 1e-3), target_updater)
    assert "grad_norm" not in no_clip(_sample(False)).keys()


def test_updater_learns_a_constant_target() -> None:
    """Smoke check of the whole step: Q regresses toward r / (1 - gamma) on terminal-free data."""
    loss, target_updater = _build(False)
    up = Updater(loss, make_optimizer(loss, 3e-3), target_updater)
    sample = _sample(False, batch=64)
    sample["next", "reward"] = torch.ones(64, 1)
    sample["next", "terminated"] = sample["next", "done"] = torch.ones(64, 1, dtype=torch.bool)
    first = up(sample.clone())["loss_qvalue"].item()
    for _ in range(150):
        last = up(sample.clone())["loss_qvalue"].item()
    assert last < 0.05 * first


@pytest.mark.slow
def test_updater_torch_compile_matches_eager() -> None:
    """One torch.compile of the update (CPU inductor); compare against eager on identical copies."""
    import copy

    loss_e, tu_e = _build(True)
    loss_c = copy.deepcopy(loss_e)
    from torchrl.objectives import SoftUpdate

    tu_c = SoftUpdate(loss_c, tau=0.005)
    eager = Updater(loss_e, make_optimizer(loss_e, 1e-3), tu_e)
    compiled = Updater(loss_c, make_optimizer(loss_c, 1e-3), tu_c, compile=True, compile_warmup=1)
    for _ in range(3):
        s_e, s_c = _sample(True), _sample(True)
        m_e, m_c = eager(s_e), compiled(s_c)
        assert torch.allclose(s_e["td_error"], s_c["td_error"], atol=1e-4)
        assert torch.allclose(m_e["loss"], m_c["loss"], atol=1e-4)
    for k, v in loss_e.qvalue_network_params.flatten_keys().items():
        assert torch.allclose(v, loss_c.qvalue_network_params.flatten_keys()[k], atol=1e-4)


def _training_sample(seed: int) -> TensorDict:
    """A continuous sample as an R-SAC RL batch carries it: IS weights, n-step counts, expert rows / labels."""
    s = _sample(False)
    g = torch.Generator().manual_seed(seed)
    s["observation"] = torch.randn(B, OBS, generator=g)
    s["priority_weight"] = torch.rand(B, generator=g) + 0.5
    s["steps_to_next_obs"] = torch.randint(1, 6, (B, 1), generator=g)
    s["is_expert"] = s["bc_label"] = torch.rand(B, 1, generator=g) < 0.5
    s["expert_action"] = torch.rand(B, 2, generator=g) * 2 - 1
    return s


@pytest.mark.parametrize(
    ("vmap", "keys"),
    [(True, ("loss_actor", "loss_qvalue", "loss_alpha", "loss_bc")), (False, None)],
    ids=["vmap-bc_trained", "loop-default_keys"],  # default keys: loss_bc is logged, not trained
)
def test_parallel_update_gives_the_sequential_numbers_bit_for_bit(vmap: bool, keys) -> None:
    """``algo.parallel_update``: the critics' half in a second thread changes no number (BC term, PER weights,
    n-step discounts and gradient clipping included), over enough steps for any race or extra draw to show."""
    runs = []
    for parallel in (False, True):
        loss, target_updater = _build(False, deactivate_vmap=not vmap)
        loss.bc_weight = 0.4
        up = Updater(
            loss, make_optimizer(loss, 1e-2), target_updater, loss_keys=keys, max_grad_norm=1.0, parallel=parallel
        )
        metrics, errors = [], []
        torch.manual_seed(100)  # once: a draw more or less in a step would shift every later one
        for i in range(25):
            sample = _training_sample(i)
            metrics.append(up(sample))
            errors.append(sample["td_error"])
        runs.append((loss, metrics, errors))
        up.close()
    (loss_s, m_s, e_s), (loss_p, m_p, e_p) = runs
    assert m_s[-1]["loss_bc"] > 0 and set(m_s[-1].keys()) == set(m_p[-1].keys())
    for a, b in zip(m_s, m_p, strict=True):
        assert all(torch.equal(a[k], b[k]) for k in a.keys()), (a, b)
    assert all(torch.equal(a, b) for a, b in zip(e_s, e_p, strict=True))
    for (k, a), (_, b) in zip(loss_s.state_dict().items(), loss_p.state_dict().items(), strict=True):
        assert torch.equal(a, b), k  # online and target nets, temperature
    assert set(loss_p.state_dict()) == set(loss_s.state_dict())  # the actor side's critic copy is not saved


def test_parallel_update_is_for_continuous_sac_only() -> None:
    loss, target_updater = _build(True)
    with pytest.raises(ValueError, match="continuous"):
        Updater(loss, make_optimizer(loss, 1e-3), target_updater, parallel=True)
    loss, target_updater = _build(False)
    with pytest.raises(ValueError, match="compile"):
        Updater(loss, make_optimizer(loss, 1e-3), target_updater, parallel=True, compile=True)


def test_a_failing_parallel_half_leaves_no_gradients() -> None:
    """An error in either half comes out after both ended, with the gradients cleared (no half step later)."""
    loss, target_updater = _build(False)
    up = Updater(loss, make_optimizer(loss, 1e-3), target_updater, parallel=True)
    up(_training_sample(0))  # the first call is the ordinary one
    bad = _training_sample(1).exclude("steps_to_next_obs")
    bad["next", "reward"] = torch.zeros(B, 3)  # the critics' target fails (shape), after the actor's backward
    with pytest.raises(RuntimeError):
        up(bad)
    assert all(p.grad is None for p in loss.parameters())
    up(_training_sample(2))  # and the next update runs
    up.close()
    up.close()  # idempotent; later updates in one thread
    assert torch.isfinite(up(_training_sample(3))["loss"])
