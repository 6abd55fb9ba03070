"""The expert, the shield, the takeover and the evaluation's optimum on polygon fields (issue 27).

The expert (:class:`~rsac_rl.planning.polygon_expert.PolygonExpert`, picked by ``make_expert`` for a
polygon env) must reach every target of a shipped field and of generated fields without a collision and
within 3 % of the exact optimum (no clearance, to the goal disk); a shielded random policy must never
collide on moving polygon fields; ``eval.json``'s optimum must be the polygon planner's.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch
from smoke import run_cli
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from rsac_rl.data.expert_dataset import collect_expert_data
from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.evaluation.policies import UniformRandomPolicy
from rsac_rl.fields import Field, read_field
from rsac_rl.fields.generators import generate
from rsac_rl.planning.expert import EnvBoundExpert, ExpertPolicy, make_expert
from rsac_rl.planning.polygon_expert import PolygonExpert
from rsac_rl.planning.polygon_planner import shortest_path
from rsac_rl.safety import SafetyShield, wear
from rsac_rl.safety.polygon_moves import moves_blocked, poly_parts

ROOT = Path(__file__).resolve().parents[1]
FARMYARD = ROOT / "conf" / "fields" / "farmyard.geojson"
#: Metre-scale env settings for the real fields (a 1 m robot, 1 m steps).
METRES = dict(robot_radius=0.5, step_length=1.0, goal_radius=1.0, lidar_rays=0, min_target_distance=10.0)


def _expert_rows(layout: object, n: int, seed: int, **kw: object) -> TensorDictBase:
    """The exact expert's episodes (``n`` random start/target pairs) with their optimum."""
    env_kwargs = dict(layout=layout, max_steps=600, **METRES) | kw
    out = evaluate(EnvBoundExpert("exact"), env_kwargs, targets=["random"], episodes=n, seed=seed, keep_rollouts=True)
    return out["rollouts"]["random"]


@pytest.mark.parametrize(
    "layout",
    [FARMYARD, ("polygons", 0), ("polygons", 3), ("farmyard", 1)],
    ids=["farmyard.geojson", "polygons0", "polygons3", "farmyard1"],
)
def test_expert_reaches_every_target_near_the_optimum(layout: object) -> None:
    field = read_field(layout) if isinstance(layout, Path) else generate(*layout)  # type: ignore[misc]
    res = _expert_rows(field, 12, seed=2)
    assert bool(res["success"].all()) and not bool(res["collision"].any())
    ratio = res["path_length"] / res["optimal_path_length"]
    assert float(ratio.min()) >= 1 - 1e-4 and float(ratio.max()) <= 1.03, ratio


def test_make_expert_picks_the_polygon_expert_and_keeps_rectangles() -> None:
    poly = FieldEnv(num_envs=2, layout=str(FARMYARD), start="random", target="random", **METRES)
    assert isinstance(make_expert("exact", poly), PolygonExpert)
    assert isinstance(ExpertPolicy.for_env(poly, clearance=1.0), PolygonExpert)
    assert type(make_expert("exact", FieldEnv(num_envs=2))) is ExpertPolicy  # the paper map: today's expert
    with pytest.raises(ValueError, match="bug"):
        make_expert("bug", poly)


def test_expert_with_clearance_and_dart_noise_labels_and_succeeds() -> None:
    """DART: the executed action is noisy (it may hit something), the label is the clean action, which
    never steps into an obstacle, and its cost-to-go is always finite."""
    env = FieldEnv(num_envs=16, layout=str(FARMYARD), start="random", target="random", max_steps=500, **METRES)
    expert = make_expert("exact", env, clearance=1.0, noise=0.3, seed=1)
    parts = poly_parts(env)
    assert parts is not None
    td, done, ok = env.reset(), torch.zeros(16, dtype=torch.bool), torch.zeros(16, dtype=torch.bool)
    for _ in range(400):
        expert(td)
        assert torch.isfinite(td["expert_cost_to_go"]).all()
        assert not (td["action"] == td["expert_action"]).all()
        clean = td["expert_action"][:, None] * env.step_length
        assert not moves_blocked(td["position"], clean, None, parts.tables, parts.geometry, 0.5).any()
        out, td = env.step_and_maybe_reset(td)
        ok |= ~done & out["next", "success"].squeeze(-1)
        done |= out["next", "done"].squeeze(-1)
    assert float(ok.float().mean()) >= 0.8


def test_discrete_expert_reaches_targets() -> None:
    res = _expert_rows(FARMYARD, 8, seed=3, action="discrete", num_headings=16)
    assert bool(res["success"].all()) and not bool(res["collision"].any())
    assert float((res["path_length"] / res["optimal_path_length"]).mean()) <= 1.06


def test_expert_on_moving_polygon_obstacles_never_collides() -> None:
    res = _expert_rows(FARMYARD, 8, seed=4, dynamic=True, obstacle_speed=0.3, max_steps=200)
    assert not bool(res["collision"].any())
    assert float(res["success"].float().mean()) >= 0.75


@pytest.mark.parametrize("dynamic", [False, True], ids=["static", "moving"])
@pytest.mark.parametrize("layout", [("polygons", 5), ("farmyard", 2)], ids=["polygons5", "farmyard2"])
def test_shielded_random_policy_never_collides(layout: tuple[str, int], dynamic: bool) -> None:
    kw = dict(layout=generate(*layout), max_steps=150, dynamic=dynamic, obstacle_speed=0.5, **METRES)
    shield = SafetyShield(UniformRandomPolicy(seed=7))
    row = evaluate(shield, kw, targets=["random"], episodes=64, seed=5)["targets"]["random"]
    assert row["collision_rate"] == 0.0 and row["shield_interventions"] > 0, row
    bare = evaluate(UniformRandomPolicy(seed=7), kw, targets=["random"], episodes=64, seed=5)["targets"]["random"]
    assert bare["collision_rate"] > 0  # the test has teeth: unshielded, the same episodes collide


class _Idle(TensorDictModuleBase):
    """A policy that never moves (continuous zero action): stuck at once, so the takeover drives."""

    in_keys, out_keys = ["position"], ["action"]

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        td.set("action", torch.zeros_like(td.get("position")))
        return td


class _Wander(TensorDictModuleBase):
    """Uniform random continuous actions (a stand-in for a learner in DAgger)."""

    in_keys, out_keys = ["position"], ["action"]

    def __init__(self) -> None:
        super().__init__()
        self.gen = torch.Generator().manual_seed(3)

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        td.set("action", torch.rand(td.get("position").shape, generator=self.gen) * 2 - 1)
        return td


@pytest.mark.parametrize("dynamic", [False, True], ids=["static", "moving"])
def test_takeover_by_the_polygon_expert_finishes_stuck_episodes(dynamic: bool) -> None:
    policy = wear(_Idle(), shield=True, recovery=True, recovery_by="expert")
    n = 6 if dynamic else 12
    kw = dict(layout=str(FARMYARD), max_steps=300, dynamic=dynamic, obstacle_speed=0.3, **METRES)
    row = evaluate(policy, kw, targets=["random"], episodes=n, seed=6)["targets"]["random"]
    assert row["success_rate"] == 1.0 and row["collision_rate"] == 0.0 and row["recoveries"] == n, row


def test_rsac_eval_expert_on_farmyard_optimum_is_the_polygon_planners(tmp_path: Path) -> None:
    start, target = (5.0, 60.0), (80.0, 10.0)
    over = [f"env.{k}={v}" for k, v in METRES.items() if k != "min_target_distance"]
    p = run_cli("rsac-eval", tmp_path, "policy=expert", f"env.layout={FARMYARD}", f"env.start=[{start[0]},{start[1]}]",
                f"env.target=[{target[0]},{target[1]}]", "env.max_steps=300", "eval.plots=false", *over)  # fmt: skip
    assert p.returncode == 0, p.stderr[-3000:]
    row = next(iter(json.loads((tmp_path / "eval.json").read_text())["targets"].values()))
    want = shortest_path(read_field(FARMYARD), start, target, radius=0.5, goal_radius=1.0).length
    assert math.isfinite(want) and row["optimal_path_length"] == pytest.approx(want, abs=1e-3)
    assert row["success_rate"] == 1.0 and row["collision_rate"] == 0.0
    assert 1.0 <= row["optimality_ratio"] <= 1.03


@pytest.mark.parametrize("kind", ["noisy", "headings"])
def test_expert_kinds_on_a_polygon_field(kind: str) -> None:
    env_kwargs = dict(layout=str(FARMYARD), max_steps=500, **METRES)
    expert = EnvBoundExpert(kind, kind_noise=0.5, headings=8)
    res = evaluate(expert, env_kwargs, targets=["random"], episodes=8, seed=8, keep_rollouts=True)["rollouts"]["random"]
    assert not bool(res["collision"].any()) and float(res["success"].float().mean()) >= 0.85


def test_collect_expert_data_and_dagger_labels_on_a_polygon_field() -> None:
    kw = dict(layout=str(FARMYARD), start="random", target="random", max_steps=300, **METRES)
    data = collect_expert_data(kw, frames=16 * 40, num_envs=16, clearance=1.0, noise=0.3, progress=False)
    assert data.batch_size == torch.Size([16, 40]) and torch.isfinite(data["expert_action"]).all()
    assert bool(data["next", "success"].any())
    dagger = collect_expert_data(kw, frames=16 * 20, num_envs=16, progress=False, behaviour=_Wander())
    env = FieldEnv(num_envs=1, **kw)
    parts = poly_parts(env)
    assert parts is not None
    flat = dagger.reshape(-1)
    clean = flat["expert_action"][:, None] * env.step_length
    # the labels of the random policy's states are safe steps along the planner's path
    assert not moves_blocked(flat["position"], clean, None, parts.tables, parts.geometry, 0.5).any()


def test_move_test_is_sound_for_any_obstacle_motion_and_lets_a_robot_step_away() -> None:
    """Every move moves_blocked passes misses every obstacle moving by any v, |v| <= speed (the env's own
    relative-motion test, sampled); a robot within speed of a tree can still step straight away from it."""
    orchard = str(ROOT / "conf" / "fields" / "orchard.geojson")
    env = FieldEnv(num_envs=1, layout=orchard, start="random", target="random", **METRES)
    parts = poly_parts(env)
    assert parts is not None
    t, pg, speed, r = parts.tables, parts.geometry, 0.6, 0.5
    gen = torch.Generator().manual_seed(0)
    pos = torch.rand(4096, 2, generator=gen) * torch.tensor([env.width, env.height])
    pos = pos[~moves_blocked(pos, torch.zeros(4096, 1, 2), None, t, pg, r)[:, 0]]  # free points
    moves = (torch.rand(len(pos), 8, 2, generator=gen) * 2 - 1) * env.step_length
    ok = ~moves_blocked(pos, moves, None, t, pg, r, speed)
    ang = torch.arange(16) * (2 * math.pi / 16)
    for v in speed * torch.stack([ang.cos(), ang.sin()], -1):
        rel = moves - v  # in a circle's frame (it moved by v)
        assert not (ok & moves_blocked(pos, rel, None, t, pg, r)).any()
    lone = Field(((0, 0), (20, 0), (20, 20), (0, 20)), discs=((10.0, 10.0, 1.0),), name="lone tree")
    one = poly_parts(FieldEnv(num_envs=1, layout=lone, start="random", target="random", **METRES))
    assert one is not None
    p = torch.tensor([[10.0 + 1.0 + r + 0.3, 10.0]])  # 0.3 from the grown tree: inside its speed band
    away, toward = torch.tensor([[[1.0, 0.0]]]), torch.tensor([[[-1.0, 0.0]]])
    assert not moves_blocked(p, away, None, one.tables, one.geometry, r, speed).any()
    assert moves_blocked(p, toward, None, one.tables, one.geometry, r, speed).all()
    assert moves_blocked(p, away, None, one.tables, one.geometry, r + speed).all()  # the whole speed pins it
