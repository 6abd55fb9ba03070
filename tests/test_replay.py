"""Replay buffer: n-step targets on [robots, time] data, prioritized sampling, beta annealing."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, LazyMemmapStorage, TensorDictPrioritizedReplayBuffer
from torchrl.objectives import DQNLoss

from rsac_rl.algorithms import make_sac_loss
from rsac_rl.data import anneal_beta, make_replay_buffer
from rsac_rl.models import (
    make_discrete_actor,
    make_discrete_critic,
    make_qnet,
    make_sac_actor,
    make_sac_critic,
)

N, T, NSTEP, GAMMA = 2, 10, 3, 0.9
CHUNKS = 2  # two consecutive collector batches, so every step of the first one leaves the transform
LENGTH = T * CHUNKS
STORED = LENGTH - NSTEP  # the last n steps stay inside the transform until the next extend
# robot -> {t: kind}: "term" = terminated (done), "trunc" = truncated (done, not terminated)
EVENTS = {0: {4: "term", 8: "trunc", 11: "term"}, 1: {2: "trunc", 7: "term", 9: "term"}}


def _stream() -> TensorDict:
    """[N, LENGTH] stream: obs = 1000 * robot + t, next obs = obs + 0.5, reward = 100 * robot + t + 1."""
    t = torch.arange(LENGTH, dtype=torch.float32)
    robot = torch.arange(N, dtype=torch.float32).view(N, 1)
    obs = 1000 * robot + t
    term = torch.zeros(N, LENGTH, 1, dtype=torch.bool)
    trunc = torch.zeros(N, LENGTH, 1, dtype=torch.bool)
    for r, events in EVENTS.items():
        for step, kind in events.items():
            (term if kind == "term" else trunc)[r, step] = True
    return TensorDict(
        {
            "observation": obs.unsqueeze(-1),
            "action": torch.zeros(N, LENGTH, 2),
            ("next", "observation"): (obs + 0.5).unsqueeze(-1),
            ("next", "reward"): (100 * robot + t + 1).unsqueeze(-1),
            ("next", "done"): term | trunc,
            ("next", "terminated"): term,
            ("next", "truncated"): trunc,
        },
        batch_size=[N, LENGTH],
    )


def _hand(stream: TensorDict) -> dict[str, torch.Tensor]:
    """n-step quantities by hand for every stored step: k, R_n, terminated at t+k-1, s_{t+k}."""
    r = stream["next", "reward"].squeeze(-1)
    done = stream["next", "done"].squeeze(-1)
    term = stream["next", "terminated"].squeeze(-1)
    out = {k: torch.zeros(N, STORED) for k in ("k", "R", "term", "next_obs")}
    for i in range(N):
        for t in range(STORED):
            k = NSTEP
            for j in range(NSTEP):
                if done[i, t + j]:
                    k = j + 1
                    break
            out["k"][i, t] = k
            out["R"][i, t] = sum(GAMMA**j * r[i, t + j].item() for j in range(k))
            out["term"][i, t] = float(term[i, t + k - 1])
            out["next_obs"][i, t] = 1000 * i + (t + k - 1) + 0.5
    return out


@pytest.fixture(scope="module")
def nstep_data() -> tuple[TensorDict, dict[str, torch.Tensor], object]:
    rb = make_replay_buffer(1000, 64, n_step=NSTEP, gamma=GAMMA, num_envs=N)
    stream = _stream()
    for c in range(CHUNKS):
        rb.extend(stream[:, c * T : (c + 1) * T].clone())
    stored = rb[:]
    assert stored.shape == (N, STORED)
    return stored, _hand(stream), rb


def test_nstep_entries_match_hand_computation(nstep_data) -> None:
    stored, hand, _ = nstep_data
    k = stored["steps_to_next_obs"].squeeze(-1).float()
    assert torch.equal(k, hand["k"])
    assert torch.allclose(stored["next", "reward"].squeeze(-1), hand["R"], atol=1e-4)
    assert torch.equal(stored["next", "terminated"].squeeze(-1).float(), hand["term"])
    assert torch.equal(stored["next", "observation"].squeeze(-1), hand["next_obs"])
    assert torch.allclose(stored["gamma"].squeeze(-1), GAMMA ** hand["k"])
    # spot checks of the crafted events (robot 0: termination at t=4, truncation at t=8)
    assert k[0, :5].tolist() == [3, 3, 3, 2, 1] and k[0, 6:9].tolist() == [3, 2, 1]
    assert stored["next", "terminated"][0, 2].item() and not stored["next", "terminated"][0, 6].item()
    assert stored["next", "reward"][0, 2].item() == pytest.approx(3 + 0.9 * 4 + 0.81 * 5)
    assert stored["next", "reward"][0, 9].item() == pytest.approx(10 + 0.9 * 11 + 0.81 * 12)  # across extends


def test_nstep_windows_never_cross_robots(nstep_data) -> None:
    stored, _, rb = nstep_data
    obs, nxt = stored["observation"].squeeze(-1), stored["next", "observation"].squeeze(-1)
    assert torch.equal(torch.div(nxt, 1000, rounding_mode="floor"), torch.div(obs, 1000, rounding_mode="floor"))
    torch.manual_seed(0)
    s = rb.sample()
    assert s["index"].shape == (64, 2)
    obs, nxt, k = s["observation"].squeeze(-1), s["next", "observation"].squeeze(-1), s["steps_to_next_obs"]
    robot = torch.div(obs, 1000, rounding_mode="floor")
    assert torch.equal(torch.div(nxt, 1000, rounding_mode="floor"), robot)
    assert torch.equal(nxt - 0.5 - obs + 1, k.view(-1).float())
    reward = s["next", "reward"].squeeze(-1)
    own = reward - 100 * robot * (1 - GAMMA ** k.view(-1)) / (1 - GAMMA)  # strip this robot's offset
    assert (own > 0).all() and (own < 100).all()  # no reward of the other robot mixed in


def _hand_target(hand: dict[str, torch.Tensor], next_value: torch.Tensor) -> torch.Tensor:
    return hand["R"] + GAMMA ** hand["k"] * (1 - hand["term"]) * next_value


def test_sac_value_estimator_uses_nstep(nstep_data) -> None:
    stored, hand, _ = nstep_data
    spec = Bounded(-1.0, 1.0, shape=(2,))
    obs_dim = 1
    loss, _ = make_sac_loss(make_sac_actor(obs_dim, spec, 8, 2), make_sac_critic(obs_dim, spec, 8, 2), spec, GAMMA)
    v_next = 0.01 * stored["next", "observation"]  # any V(s_{t+k})
    target = loss.value_estimator.value_estimate(stored.clone(), next_value=v_next).squeeze(-1)
    assert torch.allclose(target, _hand_target(hand, v_next.squeeze(-1)), atol=1e-4)


def _zero_net(net: torch.nn.Module, out_bias: list[float]) -> None:
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        net.out.bias.copy_(torch.tensor(out_bias))


def test_discrete_sac_loss_target_end_to_end(nstep_data) -> None:
    """Q == 0 and a uniform policy: V(s') = alpha * log(n); the loss' td_error is |target| = target."""
    stored, hand, _ = nstep_data
    n = 4
    batch = stored.reshape(-1).clone()
    batch["action"] = torch.zeros(batch.shape[0], dtype=torch.int64)
    actor, critic = make_discrete_actor(1, Categorical(n), 8, 2), make_discrete_critic(1, n, 8, 2)
    _zero_net(actor.module[0].module, [0.0] * n)
    _zero_net(critic.module, [0.0] * n)
    loss, _ = make_sac_loss(actor, critic, n, GAMMA, alpha_init=1.0)
    loss(batch)
    expected = _hand_target(hand, torch.full_like(hand["R"], math.log(n))).reshape(-1)
    assert torch.allclose(batch["td_error"], expected, atol=1e-4)


@pytest.mark.filterwarnings("ignore:No target network updater")
def test_dqn_style_target_through_value_estimator(nstep_data) -> None:
    stored, hand, _ = nstep_data
    qnet = make_qnet(1, Categorical(3), 8, 2)
    _zero_net(qnet.module[0].module, [0.5, 2.0, -1.0])  # Q(s, .) = bias, max = 2
    loss = DQNLoss(qnet, delay_value=True, action_space="categorical")
    loss.make_value_estimator(gamma=GAMMA)
    batch = stored.reshape(-1).clone()
    target = loss.value_estimator.value_estimate(batch, target_params=loss.target_value_network_params)
    expected = _hand_target(hand, torch.full_like(hand["R"], 2.0)).reshape(-1)
    assert torch.allclose(target.squeeze(-1), expected, atol=1e-4)


def test_one_step_buffer_and_memmap(tmp_path) -> None:
    data = _stream()[:, :T].clone()
    rb = make_replay_buffer(64, 8, n_step=1, num_envs=N, scratch_dir=tmp_path)
    rb.extend(data)
    assert isinstance(rb.storage, LazyMemmapStorage) and len(rb) == N * T
    assert "steps_to_next_obs" not in rb.sample().keys()
    assert torch.equal(rb[:]["next", "reward"], data["next", "reward"])
    assert anneal_beta(rb, 0.5) is None  # uniform buffer: no-op
    rb2 = make_replay_buffer(7, 8, n_step=1, num_envs=N)  # capacity rounded up to a multiple of N
    rb2.extend(data[:, :4].clone())
    assert len(rb2) == 8


def _id_stream(steps: int) -> dict:
    """``[N, steps]`` transitions whose observation is the row's id (``0 .. N * steps - 1``), next observation
    id + 0.5, zero actions and rewards, no episode end."""
    obs = torch.arange(N * steps, dtype=torch.float32).view(N, steps, 1)
    data = {"observation": obs, "action": torch.zeros(N, steps, 2), ("next", "observation"): obs + 0.5}
    data |= {("next", k): torch.zeros(N, steps, 1, dtype=torch.bool) for k in ("done", "terminated", "truncated")}
    data[("next", "reward")] = torch.zeros(N, steps, 1)
    return data


def test_prioritized_sampling_follows_priorities() -> None:
    torch.manual_seed(0)
    rb = make_replay_buffer(200, 64, n_step=1, prioritized=True, alpha=0.7, beta=0.5, num_envs=N)
    assert isinstance(rb, TensorDictPrioritizedReplayBuffer)
    steps = 50
    ids = torch.arange(N * steps, dtype=torch.float32).view(N, steps, 1)  # 100 transitions
    rb.extend(
        TensorDict(
            {"observation": ids, ("next", "reward"): torch.zeros(N, steps, 1)},
            batch_size=[N, steps],
        )
    )
    hot = 5  # ids < 5: 5 % of the data
    uniform = rb.sample()
    assert torch.allclose(uniform["priority_weight"], torch.ones(64))
    for _ in range(40):  # the training loop's path: loss writes td_error, buffer reads it back
        s = rb.sample()
        s["td_error"] = torch.where(s["observation"].squeeze(-1) < hot, 100.0, 0.01)
        rb.update_tensordict_priority(s)
    samples = [rb.sample() for _ in range(20)]
    draws = torch.cat([x["observation"].squeeze(-1) for x in samples])
    weights = torch.cat([x["priority_weight"] for x in samples])
    frac = (draws < hot).float().mean().item()
    assert frac > 0.5, frac  # uniform would give 0.05; ~0.97 expected with alpha=0.7
    # IS weights (p_i / p_min) ** -beta: at most 1, frequent (hot) items down-weighted
    is_hot = draws < hot
    assert is_hot.any() and (~is_hot).any()
    assert weights.max().item() <= 1.0 + 1e-6
    assert weights[is_hot].max() < weights[~is_hot].min()

    assert anneal_beta(rb, 0.5) == pytest.approx(0.75)
    assert rb.sampler.beta == pytest.approx(0.75)
    assert anneal_beta(rb, 2.0) == pytest.approx(1.0)


def test_mixed_batches_shapes_and_priorities() -> None:
    """k learner batches from two buffer samples: online rows first, expert rows flagged, IS weights of
    expert rows 1, and the priorities of update i written to the rows that update i used."""
    from rsac_rl.data.batches import MixedBatches

    torch.manual_seed(0)
    online = make_replay_buffer(400, 8, n_step=1, prioritized=True, alpha=1.0, beta=1.0, num_envs=N)
    demos = make_replay_buffer(400, 8, n_step=1, num_envs=N)
    steps = 50
    data = _id_stream(steps)
    online.extend(TensorDict(data, batch_size=[N, steps]))
    demos.extend(TensorDict({**data, "expert_action": torch.ones(N, steps, 2)}, batch_size=[N, steps]))
    mixed = MixedBatches(online, demos, batch_size=8, expert_ratio=0.25)
    assert (mixed.n_online, mixed.n_demo) == (6, 2) and mixed.ready()
    chunk = mixed.sample(3)
    assert chunk.batch_size == torch.Size([3, 8])
    assert chunk["is_expert"].tolist() == [[False] * 6 + [True] * 2] * 3
    assert torch.equal(chunk["expert_action"][:, 6:], torch.ones(3, 2, 2))
    assert torch.equal(chunk["expert_action"][:, :6], torch.zeros(3, 6, 2))
    assert torch.equal(chunk["priority_weight"][:, 6:], torch.ones(3, 2))
    # update 1 marks its online rows as very surprising: they dominate the next draw
    batch = chunk[1]
    hot = batch["observation"][:6].squeeze(-1)
    batch.set("td_error", torch.full((8,), 1e3))
    mixed.update_priorities(1, batch, lambda e: e)
    draws = mixed.sample(20)["observation"][:, :6].reshape(-1)
    assert torch.isin(draws, hot).float().mean() > 0.9


def test_one_priority_write_per_chunk_equals_one_per_update() -> None:
    """flush_priorities writes the chunk's priorities at once; the trees end as after per-update writes (a row
    drawn by two updates keeps the later update's priority)."""
    import copy

    from rsac_rl.data.batches import MixedBatches

    torch.manual_seed(0)
    online = make_replay_buffer(64, 8, n_step=1, prioritized=True, alpha=0.6, beta=0.4, num_envs=N)
    steps = 8  # few rows: a chunk of 6 x 8 draws many rows twice
    data = _id_stream(steps)
    online.extend(TensorDict(data, batch_size=[N, steps]))
    mixed = MixedBatches(online, None, batch_size=8, expert_ratio=0.0)
    chunk = mixed.sample(6)
    index = mixed._index.reshape(-1, mixed._index.shape[-1])
    assert torch.unique(index, dim=0).shape[0] < index.shape[0]  # duplicates exist
    reference = copy.deepcopy(online)
    errors = torch.rand(6, 8) * 10
    for i in range(6):
        batch = chunk[i]
        batch.set("td_error", errors[i])
        mixed.update_priorities(i, batch, lambda e: e)
        reference.update_priority(mixed._index[i], errors[i])  # one write per update, in order
    assert len(online.sampler._sum_tree) == len(reference.sampler._sum_tree)
    before = torch.tensor([online.sampler._sum_tree[j] for j in range(N * steps)])
    mixed.flush_priorities()
    ours = torch.tensor([online.sampler._sum_tree[j] for j in range(N * steps)])
    ref = torch.tensor([reference.sampler._sum_tree[j] for j in range(N * steps)])
    assert not torch.equal(before, ours)
    torch.testing.assert_close(ours, ref)
    assert mixed._pending == []
    assert online.sampler._max_priority[0] == reference.sampler._max_priority[0] == errors.max()


def test_demos_shorter_than_n_step_give_a_clear_error() -> None:
    from rsac_rl.data.batches import MixedBatches

    online = make_replay_buffer(400, 8, n_step=10, num_envs=N)
    demos = make_replay_buffer(400, 8, n_step=10, num_envs=N)
    steps = 6  # fewer than n_step per robot, no episode end: no complete 10-step transition
    data = _id_stream(steps)
    demos.extend(TensorDict({**data, "expert_action": torch.ones(N, steps, 2)}, batch_size=[N, steps]))
    online.extend(TensorDict({k: v.repeat(1, 3, *([1] * (v.dim() - 2))) for k, v in data.items()},
                             batch_size=[N, 3 * steps]))  # fmt: skip
    mixed = MixedBatches(online, demos, batch_size=8, expert_ratio=0.5)
    with pytest.raises(ValueError, match="shorter than algo.n_step"):
        mixed.sample(1)
