"""rsac_rl.analysis.trajectories (the exploration notebook's API): per-step recordings, outcome filters,
observation slices, subjects (the committed demo run) and figures."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from matplotlib.figure import Figure
from omegaconf import OmegaConf
from tensordict import TensorDict, TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from rsac_rl.analysis.trajectories import (
    OUTCOMES,
    action_headings,
    default_env_kwargs,
    episode,
    episode_lengths,
    episode_table,
    filter_episodes,
    lidar_of,
    load_subject,
    make_env,
    markdown_table,
    observation_parts,
    optimal_path,
    outcome_counts,
    outcome_line,
    outcomes,
    plot_compare_optimum,
    plot_episodes,
    plot_obstacle_frames,
    plot_step_signals,
    record_episodes,
    target_distance,
    to_rollout,
    trajectory,
)
from rsac_rl.envs import FieldEnv
from rsac_rl.envs.geometry import inflate, ray_cast
from rsac_rl.evaluation.checkpoint import atomic_save
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.evaluation.rollout import rollout
from rsac_rl.models.policy import build_policy, policy_meta
from rsac_rl.planning.expert import ExpertPolicy

SIMPLE = str(Path(__file__).parent / "data" / "simple_field.yaml")  # 200 x 200, obstacle [60, 60, 40, 40]


def expert_for(env: FieldEnv) -> ExpertPolicy:
    return ExpertPolicy.for_env(env, clearance=5.0)


def untrained_actor(env: FieldEnv, hidden: int = 64, depth: int = 2, seed: int = 0):
    """A freshly initialised actor for ``env`` (the package's one policy builder), the torch RNG left alone."""
    meta = policy_meta(
        env.obs_dim, env.action_mode, env.num_headings, {"residual": True, "hidden": hidden, "depth": depth}
    )
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        return build_policy(meta).eval()


class MixedPolicy:
    """Robots 0-1 follow the expert, 2-3 head straight for the target (through the obstacle), 4-5 stand still."""

    def __init__(self, env: FieldEnv) -> None:
        self.expert = expert_for(env)

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        self.expert(td)
        act = td["action"].clone()
        straight = td["target"] - td["position"]
        act[2:4] = straight[2:4] / straight[2:4].norm(dim=-1, keepdim=True)
        act[4:6] = 0.0
        td.set("action", act)
        return td


@pytest.fixture(scope="module")
def mixed() -> tuple[FieldEnv, TensorDict]:
    env = FieldEnv(num_envs=6, layout=SIMPLE, start=(0, 0), target=(150, 150), max_steps=60, seed=0)
    return env, record_episodes(env, MixedPolicy(env))


# ------------------------------------------------------------------------------------------------ recording
@pytest.mark.parametrize("dynamic", [False, True])
def test_recording_equals_the_evaluators_rollout(dynamic):
    kw = dict(default_env_kwargs(), start="random", dynamic=dynamic, max_steps=120)
    env_a, env_b = make_env(kw, 4, seed=3), make_env(kw, 4, seed=3)
    rec = record_episodes(env_a, expert_for(env_a))
    res = rollout(env_b, expert_for(env_b))
    got = to_rollout(rec)
    assert rec.batch_dims == 2 and rec.batch_size[0] == 4
    assert set(res.keys()) == set(got.keys())
    for k in res.keys():
        a, b = got[k], res[k]
        assert a.shape == b.shape, k
        if a.is_floating_point():
            torch.testing.assert_close(a, b, atol=1e-3, rtol=1e-5, msg=k)
        else:
            assert torch.equal(a, b), k
    assert torch.equal(episode_lengths(rec), res["steps"])


@pytest.mark.parametrize("dynamic", [False, True])
def test_replaying_the_recorded_actions_reproduces_positions_obstacles_and_rewards(dynamic):
    kw = dict(default_env_kwargs(), start="random", dynamic=dynamic, max_steps=40)
    env = make_env(kw, 3, seed=5)
    torch.manual_seed(0)
    rec = record_episodes(env, untrained_actor(env, seed=1), deterministic=False)  # sampled actions
    T = rec.batch_size[1]
    replay = make_env(kw, 3, seed=5)
    td = replay.reset()
    assert torch.equal(td["position"], rec["position"][:, 0])
    assert torch.equal(td["obstacles"], rec["obstacles"][:, 0])
    for t in range(T):
        td["action"] = rec["action"][:, t]
        nxt = replay.step(td)["next"]
        assert torch.equal(nxt["position"], rec["next", "position"][:, t])
        assert torch.equal(nxt["obstacles"], rec["next", "obstacles"][:, t])
        assert torch.equal(nxt["reward"].squeeze(-1), rec["next", "reward"][:, t])
        assert torch.equal(nxt["observation"], rec["next", "observation"][:, t])
        td = nxt.exclude("reward", "done", "terminated", "truncated")
    # the state a step acts in is the previous step's result
    assert torch.equal(rec["position"][:, 1:], rec["next", "position"][:, :-1])
    assert torch.equal(trajectory(rec, "obstacles")[:, 1:], rec["next", "obstacles"])
    moved = not torch.equal(rec["obstacles"][:, 0], rec["next", "obstacles"][:, -1])
    assert moved == dynamic  # a static field's obstacles (one expanded copy) stay put, moving ones move


def test_a_lean_recording_gives_the_same_episodes_without_observations():
    kw = dict(default_env_kwargs(), start="random", dynamic=True, max_steps=50)
    full = record_episodes(make_env(kw, 3, seed=2), untrained_actor(make_env(kw, 1)))
    lean = record_episodes(make_env(kw, 3, seed=2), untrained_actor(make_env(kw, 1)), full=False)
    assert "observation" in full.keys() and "loc" in full.keys()
    assert "observation" not in lean.keys() and "action" not in lean.keys() and lean.batch_size == full.batch_size
    a, b = to_rollout(full), to_rollout(lean)
    for k in a.keys():
        assert torch.equal(a[k], b[k]), k


def test_valid_marks_exactly_the_first_episode(mixed):
    env, rec = mixed
    L = episode_lengths(rec)
    done = rec["next", "done"]
    for i in range(6):
        n = int(L[i])
        assert rec["valid"][i, :n].all() and not rec["valid"][i, n:].any()
        assert bool(done[i, n - 1]) and not done[i, : n - 1].any()
        assert episode(rec, i).batch_size == torch.Size([n])
    res = to_rollout(rec)
    T = rec.batch_size[1]
    for i in range(6):
        n = int(L[i])
        assert torch.equal(res["positions"][i, n:], res["positions"][i, n].expand(T + 1 - n, 2))
        assert not res["rewards"][i, n:].any()
        assert math.isclose(float(res["reward_sum"][i]), float(rec["next", "reward"][i, :n].sum()), rel_tol=1e-5)


def test_policy_outputs_are_recorded():
    kw = dict(default_env_kwargs(), start="random")
    env = make_env(kw, 3, seed=1)
    rec = record_episodes(env, untrained_actor(env), steps=6)
    assert rec.batch_size == torch.Size([3, 6])
    assert rec["loc"].shape == rec["scale"].shape == (3, 6, 2)
    torch.testing.assert_close(rec["action"], rec["loc"].tanh())  # deterministic: the tanh of the mean
    h = action_headings(rec)
    torch.testing.assert_close(h, torch.atan2(rec["action"][..., 1], rec["action"][..., 0]))

    denv = make_env({**kw, "action": "discrete"}, 3, seed=1)
    drec = record_episodes(denv, untrained_actor(denv), steps=6)
    probs = drec["action_probs"]
    assert probs.shape == (3, 6, 8) and drec["action"].dtype == torch.int64
    torch.testing.assert_close(probs.sum(-1), torch.ones(3, 6))
    assert torch.equal(probs.argmax(-1), drec["action"])  # deterministic: the most likely heading
    dh = action_headings(drec, 8)
    torch.testing.assert_close(dh.cos(), (drec["action"].double() * math.pi / 4).cos().float(), atol=1e-6, rtol=0)

    xrec = record_episodes(denv, expert_for(denv), steps=3)
    assert "expert_cost_to_go" in xrec.keys() and "action_probs" not in xrec.keys()
    with pytest.raises(ValueError):
        record_episodes(env, untrained_actor(env), steps=0)


def test_the_expert_closes_in_on_the_target():
    env = make_env(dict(default_env_kwargs(), start="random"), 5, seed=2)
    rec = record_episodes(env, expert_for(env))
    res = to_rollout(rec)
    assert res["success"].all()
    dist = target_distance(rec)
    for i in range(5):
        n = int(episode_lengths(rec)[i])
        cost = episode(rec, i)["expert_cost_to_go"]
        assert (cost[1:] < cost[:-1]).all()  # the planned remaining length shrinks every step
        assert float(dist[i, n]) <= env.goal_radius + 1e-3 < float(dist[i, 0])
    for row in episode_table(res, env):
        assert row["optimality_ratio"] >= 1.0 - 1e-4  # never shorter than the exact optimum


# ------------------------------------------------------------------------------------------------- outcomes
def test_filter_by_outcome_returns_exactly_those_episodes(mixed):
    _, rec = mixed
    res = to_rollout(rec)
    assert outcomes(res) == ["success"] * 2 + ["collision"] * 2 + ["timeout"] * 2
    assert outcomes(rec) == outcomes(res)
    assert outcome_counts(res) == {"success": 2, "collision": 2, "timeout": 2}
    expected = {"success": [0, 1], "collision": [2, 3], "timeout": [4, 5], "failure": [2, 3, 4, 5]}
    for name, idx in expected.items():
        sub = filter_episodes(res, name)
        assert sub["index"].tolist() == idx
        assert torch.equal(sub["positions"], res["positions"][idx])
        assert set(outcomes(sub)) == ({name} if name in OUTCOMES else {"collision", "timeout"})
        rsub = filter_episodes(rec, name)  # a recording keeps its whole rows
        assert rsub.batch_size == torch.Size([len(idx), rec.batch_size[1]])
        assert torch.equal(rsub["action"], rec["action"][idx])
        assert [r["episode"] for r in episode_table(rsub)] == idx
    both = filter_episodes(res, ["success", "timeout"])
    assert both["index"].tolist() == [0, 1, 4, 5]
    assert filter_episodes(both, "timeout")["index"].tolist() == [4, 5]  # original rows, not [2, 3]
    assert filter_episodes(filter_episodes(rec, "failure"), "timeout")["index"][:, 0].tolist() == [4, 5]
    assert filter_episodes(res, "out_of_field").batch_size == torch.Size([0])
    assert filter_episodes(res.to_dict(), "collision")["index"].tolist() == [2, 3]
    with pytest.raises(ValueError, match="outcome must be one of"):
        filter_episodes(res, "crashed")


def test_episode_table_and_markdown(mixed):
    env, rec = mixed
    rows = episode_table(rec, env, label="mixed")
    assert [r["outcome"] for r in rows] == outcomes(rec)
    assert all(r["policy"] == "mixed" for r in rows)
    plan = optimal_path(to_rollout(rec), 0, env)
    assert plan.ok and math.isclose(rows[0]["optimal_path_length"], plan.length, abs_tol=0.01)
    assert rows[0]["optimality_ratio"] >= 1.0 and rows[2]["optimality_ratio"] is None
    assert [r["steps"] for r in rows[4:]] == [60, 60]
    assert episode_table(rec)[0]["optimal_path_length"] is None  # no env, no optimum
    md = markdown_table(rows, ["episode", "outcome", "optimality_ratio"])
    lines = md.splitlines()
    assert lines[0] == "| episode | outcome | optimality_ratio |" and len(lines) == 2 + 6
    assert lines[-1] == "| 5 | timeout | — |"
    assert markdown_table([]) == "_no rows_"
    assert outcome_line(rec) == "6 episodes: success 2, collision 2, timeout 2"


# ------------------------------------------------------------------------------------------ observations
def test_lidar_slice_reads_known_ranges():
    env = FieldEnv(num_envs=1, layout=SIMPLE, start=(30, 80), target=(150, 150), lidar_rays=16, lidar_range=100.0)
    obs = env.reset()["observation"]
    ranges = lidar_of(obs, 16, 100.0)[0]
    # ray k points at 2*pi*k/16: +x hits the obstacle at x=60, +y is out of range, -x and -y hit the walls
    torch.testing.assert_close(ranges[[0, 4, 8, 12]], torch.tensor([30.0, 100.0, 30.0, 80.0]))
    torch.testing.assert_close(lidar_of(obs, 16)[0], ranges / 100.0)
    parts = observation_parts(obs, 16)
    torch.testing.assert_close((parts["position"] + 1) / 2 * 200, torch.tensor([[30.0, 80.0]]))
    torch.testing.assert_close(parts["distance"] * 200, torch.tensor([math.dist((30, 80), (150, 150))]))
    assert not parts["lidar_delta"].any()
    with pytest.raises(ValueError, match="does not fit"):
        lidar_of(obs, 8)


def test_lidar_slice_equals_the_envs_lidar_along_a_recorded_path():
    kw = dict(default_env_kwargs(), start="random", dynamic=True, max_steps=30)
    env = make_env(kw, 2, seed=4)
    rec = record_episodes(env, expert_for(env))
    R = env.lidar_rays
    ang = torch.arange(R, dtype=torch.float64) * (2 * math.pi / R)
    dirs = torch.stack([ang.cos(), ang.sin()], -1)
    dirs = torch.where(dirs.abs() < 1e-12, torch.zeros_like(dirs), dirs).float()
    pos, boxes = trajectory(rec, "position"), inflate(trajectory(rec, "obstacles"), env.robot_radius)
    N, T1 = pos.shape[:2]
    flat = ray_cast(pos.reshape(-1, 2), dirs, boxes.reshape(N * T1, -1, 4), env.width, env.height, env.lidar_range)
    want = flat.reshape(N, T1, R)
    got = lidar_of(trajectory(rec, "observation"), R, env.lidar_range)
    torch.testing.assert_close(got, want, atol=1e-3, rtol=1e-5)
    torch.testing.assert_close(got[:, -1], env._lidar, atol=1e-3, rtol=1e-5)  # the env's own state
    delta = observation_parts(rec["next", "observation"], R)["lidar_delta"]
    step = ((got[:, 1:] - got[:, :-1]) / (2 * env.step_length)).clamp(-1, 1)
    torch.testing.assert_close(delta, step, atol=1e-4, rtol=1e-4)
    dist = observation_parts(trajectory(rec, "observation"), R)["distance"] * max(env.width, env.height)
    torch.testing.assert_close(dist, target_distance(rec), atol=1e-3, rtol=1e-5)


# ------------------------------------------------------------------------------------------------- subjects
def _write_run(path: Path, env_cfg: dict, actor, meta: dict) -> Path:
    (path / ".hydra").mkdir(parents=True)
    (path / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create({"seed": 3, "env": env_cfg})))
    (path / "eval.json").write_text(json.dumps({"targets": {}}))
    atomic_save({"policy_meta": meta, "actor": actor.state_dict()}, path / "checkpoints" / "last.pt")
    return path


def test_load_subject_from_a_run_dir(tmp_path):
    from rsac_rl.models.policy import policy_meta

    env_cfg = {"layout": SIMPLE, "start": [0, 0], "target": [150, 150], "action": "discrete", "lidar_rays": 8}
    env = FieldEnv(num_envs=2, **env_cfg)
    actor = untrained_actor(env, hidden=16, seed=7)
    meta = policy_meta(env.obs_dim, "discrete", 8, {"residual": True, "hidden": 16, "depth": 2})
    run = _write_run(tmp_path / "run", env_cfg, actor, meta)
    subject = load_subject(run)
    assert subject.run is not None and subject.run.seed == 3 and subject.evaluated == {}
    assert subject.env_kwargs["lidar_rays"] == 8 and subject.meta == meta
    probe = make_env(subject.env_kwargs, 2, start="random", seed=1)
    a = record_episodes(probe, subject.policy, steps=10)
    b = record_episodes(make_env(subject.env_kwargs, 2, start="random", seed=1), actor, steps=10)
    assert torch.equal(a["action"], b["action"]) and torch.equal(a["action_probs"], b["action_probs"])
    assert "discrete" in subject.describe() and str(run) in subject.describe()
    with pytest.raises(FileNotFoundError):
        load_subject(run, checkpoint="best.pt")
    bad = _write_run(tmp_path / "bad", {**env_cfg, "lidar_rays": 4}, actor, meta)
    with pytest.raises(ValueError, match="expects obs_dim"):
        load_subject(bad)


@pytest.fixture(scope="module")
def demo():
    return load_subject(None)


def test_the_demo_run_is_a_real_run_that_reproduces_its_eval_json_and_rollouts(demo):
    """``load_subject(None)`` is the committed rsac-train run; re-scoring its last.pt as the trainer did (seed
    + 7) gives its eval.json rows and its rollouts.pt episodes, so the trajectory tools read real data. The
    committed run was made on one CPU: on another the BLAS kernels round differently (README, "Crashes, resume
    and determinism"), so outcomes, counts and integer/bool tensors must be equal, the metrics' floats equal to
    1e-4 and the trajectories' floats within 0.05 (1 % of a step: over 1,000 steps the policy's ulp-sized
    differences moved a robot by up to 0.012 on the second machine)."""
    cfg = demo.run.config
    assert demo.meta["algo"] == "rsac" and demo.meta["model"]["hidden"] == cfg["model"]["hidden"]
    assert "demo run" in demo.describe()
    saved = json.loads((demo.run.path / "eval.json").read_text())["targets"]
    got = evaluate(
        demo.policy,
        demo.env_kwargs,
        targets=cfg["eval"]["targets"],
        episodes=cfg["eval"]["episodes"],
        random_episodes=cfg["eval"]["random_episodes"],
        seed=cfg["seed"] + 7,
        keep_rollouts=True,
    )
    assert set(got["targets"]) == set(saved)
    for key, row in saved.items():  # outcomes and counts exactly, float metrics to rounding
        mine = got["targets"][key]
        assert set(mine) == set(row), key
        for k, v in row.items():
            assert mine[k] == (pytest.approx(v, rel=1e-4, abs=1e-3) if isinstance(v, float) else v), (key, k)
    assert set(demo.evaluated) == set(saved) and set(saved["500,500"]) >= {"success_rate", "spl", "optimality_ratio"}
    for key, res in demo.evaluated.items():
        mine = got["rollouts"][key]
        assert set(res.keys()) == set(mine.keys()), key
        for k in res.keys():
            if res[k].is_floating_point():
                torch.testing.assert_close(mine[k], res[k], rtol=1e-4, atol=0.05, msg=f"{key} {k}")
            else:
                assert torch.equal(res[k], mine[k]), (key, k)
    assert 0 < sum(r["success_rate"] for r in saved.values()) < len(saved)  # reaches some targets, misses others
    assert len(episode_table(demo.evaluated["500,500"])) == 4


def test_the_demo_actor_imitates_the_expert_better_than_an_untrained_one(demo):
    env = make_env(demo.env_kwargs, 8, start="random", seed=11)
    states = record_episodes(env, expert_for(env), steps=20)
    flat = states[states["valid"]]
    m = demo.meta["model"]
    fresh = untrained_actor(env, hidden=m["hidden"], depth=m["depth"], seed=0)

    @torch.no_grad()
    def err(policy) -> float:
        td = flat.select("observation").clone()
        with set_exploration_type(ExplorationType.DETERMINISTIC):
            policy(td)
        return float((td["action"] - flat["expert_action"]).pow(2).sum(-1).mean())

    assert err(demo.policy) < 0.5 * err(fresh)


# -------------------------------------------------------------------------------------------------- figures
def test_figures(mixed):
    env, rec = mixed
    fig = plot_episodes(rec, env)
    assert isinstance(fig, Figure) and "success 2" in fig.axes[0].get_title()
    assert len(fig.axes[0].lines) >= 6  # a path per episode (+ markers, optimum)
    empty = plot_episodes(filter_episodes(rec, "out_of_field"), env)
    assert empty.axes[0].texts[0].get_text() == "no episodes"
    sig = plot_step_signals(rec, 0, env)
    assert len(sig.axes) >= 4
    frames = plot_obstacle_frames(rec, 2, env, frames=4)
    L = int(episode_lengths(rec)[2])
    want = [f"t = {t}" for t in sorted({int(round(v)) for v in np.linspace(0, L, 4)})]
    assert [ax.get_title() for ax in frames.axes if ax.axison] == want and want[-1] == f"t = {L}"
    cmp = plot_compare_optimum({"mixed": rec, "again": to_rollout(rec)}, 0, env)
    labels = cmp.axes[0].get_legend_handles_labels()[1]
    assert labels[0].startswith("optimum") and len(labels) == 3

    denv = make_env(dict(default_env_kwargs(), action="discrete", dynamic=True, start="random"), 2, seed=0)
    drec = record_episodes(denv, untrained_actor(denv), steps=15)
    assert len(plot_step_signals(drec, 1, denv).axes) >= 4
    moving = plot_obstacle_frames(drec, 0, denv, frames=3)
    assert sum(ax.axison for ax in moving.axes) == 3
