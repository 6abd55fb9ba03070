"""DQN / D3QN baselines: targets by hand, n-step replay into DQNLoss, exploration, configs, checkpoints, CLI.

The dueling aggregation ``Q = V + A - mean(A)`` of the D3QN network is checked by hand in
``tests/test_models.py::test_dueling_head_by_hand`` (and ``make_qnet(dueling=True)`` building a
``DuelingQNet`` in ``test_discrete_builders_from_specs``); it is not repeated here.
"""

from __future__ import annotations

import json

import pytest
import torch
from fixtures.configs import compose_config
from hydra.errors import ConfigCompositionException
from smoke import score_checkpoint
from tensordict import TensorDict
from test_train import run_train  # the sibling test module (tests/ is on sys.path)
from torch import nn
from torchrl.data import Categorical
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import QValueActor
from torchrl.objectives import HardUpdate, SoftUpdate

from rsac_rl.algorithms import (
    dqn_priority,
    make_dqn_exploration,
    make_dqn_loss,
    make_dqn_optimizer,
    pretrain_qnet,
    q_margin_loss,
)
from rsac_rl.config_checks import validate
from rsac_rl.configs import ConfigError
from rsac_rl.data.replay import make_replay_buffer
from rsac_rl.models import make_qnet
from rsac_rl.models.policy import build_policy, policy_meta

GAMMA = 0.9
W_ONLINE = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])  # Q_online(s) = W s, 3 actions, obs dim 2
W_TARGET = torch.tensor([[2.0, 0.0], [0.0, 0.5], [1.0, 1.0]])


def _linear_loss(double: bool, w_online=W_ONLINE, w_target=W_TARGET, **kw):
    """DQNLoss on ``Q(s) = W s`` with hand-set online and target weights."""
    n, d = w_online.shape
    qnet = QValueActor(nn.Linear(d, n, bias=False), in_keys=["observation"], spec=Categorical(n))
    loss, updater = make_dqn_loss(qnet, GAMMA, double=double, **kw)
    with torch.no_grad():
        for p in loss.value_network_params.values(True, True):
            p.copy_(w_online)
        for p in loss.target_value_network_params.values(True, True):
            p.copy_(w_target)
    return qnet, loss, updater


def _batch(obs, action, reward, next_obs, terminated, steps=None) -> TensorDict:
    b = len(action)
    term = torch.tensor(terminated).reshape(b, 1)
    td = TensorDict(
        {
            "observation": torch.tensor(obs, dtype=torch.float32),
            "action": torch.tensor(action),
            ("next", "observation"): torch.tensor(next_obs, dtype=torch.float32),
            ("next", "reward"): torch.tensor(reward, dtype=torch.float32).reshape(b, 1),
            ("next", "done"): term.clone(),
            ("next", "terminated"): term,
        },
        batch_size=[b],
    )
    if steps is not None:
        td["steps_to_next_obs"] = torch.tensor(steps).reshape(b, 1)
    return td


# three transitions: a 1-step one, a terminated one, and an n-step sample with k = 3
BATCH = dict(
    obs=[[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]],
    action=[0, 2, 1],
    reward=[1.0, -1.0, 2.0],
    next_obs=[[0.0, 1.0], [3.0, 1.0], [1.0, 2.0]],
    terminated=[False, True, False],
    steps=[1, 1, 3],
)
# by hand: Q_on(s, a) = 1, 0.5, 1; Q_tg(s') = [0, .5, 1], -, [2, 1, 3]; argmax_a Q_on(s') = 1, -, 1
PRED = torch.tensor([1.0, 0.5, 1.0])
Y_DQN = torch.tensor([1.0 + GAMMA * 1.0, -1.0, 2.0 + GAMMA**3 * 3.0])  # max_a Q_tg(s', a)
Y_DOUBLE = torch.tensor([1.0 + GAMMA * 0.5, -1.0, 2.0 + GAMMA**3 * 1.0])  # Q_tg(s', argmax_a Q_on(s', a))


@pytest.mark.parametrize("double", [False, True], ids=["dqn", "double_dqn"])
def test_dqn_targets_by_hand(double: bool) -> None:
    _, loss, _ = _linear_loss(double)
    td = _batch(**BATCH)
    out = loss(td)
    y = Y_DOUBLE if double else Y_DQN
    assert set(out.keys()) == {"loss"}
    assert td["td_error"].shape == (3, 1)
    assert torch.allclose(td["td_error"].squeeze(-1), (PRED - y).pow(2), atol=1e-5)
    assert torch.allclose(out["loss"], (PRED - y).pow(2).mean(), atol=1e-5)
    assert torch.allclose(dqn_priority(td["td_error"]), (PRED - y).abs(), atol=1e-5)
    # gradient reaches the online weights only
    out["loss"].backward()
    (w,) = loss.value_network_params.values(True, True)
    (wt,) = loss.target_value_network_params.values(True, True)
    assert w.grad is not None and w.grad.abs().sum() > 0 and wt.grad is None
    # the other target differs on these transitions (the test tells the two apart)
    assert not torch.allclose(Y_DQN, Y_DOUBLE)


def test_dqn_priority_weights_and_huber() -> None:
    _, loss, _ = _linear_loss(False, loss_function="smooth_l1")
    td = _batch(**BATCH)
    td["priority_weight"] = torch.tensor([1.0, 0.0, 0.0])  # self-normalised IS weights: row 0 only
    out = loss(td)
    assert torch.allclose(out["loss"], nn.functional.smooth_l1_loss(PRED[:1], Y_DQN[:1]), atol=1e-5)


def test_nstep_replay_into_dqn_target() -> None:
    """MultiStepTransform(n=3) -> DQNLoss: y = R_n + gamma**k (1 - term) max_a Q(s_{t+k}) on one stream."""
    T, n = 10, 3
    t = torch.arange(T, dtype=torch.float32)
    term = (t == 4).reshape(1, T, 1)  # the first episode terminates at t = 4
    data = TensorDict(
        {
            "observation": t.reshape(1, T, 1),
            "action": torch.zeros(1, T, dtype=torch.long),
            ("next", "observation"): (t + 1).reshape(1, T, 1),
            ("next", "reward"): (t + 1).reshape(1, T, 1),
            ("next", "done"): term.clone(),
            ("next", "terminated"): term.clone(),
            ("next", "truncated"): torch.zeros(1, T, 1, dtype=torch.bool),
        },
        batch_size=[1, T],
    )
    rb = make_replay_buffer(100, 8, n_step=n, gamma=GAMMA, num_envs=1)
    rb.extend(data)
    stored = rb.storage[:].reshape(-1)  # the first extend keeps the last n steps back
    assert stored.shape == (T - n,)
    _, loss, _ = _linear_loss(False, torch.tensor([[0.01], [0.02]]), torch.tensor([[0.01], [0.02]]))
    loss(stored)
    for i in range(T - n):
        end = 4 if i <= 4 else T - 1  # last step of the episode (within the data)
        k = min(n, end - i + 1)
        r_n = sum(GAMMA**j * (i + j + 1) for j in range(k))
        boot = 0.0 if i + k - 1 == 4 else GAMMA**k * 0.02 * (i + k)
        pred = 0.01 * i  # action 0
        assert int(stored["steps_to_next_obs"][i]) == k
        assert float(stored["td_error"][i]) == pytest.approx((pred - (r_n + boot)) ** 2, rel=1e-5), i


def test_target_updaters_and_optimizer() -> None:
    qnet, loss, soft = _linear_loss(True)
    assert isinstance(soft, SoftUpdate) and float(soft.eps) == pytest.approx(0.995)
    assert loss.double_dqn and loss.delay_value and loss.action_space == "categorical"
    assert loss.value_estimator.gamma.item() == pytest.approx(GAMMA)
    opt = make_dqn_optimizer(loss, 1e-3)
    online = list(loss.value_network_params.flatten_keys().values())
    assert [p for g in opt.param_groups for p in g["params"]] == online
    # the greedy actor shares the loss' online weights (what is trained is what gets evaluated)
    assert torch.equal(next(qnet.parameters()), online[0])

    _, hl, hard = _linear_loss(False, hard_update_interval=3)
    assert isinstance(hard, HardUpdate)
    (w,) = hl.value_network_params.values(True, True)
    (wt,) = hl.target_value_network_params.values(True, True)
    copies = []
    for _ in range(7):  # a copy after every 3 updates (TorchRL's own counter is off by one)
        with torch.no_grad():
            w.add_(1.0)
        hard.step()
        copies.append(torch.equal(wt, w))
    assert copies == [False, False, True, False, False, True, False]
    with pytest.raises(ValueError):
        make_dqn_loss(qnet, GAMMA, double=False, hard_update_interval=0)


def test_egreedy_exploration_and_greedy_eval() -> None:
    spec = Categorical(8, shape=(64,))  # batched spec: 64 robots
    qnet = make_qnet(5, spec, 16, 2, residual=False)
    explore, egreedy = make_dqn_exploration(qnet, spec, 1.0, 0.1, annealing_num_steps=100)
    td = TensorDict({"observation": torch.randn(64, 5)}, batch_size=[64])
    greedy = qnet(td.clone())["action"]
    with set_exploration_type(ExplorationType.RANDOM):
        noisy = explore(td.clone())["action"]
    assert noisy.shape == (64,) and noisy.dtype == torch.int64 and (noisy != greedy).any()
    assert noisy.min() >= 0 and noisy.max() < 8
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert torch.equal(explore(td.clone())["action"], greedy)
    egreedy.step(50)
    assert float(egreedy.eps) == pytest.approx(0.55, abs=1e-5)
    egreedy.step(500)
    assert float(egreedy.eps) == pytest.approx(0.1, abs=1e-6)
    with set_exploration_type(ExplorationType.RANDOM):
        # eps = 0.1: ~90 % greedy (+ random draws that hit the greedy heading)
        same = (explore(td.clone())["action"] == greedy).float().mean()
    assert same > 0.7
    with pytest.raises(ValueError):
        make_dqn_exploration(qnet, spec, 0.1, 0.5)


def test_margin_loss_and_q_pretraining() -> None:
    q = torch.tensor([[1.0, 2.0, 0.0], [3.0, 0.0, 0.0]])
    # row 0: max(1, 2 + .5, 0 + .5) - 1 = 1.5; row 1: expert wins by 3 > margin -> 0
    assert torch.allclose(q_margin_loss(q, torch.tensor([0, 0]), 0.5), torch.tensor([1.5, 0.0]))

    torch.manual_seed(0)
    obs = torch.randn(64, 4)
    label = (obs[:, 0] > 0).long() * 2  # heading 0 or 2, by the sign of the first feature
    demos = TensorDict({"observation": obs, "action": label, "expert_action": label}, batch_size=[64])
    qnet = make_qnet(4, Categorical(3), 32, 2, residual=False, dueling=True)
    loss, updater = make_dqn_loss(qnet, GAMMA, double=True)
    g, complete = torch.full((64,), 5.0), torch.ones(64, dtype=torch.bool)
    hist = pretrain_qnet(loss, demos, g, complete, 300, 32, 3e-3, margin=0.8, progress=False)
    assert hist[-1] < 0.25 * hist[0]
    with torch.no_grad():
        out = qnet(demos.select("observation").clone())
    assert (out["action"] == label).float().mean() > 0.95
    q_e = out["action_value"].gather(-1, label.reshape(-1, 1)).squeeze(-1)
    assert (q_e - 5.0).abs().mean() < 1.0  # the MC term puts Q on the return scale
    updater.init_()
    for p, pt in zip(
        loss.value_network_params.values(True, True), loss.target_value_network_params.values(True, True), strict=True
    ):
        assert torch.equal(p, pt)


def test_checkpoint_meta_rebuilds_q_actor_and_stays_compatible() -> None:
    model = {"residual": False, "hidden": 16, "depth": 2}
    for algo, dueling in (("dqn", False), ("d3qn", True)):
        meta = policy_meta(37, "discrete", 8, model, algo=algo, dueling=dueling)
        src = make_qnet(37, Categorical(8), 16, 2, residual=False, dueling=dueling)
        actor = build_policy(meta)
        assert isinstance(actor, QValueActor)
        actor.load_state_dict(src.state_dict())  # same architecture
        td = TensorDict({"observation": torch.randn(4, 37)}, batch_size=[4])
        assert torch.equal(actor(td.clone())["action"], src(td.clone())["action"])
    # a checkpoint written before the baselines (no "algo"/"dueling") still means a SAC actor
    old = {"obs_dim": 37, "action": "continuous", "num_headings": 8, "model": model}
    td = build_policy(old)(TensorDict({"observation": torch.randn(4, 37)}, batch_size=[4]))
    assert td["action"].shape == (4, 2)
    old["action"] = "discrete"
    assert build_policy(old)(td.select("observation"))["action"].shape == (4,)
    assert not isinstance(build_policy(old), QValueActor)
    with pytest.raises(ValueError):
        build_policy({**old, "action": "continuous", "algo": "dqn"})


def test_algo_configs_compose_and_validate() -> None:
    for algo, double, dueling in (("dqn", False, False), ("d3qn", True, True)):
        cfg = compose_config(f"algo={algo}")
        validate(cfg)
        assert cfg.env.action == "discrete" and cfg.model.residual is False
        assert (cfg.algo.name, cfg.algo.double, cfg.algo.dueling) == (algo, double, dueling)
        assert cfg.algo.expert_pretrain is False and cfg.algo.expert_ratio == 0.0
    cfg = compose_config("algo=d3qn", "env=dynamic")
    assert cfg.env.dynamic and cfg.env.action == "discrete"
    cfg = compose_config("algo=rsac")
    assert cfg.env.action == "continuous" and cfg.model.residual is True
    for bad, key in (
        (["algo.eps_init=1.5"], "algo.eps_init"),
        (["algo.eps_end=-0.1"], "algo.eps_end"),
        (["algo.eps_init=0.5", "algo.eps_end=0.9"], "algo.eps_end"),  # epsilon only decreases
        (["algo.eps_annealing_frames=0"], "algo.eps_annealing_frames"),
        (["algo.hard_update_interval=0"], "algo.hard_update_interval"),
        (["algo.loss_function=l3"], "algo.loss_function"),
        (["env.action=continuous"], "env.action"),
        (["algo.name=ppo"], "algo.name"),
    ):
        with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
            validate(compose_config("algo=dqn", *bad))
    # wrong types and keys of another algorithm fail when Hydra composes the typed config
    for bad in (["algo.double=maybe"], ["algo.bc_weight=0.4"], ["algo.eps_init=high"]):
        with pytest.raises(ConfigCompositionException):
            compose_config("algo=dqn", *bad)


@pytest.mark.parametrize(
    "algo, extra",
    [
        ("dqn", ["algo.hard_update_interval=5", "algo.expert_pretrain=true", "algo.expert_ratio=0.25"]),
        ("d3qn", ["algo.prioritized=true", "algo.n_step=3"]),
    ],
)
def test_cli_smoke_dqn_d3qn(tmp_path, algo: str, extra: list[str]) -> None:
    run = tmp_path / algo
    fast = ["algo.eps_annealing_frames=128", "eval.plots=false", "env.max_steps=200"]  # short untrained episodes
    p = run_train(run, f"algo={algo}", *fast, *extra)
    assert p.returncode == 0, p.stderr[-3000:]
    ev = json.loads((run / "eval.json").read_text())
    row = ev["targets"]["500,500"]
    assert ev["algo"] == algo and ev["env_frames"] == 256
    assert row["episodes"] == 1 and row["optimal_path_length"] > 0
    outcomes = ("success_rate", "collision_rate", "timeout_rate")  # out_of_field does not end an episode
    assert sum(row[k] for k in outcomes) == pytest.approx(1.0)  # one outcome per episode
    assert (row["mean_path_length"] is None) == (row["success_rate"] == 0.0)
    scalars = run / "logs" / "train" / "scalars"
    names = ["train/loss", "train/td_error", "train/eps", "eval/success"]
    names += ["pretrain/q_loss"] if "algo.expert_pretrain=true" in extra else []
    for name in names:
        assert (scalars / f"{name}.csv").read_text().strip(), name
    eps = [float(line.split(",")[1]) for line in (scalars / "train" / "eps.csv").read_text().split()]
    assert eps[0] < 1.0 and eps[-1] == pytest.approx(0.05, abs=1e-4)
    ckpt = torch.load(run / "checkpoints" / "last.pt", weights_only=False)
    meta = ckpt["policy_meta"]
    assert meta["algo"] == algo and meta["dueling"] == (algo == "d3qn") and meta["action"] == "discrete"
    # the checkpointed greedy actor holds the trained online weights
    online = {k.removeprefix("value_network_params."): v for k, v in ckpt["loss"].items()}
    assert all(torch.equal(v, online[k]) for k, v in ckpt["actor"].items())
    ev = score_checkpoint(
        run / "checkpoints" / "last.pt",
        tmp_path / "eval",
        f"algo={algo}",  # selects env.action=discrete, as the checkpoint needs
        "eval.episodes=2",
        "eval.plots=false",
        "env.max_steps=200",
    )
    row = ev["targets"]["500,500"]
    assert row["episodes"] == 2 and row["optimal_path_length"] > 0
