"""The goal-conditioned, layout-general policy (issue #8): held-out fields, evaluation overrides, DAgger,
and a small goal-conditioned learnability run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch
from fixtures.configs import compose_config
from smoke import run_cli, score_checkpoint, tiny

from rsac_rl.config_checks import validate
from rsac_rl.configs import ConfigError, env_kwargs, eval_env_config
from rsac_rl.data.expert_dataset import collect_expert_data
from rsac_rl.envs import FieldEnv
from rsac_rl.envs.layouts import random_layout
from rsac_rl.evaluation.env_record import eval_env_record, layout_seed_overlap

LAYOUT = Path(__file__).parent / "data" / "simple_field.yaml"


def _drawn_seeds(kw: dict, resets: int = 20, n: int = 64) -> set[int]:
    env = FieldEnv(**{**kw, "num_envs": n, "seed": 3})
    seen: set[int] = set()
    for _ in range(resets):
        env.reset()
        seen |= set(env._layout_seed.tolist())
    return seen


def test_generalist_layouts_trains_and_evaluates_on_disjoint_fields() -> None:
    cfg = compose_config("+experiment=generalist_layouts")
    validate(cfg)
    train, ev = cfg.env, eval_env_config(cfg)
    assert train.layout == ev.layout == "random"
    assert layout_seed_overlap(train, ev) is None
    (a, b), (c, d) = train.layout_seeds, ev.layout_seeds
    assert b <= c or d <= a
    # what the envs actually draw stays inside each range, so no evaluated field was ever trained on
    tr_seen, ev_seen = _drawn_seeds(env_kwargs(train)), _drawn_seeds(env_kwargs(ev))
    assert all(a <= s < b for s in tr_seen) and all(c <= s < d for s in ev_seen)
    assert not tr_seen & ev_seen and len(tr_seen) > 500
    # distinct seeds are distinct fields (the held-out fields are new obstacles, not renumbered ones)
    spec = FieldEnv(**{**env_kwargs(train), "num_envs": 1}).layout_spec
    train_fields = {random_layout(s, spec).obstacles for s in sorted(tr_seen)[:200]}
    assert not train_fields & {random_layout(s, spec).obstacles for s in sorted(ev_seen)[:200]}
    rec = eval_env_record(cfg, cfg.env)
    assert rec["layouts"] == {"train": [a, b], "eval": [c, d], "overlap": None}


def test_overlap_is_reported_and_eval_env_is_validated() -> None:
    cfg = compose_config("env.layout=random", "+eval.env.layout_seeds=[5000,20000]")
    assert layout_seed_overlap(cfg.env, eval_env_config(cfg)) == (5000, 10000)
    assert eval_env_record(cfg, cfg.env)["layouts"]["overlap"] == [5000, 10000]
    assert eval_env_record(cfg, None) == {"eval_env": {"layout_seeds": [5000, 20000]}}  # e.g. the expert
    assert layout_seed_overlap(cfg.env, compose_config().env) is None  # the paper map is not a random field
    with pytest.raises(ConfigError, match="eval.env.colour"):
        validate(compose_config("+eval.env.colour=red"))
    with pytest.raises(ConfigError, match="eval.env.goal_radius"):
        validate(compose_config("+eval.env.goal_radius=-1"))


def test_dagger_rollout_executes_the_learner_and_labels_with_the_expert() -> None:
    """DAgger data: the executed action is the behaviour policy's, the label is the expert's clean action."""

    class Straight(torch.nn.Module):  # always heads along +x at full step: not what the expert does
        def forward(self, td):
            td["action"] = torch.tensor([1.0, 0.0]).expand(td.batch_size[0], 2).clone()
            return td

    kw = dict(layout="paper", start="random", target="random")
    data = collect_expert_data(kw, frames=64 * 20, num_envs=64, behaviour=Straight(), progress=False, seed=1)
    assert torch.equal(data["action"], torch.tensor([1.0, 0.0]).expand_as(data["action"]))
    assert (data["expert_action"] - data["action"]).norm(dim=-1).mean() > 0.3  # the labels differ
    clean = collect_expert_data(kw, frames=64 * 20, num_envs=64, noise=0.0, progress=False, seed=1)
    assert torch.allclose(clean["action"], clean["expert_action"])  # without behaviour: the expert acts


@pytest.mark.slow  # ~130 s of the fast suite's ~10 min: make test-slow
def test_goal_conditioned_learnability_and_unseen_layout_eval(tmp_path: Path) -> None:
    """One policy for random targets and fields: trained on random fields (+ BC/DAgger pre-training and a
    little RL), it reaches random targets on held-out fields and is scored on a layout file never trained on."""
    run = tmp_path / "gen"
    overrides = [
        *tiny(),
        "+experiment=generalist_layouts",
        "env.max_steps=300",
        "expert.frames=40000",
        "expert.num_envs=256",
        "expert.dagger_rounds=1",
        "expert.dagger_steps=4000",
        "algo.pretrain_steps=1500",
        "algo.batch_size=256",
        "model.hidden=128",
        "collector.total_frames=512",
        "eval.random_episodes=100",
    ]
    p = run_cli("rsac-train", run, *overrides)
    assert p.returncode == 0, p.stderr[-3000:]
    ev = json.loads((run / "eval.json").read_text())
    assert ev["layouts"] == {"train": [0, 100000], "eval": [1000000, 1010000], "overlap": None}
    row = ev["targets"]["random"]
    assert row["episodes"] == 100
    # a random policy essentially never reaches a random target (>= 50 units away) in this budget
    assert row["success_rate"] >= 0.6, row
    assert row["spl"] >= 0.5, row
    # the same checkpoint on a field it never saw (a layout file), targets fixed and random
    ev = score_checkpoint(
        run / "checkpoints" / "last.pt",
        tmp_path / "unseen",
        f"env.layout={LAYOUT}",
        "env.start=[0,0]",
        "env.target=[150,150]",
        "eval.targets=[[150,150],random]",
        "eval.random_episodes=32",
        "eval.plots=false",
    )
    assert ev["layouts"]["train"] == [0, 100000] and ev["layouts"]["eval"] == str(LAYOUT)
    assert ev["layouts"]["overlap"] is None
    assert set(ev["targets"]) == {"150,150", "random"}
    assert ev["targets"]["random"]["episodes"] == 32 and ev["targets"]["150,150"]["optimal_path_length"] > 0
