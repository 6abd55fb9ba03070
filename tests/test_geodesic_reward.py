"""``algo.progress_reward=geodesic`` (issue #28): the online rows' progress term measured along the labelling
planner's path (:func:`~rsac_rl.training.online_labels.geodesic_reward`), by hand and through the trainer's
labels against the planner's costs computed state by state."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from test_algorithms import make_cfg

from rsac_rl.config_checks import ConfigError
from rsac_rl.envs.reward import RewardConfig
from rsac_rl.planning.expert import ExpertPolicy
from rsac_rl.training.online_labels import OnlineExpertLabels, geodesic_reward
from rsac_rl.training.trainer import Trainer


def _steps(pos, nxt, collision=(False, False, False)) -> TensorDict:
    """Three steps of one robot towards target (10, 0), with reward 0.5 each."""
    n = len(pos)
    return TensorDict(
        {
            "position": torch.tensor([pos], dtype=torch.float32),
            "target": torch.tensor([[[10.0, 0.0]] * n]),
            "next": {
                "position": torch.tensor([nxt], dtype=torch.float32),
                "reward": torch.full((1, n, 1), 0.5),
                "collision": torch.tensor([collision]).reshape(1, n, 1),
            },
        },
        batch_size=[1, n],
    )


def test_geodesic_reward_by_hand():
    """Step 0 moves sideways (Euclidean distance 10 -> sqrt(101)) while the path gets 1 m shorter; step 1
    moves 1 m straight at the target while the path gets 1 m longer; step 2 collides (kept), as does a step
    without a path (inf)."""
    rc = RewardConfig(progress=1.0, closer=0.2, farther=-0.1)
    data = _steps([(0, 0), (0, 1), (1, 1)], [(0, 1), (1, 1), (2, 1)], collision=(False, False, True))
    cost = torch.tensor([[12.0, 11.0, 12.0]])
    cost_next = torch.tensor([[11.0, 12.0, 11.0]])
    out = geodesic_reward(data, cost, cost_next, rc, step_length=2.0)
    d0, d1 = 10.0, math.sqrt(101.0)
    step0 = 0.5 + (1.0 - (d0 - d1)) / 2.0 + 0.2 - (-0.1)  # farther by the line, closer by the path
    d2 = math.sqrt(81.0 + 1.0)
    step1 = 0.5 + (-1.0 - (d1 - d2)) / 2.0 + (-0.1) - 0.2  # closer by the line, farther by the path
    torch.testing.assert_close(out.reshape(-1), torch.tensor([step0, step1, 0.5]))
    no_path = geodesic_reward(data, cost, torch.tensor([[math.inf, 12.0, 11.0]]), rc, step_length=2.0)
    assert float(no_path[0, 0, 0]) == 0.5


def test_online_rows_get_the_planners_progress(tmp_path):
    """Through the trainer's labels on the paper field: every collected row's reward is the env's plus the
    change :func:`geodesic_reward` makes with the planner's cost-to-go before and after the step, each planned
    afresh by an independent expert (the next row's cost where the episode goes on, else planned from the
    step's next position); rewards change somewhere (the field has obstacles) and only where the path and the
    straight line disagree."""
    cfg = make_cfg("algo.bc_online=true", "algo.progress_reward=geodesic", "env.target=random", "env.start=random")
    trainer = Trainer(cfg, tmp_path)
    trainer._build_learner()
    assert isinstance(trainer.labels, OnlineExpertLabels) and trainer.labels.geodesic
    with torch.no_grad():
        data = trainer.env.rollout(24, trainer.algo.behaviour, break_when_any_done=False)  # [N, T]
    env_reward = data["next", "reward"].clone()
    labelled = trainer.labels(data.clone())
    expert = ExpertPolicy.for_env(trainer.base, clearance=cfg.expert.clearance, noise=0.0)

    def cost(key) -> torch.Tensor:
        flat = data.reshape(-1).select("target", "obstacles").clone()
        flat.set("position", data.get(key).reshape(-1, 2))
        return expert(flat)["expert_cost_to_go"].reshape(data.shape)

    base = trainer.base
    want = geodesic_reward(data, cost("position"), cost(("next", "position")), base.reward_cfg, base.step_length)
    torch.testing.assert_close(labelled["next", "reward"], want)
    changed = (labelled["next", "reward"] - env_reward).abs() > 1e-4
    assert bool(changed.any()) and not bool(changed.all())


def test_geodesic_progress_needs_the_online_labels():
    with pytest.raises(ConfigError, match="algo.progress_reward"):
        make_cfg("algo.progress_reward=geodesic", "algo.bc_online=false")
    with pytest.raises(ConfigError, match="progress_reward"):
        make_cfg("algo.progress_reward=manhattan")
