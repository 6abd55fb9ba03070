"""rsac_rl.evaluation: the one rollout loop, metrics by hand, planning once per target, the dependency rule,
and the figures drawn from evaluated episodes (rsac_rl.evaluation.figures; rsac_rl.analysis.figures re-exports
them)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch
from matplotlib.figure import Figure
from tensordict import TensorDict, TensorDictBase

import rsac_rl.evaluation.evaluate as evaluate_mod
from rsac_rl.analysis.figures import OUTCOME_COLORS, draw_episode, plot_path_grid, plot_paths
from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.evaluation.metrics import STUCK_WINDOW, stuck, summarize
from rsac_rl.evaluation.rollout import record_episodes, rollout
from rsac_rl.planning.expert import EnvBoundExpert, ExpertPolicy

SIMPLE = str(Path(__file__).parent / "data" / "simple_field.yaml")  # 200 x 200, obstacle [60, 60, 40, 40]
ROOT = Path(__file__).resolve().parents[1]


class Straight:
    """Heads straight for the target: robot 1 starts behind the obstacle and crashes into it."""

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        v = td["target"] - td["position"]
        td.set("action", v / v.norm(dim=-1, keepdim=True).clamp(min=1e-9))
        return td


def test_rollout_stops_at_the_step_limit_and_counts_running_episodes_as_timeouts():
    env = FieldEnv(num_envs=2, layout=SIMPLE, start="random", target=(150, 150), max_steps=200, seed=0)
    full = rollout(env, ExpertPolicy.for_env(env, clearance=5.0))
    assert full["success"].all() and int(full["steps"].max()) > 8
    env = FieldEnv(num_envs=2, layout=SIMPLE, start="random", target=(150, 150), max_steps=200, seed=0)
    short = rollout(env, ExpertPolicy.for_env(env, clearance=5.0), max_steps=8)
    assert short["positions"].shape == (2, 9, 2) and short["rewards"].shape == (2, 8)
    for i in range(2):
        if int(full["steps"][i]) > 8:
            assert bool(short["timeout"][i]) and not bool(short["success"][i])
            assert int(short["steps"][i]) == 8
            torch.testing.assert_close(short["positions"][i], full["positions"][i, :9])
            torch.testing.assert_close(short["reward_sum"][i], full["rewards"][i, :8].sum())
    with pytest.raises(ValueError, match="steps must be >= 1"):
        record_episodes(env, Straight(), steps=0)


class StandStillAfter:
    """Robot 0 stands still from the start; robot 1 walks to the target (the expert)."""

    def __init__(self, expert):
        self.expert = expert

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        td = self.expert(td)
        action = td["action"].clone()
        action[0] = 0.0
        td.set("action", action)
        return td


def test_stop_stuck_ends_the_rollout_when_only_stuck_robots_are_left():
    kw = dict(num_envs=2, layout=SIMPLE, start=(10, 10), target=(150, 150), max_steps=300, seed=0)
    env = FieldEnv(**kw)
    full = rollout(env, StandStillAfter(ExpertPolicy.for_env(env, clearance=5.0)))
    env = FieldEnv(**kw)
    quick = rollout(env, StandStillAfter(ExpertPolicy.for_env(env, clearance=5.0)), stop_stuck=30)
    arrive = int(full["steps"][1])
    assert full["positions"].shape[1] == 301 and bool(full["success"][1]) and 30 < arrive < 300
    # robot 1 arrives; robot 0 has stood still for 30 steps by then: the loop stops right there
    assert quick["positions"].shape[1] == arrive + 1
    assert bool(quick["success"][1]) and bool(quick["timeout"][0]) and bool(stuck(quick)[0])
    torch.testing.assert_close(quick["path_length"], full["path_length"])


def test_rollout_freezes_an_episode_at_its_end():
    env = FieldEnv(num_envs=2, layout=SIMPLE, start=(0, 0), target=(150, 150), max_steps=100, seed=0)
    res = rollout(env, Straight())  # the straight line from (0, 0) to (150, 150) crosses the obstacle
    assert res["collision"].all() and not res["success"].any() and not res["timeout"].any()
    n = int(res["steps"][0])
    assert res["positions"].shape[1] == n + 1  # every robot ended: the loop stopped
    assert res["rewards"][0, -1] == -10.0  # the collision reward of conf/env (simple_field keeps the default)
    assert float(res["positions"][0, -1, 0]) < 60.0 + 1e-4  # held where the step began, outside the box


def _episodes(success, collision, path, steps, positions=None) -> TensorDict:
    n = len(success)
    return TensorDict(
        {
            "target": torch.full((n, 2), 100.0),
            "positions": torch.zeros(n, 3, 2) if positions is None else positions,
            "success": torch.tensor(success),
            "collision": torch.tensor(collision),
            "out_of_field": torch.tensor([False] * (n - 1) + [True]),
            "timeout": ~torch.tensor(success) & ~torch.tensor(collision),
            "path_length": torch.tensor(path),
            "steps": torch.tensor(steps),
            "reward_sum": torch.arange(n, dtype=torch.float32),
        },
        batch_size=[n],
    )


def test_metrics_by_hand():
    res = _episodes([True, True, False, True], [False, False, True, False], [110.0, 90.0, 30.0, 50.0], [22, 18, 6, 10])
    optimal = torch.tensor([100.0, 100.0, 80.0, float("inf")])  # episode 3: no path (unreachable)
    row = summarize(res, optimal)
    assert row["episodes"] == 4 and row["success_rate"] == 0.75 and row["collision_rate"] == 0.25
    assert row["timeout_rate"] == 0.0 and row["out_of_field_rate"] == 0.25 and row["unreachable"] == 1
    assert row["touched_boundary_rate"] == row["out_of_field_rate"]  # the new name of the same number
    assert row["mean_steps"] == pytest.approx((22 + 18 + 10) / 3, abs=1e-4)
    assert row["mean_path_length"] == pytest.approx((110 + 90 + 50) / 3, abs=1e-4)
    assert row["optimal_path_length"] == pytest.approx((100 + 100 + 80) / 3, abs=1e-4)  # reachable ones only
    assert row["optimal_path_length_success"] == pytest.approx(100.0, abs=1e-4)  # successful and reachable
    assert row["optimality_ratio"] == pytest.approx((1.1 + 0.9) / 2, abs=1e-4)  # successful and reachable
    # SPL over the reachable episodes: S * l / max(p, l) = 100/110, 100/100 (p < l counts as l), 0
    assert row["spl"] == pytest.approx((100 / 110 + 1.0 + 0.0) / 3, abs=1e-4)
    assert row["mean_reward_sum"] == 1.5
    none = summarize(_episodes([False], [False], [10.0], [5]), torch.tensor([float("inf")]))
    assert none["spl"] is None and none["optimality_ratio"] is None and none["mean_steps"] is None
    assert none["optimal_path_length_success"] is None


def test_stuck_timeouts_told_apart_from_slow_ones():
    T = STUCK_WINDOW + 20  # a target at (100, 100); all three episodes time out
    toward = torch.linspace(0, 90, T + 1)[:, None].expand(-1, 2)  # walks ~127 units closer: still progressing
    still = torch.full((T + 1, 2), 50.0)  # pressed against something: never moves
    jitter = 50.0 + 3.0 * (torch.arange(T + 1) % 2)[:, None].expand(-1, 2).float()  # oscillates in place
    res = _episodes([False] * 3, [False] * 3, [1.0] * 3, [T] * 3, positions=torch.stack([toward, still, jitter]))
    assert stuck(res).tolist() == [False, True, True]
    assert summarize(res, torch.full((3,), 200.0))["stuck_rate"] == pytest.approx(2 / 3, abs=1e-4)


def test_evaluate_plans_once_per_target_and_keeps_that_optimum(monkeypatch):
    calls = []
    real = evaluate_mod.optimal_lengths

    def counting(res, env):
        calls.append(res.batch_size[0])
        return real(res, env)

    monkeypatch.setattr(evaluate_mod, "optimal_lengths", counting)
    kw = {"layout": SIMPLE, "max_steps": 200}
    out = evaluate(EnvBoundExpert(clearance=5.0), kw, targets=[(150, 150), "random"], episodes=2, keep_rollouts=True)
    assert calls == [2, 2]
    for key, row in out["targets"].items():
        kept = out["rollouts"][key]["optimal_path_length"]
        assert row["optimal_path_length"] == pytest.approx(float(kept.mean()), abs=1e-4), key
    assert out["targets"]["150,150"]["optimality_ratio"] >= 1.0


def test_evaluation_imports_no_training_code_and_figures_keep_the_backend():
    code = (
        "import sys, matplotlib\n"
        "matplotlib.use('svg')\n"
        "import rsac_rl.evaluation.evaluate, rsac_rl.evaluation.checkpoint, rsac_rl.evaluation.rollout\n"
        "bad = [m for m in sys.modules if m.startswith(('rsac_rl.training', 'rsac_rl.algorithms'))]\n"
        "assert not bad, bad\n"
        "import rsac_rl.analysis.figures, rsac_rl.analysis.trajectories\n"
        "assert matplotlib.get_backend() == 'svg', matplotlib.get_backend()\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]


def test_draw_episode_draws_the_path_the_rollout_recorded(tmp_path):
    env = FieldEnv(num_envs=2, layout=SIMPLE, start="random", target=(150, 150), max_steps=200, seed=1)
    res = rollout(env, ExpertPolicy.for_env(env, clearance=5.0))
    ax = Figure().add_subplot()
    geo = {"goal_radius": env.goal_radius}
    draw_episode(ax, res, 1, env.width, env.height, label="robot 1", **geo)
    optimum, path = ax.lines[0], ax.lines[1]
    assert optimum.get_label().startswith("optimum") and optimum.get_linestyle() == "--"
    n = int(res["steps"][1])
    assert path.get_label() == "robot 1" and path.get_color() == OUTCOME_COLORS["success"]
    torch.testing.assert_close(torch.as_tensor(path.get_xydata()), res["positions"][1, : n + 1].double())
    assert len(ax.patches) == 1  # the one obstacle
    written = plot_paths({"150,150": res}, tmp_path / "plots", env)
    assert [p.name for p in written] == ["path_150_150.png"] and written[0].stat().st_size > 1000
    grid = plot_path_grid([[("a", res), ("b", None)], [None]], tmp_path / "grid.png", ["row 0", "row 1"])
    assert grid.is_file()
