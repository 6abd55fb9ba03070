"""The safety shield: a move into a (grown) obstacle is replaced by the closest safe one, staying put when
nothing is safe; with the shield a random policy never collides among moving obstacles."""

from __future__ import annotations

import json
import math

import pytest
import torch
from fixtures.budgets import tiny_overrides
from hydra import compose, initialize_config_dir
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from smoke import run_cli
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase

from rsac_rl.config_checks import validate
from rsac_rl.configs import conf_dir, register_configs
from rsac_rl.envs import FieldEnv, Layout
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.evaluation.policies import UniformRandomPolicy
from rsac_rl.safety import SafetyShield
from rsac_rl.training.trainer import Trainer

register_configs()

BOX = Layout(width=200.0, height=200.0, obstacles=((100.0, 50.0, 20.0, 100.0),))


class _Fixed(torch.nn.Module):
    """A policy that always proposes ``action``."""

    in_keys, out_keys = ["observation"], ["action"]

    def __init__(self, action: list[float]) -> None:
        super().__init__()
        self.action = torch.tensor(action)

    def forward(self, td):
        td.set("action", self.action.expand(td.batch_size[0], -1).clone())
        return td


def _td(env: FieldEnv, pos: list[list[float]]) -> TensorDict:
    td = env.reset()
    td.set("position", torch.tensor(pos))
    return td


def test_unsafe_move_replaced_by_the_closest_safe_one():
    env = FieldEnv(num_envs=2, layout=BOX, start=[20, 100], target=[180, 100])
    shield = SafetyShield(_Fixed([1.0, 0.0]), headings=32, fractions=(1.0,))
    shield.bind_env(env)
    # robot 0 is 3 units left of the box's face (x = 100): a full step right would enter it; robot 1 is far
    out = shield(_td(env, [[97.0, 100.0], [20.0, 100.0]]))
    assert out["shield_intervention"].reshape(-1).tolist() == [True, False]
    assert torch.equal(out["action"][1], torch.tensor([1.0, 0.0]))  # a safe proposal is left alone
    move = out["action"][0] * env.step_length
    assert move.norm() > 0 and move[0] < 3.0 + 1e-6  # does not reach x = 100
    # the nearest safe fan direction: the smallest turn away from +x that keeps x < 100
    assert abs(move.norm() - 5.0) < 1e-4 and move[0] > 2.0


def test_nothing_safe_means_staying_put():
    env = FieldEnv(num_envs=1, layout=BOX, start=[20, 100], target=[180, 100], dynamic=True, obstacle_speed=10.0)
    shield = SafetyShield(_Fixed([1.0, 0.0]))
    shield.bind_env(env)
    # with obstacles moving 10 per step, every move from 1 unit left of the (static here) face is unsafe
    out = shield(_td(env, [[99.0, 100.0]]))
    assert bool(out["shield_intervention"]) and torch.equal(out["action"], torch.zeros(1, 2))


def test_random_policy_never_collides_with_the_shield():
    kw = dict(layout="paper", dynamic=True, start="random", target="random", max_steps=150)
    plain = evaluate(UniformRandomPolicy(seed=0), kw, targets=["random"], episodes=128, seed=3)["targets"]["random"]
    shielded = evaluate(SafetyShield(UniformRandomPolicy(seed=0)), kw, targets=["random"], episodes=128, seed=3)
    row = shielded["targets"]["random"]
    assert plain["collision_rate"] > 0.1  # random moves among moving obstacles collide often
    assert row["collision_rate"] == 0.0 and row["shield_interventions"] > 0
    assert row["shield_decisions"] >= row["shield_interventions"]


def _rsac_eval(run_dir, *overrides: str) -> dict:
    """``rsac-eval OVERRIDES`` into ``run_dir`` (it must succeed) and the eval.json it wrote."""
    p = run_cli("rsac-eval", run_dir, *overrides)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads((run_dir / "eval.json").read_text())


def test_rsac_eval_with_the_shield_writes_its_counts(tmp_path):
    over = ("policy=random", "eval.shield=true", "env.dynamic=true", "env.max_steps=100", "eval.episodes=16")
    ev = _rsac_eval(tmp_path / "ev", *over, "eval.plots=false")
    row = ev["targets"]["500,500"]
    assert ev["shield"] is True and ev["policy"] == "random"
    assert row["collision_rate"] == 0.0 and row["shield_decisions"] > 0


# ---------------------------------------------------------------------------------- the wall-slide case
def test_a_move_clipped_by_the_wall_is_tested_as_the_env_makes_it():
    """A robot pushing diagonally against a wall slides along it; the slide, not the proposal, must miss an
    obstacle that touches the wall (the proposal itself only grazes the obstacle's face at x = 200)."""
    field = Layout(width=200.0, height=200.0, obstacles=((190.0, 102.0, 10.0, 20.0),))
    env = FieldEnv(num_envs=1, layout=field, start=[198, 100], target=[20, 20])
    shield = SafetyShield(_Fixed([0.8315, 0.5556]), headings=32, fractions=(1.0,))  # a fan direction
    shield.bind_env(env)
    td = shield(env.reset())
    # the unclipped move (4.16, 2.78) passes x = 200 at y = 101.33 (below the box); clipped to x <= 200 the
    # robot reaches y = 102 at x = 199.44, inside the box: the shield must see that and replace the move
    assert bool(td["shield_intervention"])
    out = env.step(td)["next"]
    assert not bool(out["collision"])
    x, y = out["position"][0].tolist()
    assert x <= 200.0 and (y <= 102.0 or x <= 190.0)


# ------------------------------------------------------------------- property: never a collision
class _Heading(TensorDictModuleBase):
    """Always proposes one heading: ``angle`` (continuous) or the closest discrete heading."""

    in_keys, out_keys = ["observation"], ["action"]

    def __init__(self, angle: float) -> None:
        super().__init__()
        self.u = torch.tensor([math.cos(angle), math.sin(angle)])

    def bind_env(self, env: FieldEnv) -> None:
        self.env = env

    def forward(self, td):
        n = td.batch_size[0]
        if self.env.action_mode == "discrete":
            td.set("action", (self.env.heading_vectors() @ self.u).argmax().expand(n).clone())
        else:
            td.set("action", self.u.expand(n, 2).clone())
        return td


class _Ram(TensorDictModuleBase):
    """Adversarial: heads straight for the centre of the nearest obstacle (by distance to its box)."""

    in_keys, out_keys = ["position", "obstacles"], ["action"]

    def bind_env(self, env: FieldEnv) -> None:
        self.env = env

    def forward(self, td):
        p, b = td["position"], td["obstacles"]
        lo, hi = b[..., :2], b[..., :2] + b[..., 2:]
        gap = (torch.minimum(torch.maximum(p[:, None], lo), hi) - p[:, None]).norm(dim=-1)  # [N, K]
        k = gap.argmin(-1)
        u = (lo + hi)[torch.arange(len(p)), k] / 2 - p
        u = u / u.norm(dim=-1, keepdim=True).clamp(min=1e-9)
        if self.env.action_mode == "discrete":
            td.set("action", (u @ self.env.heading_vectors().T).argmax(-1))
        else:
            td.set("action", u)
        return td


def _wall_field(seed: int) -> Layout:
    """A 300 x 300 field of 6 boxes, most of them flush with a wall or a corner (where moves get clipped)."""
    g = torch.Generator().manual_seed(seed)
    boxes = []
    for _ in range(6):
        w, h = (10 + 70 * torch.rand(2, generator=g)).tolist()
        x, y = (torch.rand(2, generator=g) * torch.tensor([300 - w, 300 - h])).tolist()
        side = int(torch.randint(0, 4, (1,), generator=g))
        x = [x, 0.0, 300.0 - w, x][side]
        y = [0.0, y, y, 300.0 - h][side] if torch.rand(1, generator=g) < 0.7 else y
        boxes.append((x, y, w, h))
    return Layout(300.0, 300.0, tuple(boxes), name=f"walls:{seed}")


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 100_000),
    field=st.sampled_from(["random", "walls"]),
    dynamic=st.booleans(),
    speed=st.floats(0.0, 10.0),
    radius=st.floats(0.0, 6.0),
    step=st.floats(1.0, 15.0),
    action=st.sampled_from(["continuous", "discrete"]),
    headings=st.sampled_from([4, 8, 16]),
    policy=st.sampled_from(["random", "heading", "ram"]),
    angle=st.floats(0.0, 2 * math.pi),
)
def test_property_a_shielded_robot_never_collides(
    seed, field, dynamic, speed, radius, step, action, headings, policy, angle
):
    """Over random fields, obstacle speeds, radii, step lengths and policies no shielded robot collides in
    ``T`` steps (episodes restart on collision, goal or the step limit). Discrete actions have no "stay":
    a collision is allowed only at a step the shield reported as unresolved (no heading passed its test)."""
    layout = "random" if field == "random" else _wall_field(seed)
    env = FieldEnv(num_envs=16, layout=layout, layout_seeds=(seed, seed + 16), start="random", target="random",
                   dynamic=dynamic, obstacle_speed=speed, robot_radius=radius, step_length=step, action=action,
                   num_headings=headings, goal_radius=2.0, max_steps=40, lidar_rays=0, seed=seed)  # fmt: skip
    proposer = {"random": UniformRandomPolicy(seed), "heading": _Heading(angle), "ram": _Ram()}[policy]
    shield = SafetyShield(proposer)
    shield.bind_env(env)
    td = env.reset()
    for _ in range(60):
        out, td = env.step_and_maybe_reset(shield(td))
        collided = out["next", "collision"].reshape(-1)
        unresolved = out["shield_unresolved"].reshape(-1)
        assert not (collided & ~unresolved).any(), f"collision after a safe decision at {out['position'][collided]}"
        if action == "continuous":
            assert not unresolved.any()


# --------------------------------------------------------------- algo.shield: shielded exploration
#: fast obstacles, a large robot and random warm-up actions: unshielded, these episodes collide often
SHIELD_RUN = dict(
    env__obstacle_speed=8,
    env__start="random",
    env__target="random",
    env__robot_radius=8,
    env__max_steps=16,
    collector__num_envs=32,
    collector__frames_per_batch=256,
    collector__total_frames=1024,
    collector__init_random_frames=512,
    algo__expert_pretrain="false",
    algo__expert_ratio=0,
    checkpoint_interval=100,
    eval__episodes=2,
    eval__plots="false",
)


def _shield_overrides(*groups: str, **changes: object) -> list[str]:
    return ["env=dynamic", *groups, *tiny_overrides(**{**SHIELD_RUN, **changes})]


def _cfg(*groups: str, **changes: object):
    """The composed, validated config of ``rsac-train`` with :data:`SHIELD_RUN` (in-process runs)."""
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("config", overrides=_shield_overrides(*groups, logger__backend="''", **changes))
    validate(cfg)
    return cfg


def _learn(cfg, run_dir) -> Trainer:
    trainer = Trainer(cfg, run_dir)
    trainer.expert_data()
    trainer.pretrain()
    trainer.learn()
    return trainer


def _counts_from_rates(history: dict, frames_per_batch: int) -> list[float]:
    """The cumulative intervention counts implied by the logged per-batch rates (``log_interval`` 1)."""
    rates = [r for _, r in history["train/shield_intervention_rate"]]
    return [round(sum(rates[: i + 1]) * frames_per_batch) for i in range(len(rates))]


def test_rsac_train_with_the_shield_never_collides(tmp_path):
    p = run_cli("rsac-train", tmp_path / "run", *_shield_overrides("algo.shield=true"))
    assert p.returncode == 0, p.stderr[-3000:]
    curves = json.loads((tmp_path / "run" / "curves.json").read_text())
    collisions = curves["train/collision_rate"]
    assert len(collisions) >= 2 and all(v == 0.0 for _, v in collisions)  # episodes did end, none in a collision
    rates = curves["train/shield_intervention_rate"]
    assert [s for s, _ in rates] == [256, 512, 768, 1024] and all(0 < r < 1 for _, r in rates)
    assert [v for _, v in curves["train/shield_interventions"]] == _counts_from_rates(curves, 256)
    ev = json.loads((tmp_path / "run" / "eval.json").read_text())
    assert ev["shield"] is False and "shield_decisions" not in ev["targets"]["random"]  # eval.shield is its own key


def test_the_same_run_without_the_shield_collides(tmp_path):
    history = _learn(_cfg(), tmp_path).logger.history
    assert max(v for _, v in history["train/collision_rate"]) > 0.1
    assert not any(k.startswith("train/shield") for k in history)


def _executed_moves_match(data, env: FieldEnv) -> None:
    """Every stored step moved the robot by its stored action (clipped to the field), unless it ended
    in a collision (the robot stays) or at the goal (it stops on the goal disk)."""
    from rsac_rl.envs.physics import displacement

    heads = env.heading_vectors() if env.action_mode == "discrete" else None
    flat = data.reshape(-1)
    d = displacement(flat["action"], flat.numel(), env.step_length, heads)
    end = torch.minimum((flat["position"] + d).clamp(min=0.0), torch.tensor([env.width, env.height]))
    free = ~(flat["next", "collision"] | flat["next", "success"]).reshape(-1)
    torch.testing.assert_close(flat["next", "position"][free], end[free], atol=1e-4, rtol=0)


@pytest.mark.parametrize("groups", [[], ["env.action=discrete"], ["algo=dqn"]], ids=["sac", "discrete_sac", "dqn"])
def test_shielded_collection_stores_the_executed_action(tmp_path, groups, monkeypatch):
    import rsac_rl.training.trainer as trainer_module

    trainer = Trainer(_cfg(*groups, "algo.shield=true"), tmp_path)
    seen = []
    count = trainer_module.shield_metrics
    monkeypatch.setattr(
        trainer_module, "shield_metrics", lambda state, data: (seen.append(data.clone()), count(state, data))[1]
    )
    trainer.expert_data()
    trainer.pretrain()
    trainer.learn()
    assert len(seen) == 4  # two random warm-up batches, then two of the behaviour policy
    hit = [int(d["shield_intervention"].sum()) for d in seen]
    assert hit[0] > 0 and sum(hit[2:]) > 0 and trainer.state.shield_interventions == sum(hit)
    for data in seen:
        _executed_moves_match(data, trainer.base)  # the replay got the shielded action, the one executed
        collided = data["next", "collision"]
        assert not (collided & ~data["shield_unresolved"]).any()  # only where no heading was safe (discrete)
    if not trainer.base.action_mode == "discrete":
        assert not any(d["next", "collision"].any() for d in seen)
    stored = trainer.replay.sample(8)
    assert "shield_intervention" not in stored.keys()  # the replay's layout does not depend on algo.shield


def test_the_intervention_count_survives_a_resume(tmp_path):
    first = _learn(_cfg("algo.shield=true", collector__total_frames=512), tmp_path)
    n0 = first.state.shield_interventions
    saved = torch.load(tmp_path / "checkpoints" / "state.pt", weights_only=False)
    assert n0 > 0 and saved["shield_interventions"] == n0
    second = _learn(_cfg("algo.shield=true"), tmp_path)  # same run dir, larger budget: resumes at 512
    assert second.resumed is not None and second.state.frames == 1024
    history = second.logger.history
    counts = [v for _, v in history["train/shield_interventions"]]
    assert counts[1] == n0 and counts[-1] == second.state.shield_interventions > n0
    assert counts == _counts_from_rates(history, 256)  # no batch counted twice or lost across the resume


class _ModeProbe(torch.nn.Module):
    """Stands still when acting deterministically, proposes (1, 0) when sampling (exploration RANDOM)."""

    in_keys, out_keys = ["observation"], ["action"]

    def forward(self, td):
        from torchrl.envs.utils import ExplorationType, exploration_type

        sampled = exploration_type() == ExplorationType.RANDOM
        td.set("action", torch.full((td.batch_size[0], 2), 1.0 if sampled else 0.0) * torch.tensor([1.0, 0.0]))
        return td


def test_stuck_recovery_samples_only_after_a_window_without_progress():
    from rsac_rl.safety import StuckRecovery

    rec = StuckRecovery(_ModeProbe(), window=5, min_progress=5.0, escape_steps=3)
    rec.bind_env(None)
    pos = torch.tensor([[100.0, 100.0], [0.0, 100.0]])  # robot 0 never moves; robot 1 walks 10 per step
    tgt = torch.tensor([[500.0, 100.0], [500.0, 100.0]])
    sampled = []
    for t in range(12):
        td = TensorDict({"observation": torch.zeros(2, 3), "position": pos.clone(), "target": tgt,
                         "steps": torch.full((2, 1), t)}, batch_size=[2])  # fmt: skip
        out = rec(td)
        sampled.append(out["action"][:, 0].tolist())
        assert out["recovering"].reshape(-1).tolist() == [x == 1.0 for x in sampled[-1]]
        pos[1, 0] += 10.0
    # robot 0: the window fills at decision 4 (no progress) -> 3 sampled decisions; its history restarts with
    # the escape, so the next full window (decisions 5-9, still no progress) starts another at decision 9
    assert [s[0] for s in sampled] == [0, 0, 0, 0, 1, 1, 1, 0, 0, 1, 1, 1]
    assert all(s[1] == 0 for s in sampled)  # the robot making progress keeps its deterministic action
    assert rec.summary() == {"recoveries": 2, "recovery_steps": 6}
    td = TensorDict({"observation": torch.zeros(2, 3), "position": pos, "target": tgt,
                     "steps": torch.zeros(2, 1, dtype=torch.long)}, batch_size=[2])  # fmt: skip
    assert not rec(td)["recovering"].any()  # a new episode forgets the history


def test_rsac_eval_with_recovery_inside_the_shield(tmp_path):
    over = ("policy=random", "eval.shield=true", "eval.recovery=true", "env.max_steps=120", "eval.episodes=8")
    ev = _rsac_eval(tmp_path / "ev", *over, "eval.plots=false")
    row = ev["targets"]["500,500"]
    assert ev["recovery"] is True and row["recoveries"] > 0 and row["recovery_steps"] >= row["recoveries"]
    assert row["shield_decisions"] > 0 and row["collision_rate"] == 0.0


def test_stuck_recovery_leaves_finished_robots_alone():
    """The evaluator keeps stepping robots whose episode ended: a robot resting at its goal is not 'stuck'."""
    from rsac_rl.safety import StuckRecovery

    rec = StuckRecovery(_ModeProbe(), window=3, escape_steps=2)
    rec.bind_env(None)
    pos, tgt = torch.full((2, 2), 100.0), torch.full((2, 2), 400.0)  # neither robot moves
    for t in range(8):
        td = TensorDict({"observation": torch.zeros(2, 3), "position": pos, "target": tgt,
                         "steps": torch.full((2, 1), t), "success": torch.tensor([[True], [False]])},
                        batch_size=[2])  # fmt: skip
        out = rec(td)
        assert not bool(out["recovering"][0]) and float(out["action"][0, 0]) == 0.0
    assert rec.summary()["recoveries"] >= 2  # only robot 1, still in its episode, escapes


class _Fallback(torch.nn.Module):
    """A fallback that proposes (0, 1) and records the rows it was asked about."""

    in_keys, out_keys = ["observation"], ["action"]

    def __init__(self):
        super().__init__()
        self.rows, self.bound = [], None

    def bind_env(self, env):
        self.bound = env

    def forward(self, td):
        self.rows.append(td.batch_size[0])
        td.set("action", torch.tensor([0.0, 1.0]).expand(td.batch_size[0], 2).clone())
        return td


def test_stuck_recovery_hands_stuck_rows_to_the_fallback():
    from rsac_rl.safety import StuckRecovery

    fallback = _Fallback()
    rec = StuckRecovery(_ModeProbe(), window=4, escape_steps=100, fallback=fallback)
    rec.bind_env("env")
    assert fallback.bound == "env"  # bound to the same env as the policy
    pos = torch.tensor([[100.0, 100.0], [0.0, 100.0]])  # robot 0 stuck, robot 1 walks 10 per step
    tgt = torch.full((2, 2), 500.0)
    for t in range(10):
        td = TensorDict({"observation": torch.zeros(2, 3), "position": pos.clone(), "target": tgt,
                         "steps": torch.full((2, 1), t)}, batch_size=[2])  # fmt: skip
        out = rec(td)
        pos[1, 0] += 10.0
        # from decision 3 on (the first full window), robot 0 acts on the fallback's action, never sampled
        assert out["action"][0].tolist() == ([0.0, 1.0] if t >= 3 else [0.0, 0.0])
        assert out["action"][1].tolist() == [0.0, 0.0]
    assert fallback.rows == [1] * 7  # only the stuck row is handed over, once per decision
    assert rec.summary() == {"recoveries": 1, "recovery_steps": 7}


def test_rsac_eval_recovery_by_expert(tmp_path):
    """policy=random wanders; once stuck, the exact planner takes over and reaches the target."""
    over = ("policy=random", "eval.shield=true", "eval.recovery=true", "eval.episodes=4", "eval.plots=false")
    by = {name: _rsac_eval(tmp_path / name, *over, f"eval.recovery_by={name}") for name in ("sample", "expert")}
    row = by["expert"]["targets"]["500,500"]
    assert by["expert"]["recovery_by"] == "expert" and row["recoveries"] >= 4
    assert row["success_rate"] == 1.0 and row["collision_rate"] == 0.0
    assert by["sample"]["targets"]["500,500"]["success_rate"] < 1.0  # a random walk alone does not get there


def test_recovery_by_is_validated(tmp_path):
    p = run_cli("rsac-eval", tmp_path / "bad", "policy=random", "eval.recovery=true", "eval.recovery_by=teleport")
    assert p.returncode != 0 and "eval.recovery_by='teleport' is invalid" in p.stdout + p.stderr


def test_moving_disk_test_matches_dense_sampling_even_when_the_move_is_as_long_as_the_speed():
    """polygon_moves._disk_hit (is |f + t d| < R + s t for some t in [0, 1]?) against 2,001 sampled t, on
    random cases and on moves exactly as long as the obstacles' speed (a ~ 0: the case that once let a 0.3 m fan
    move into a post moving 0.3 m)."""
    from rsac_rl.safety.polygon_moves import _disk_hit

    g = torch.Generator().manual_seed(0)
    n = 20000
    f = (torch.rand(n, 2, generator=g) - 0.5) * 4
    ang = torch.rand(n, generator=g) * 2 * math.pi
    speed = 0.3
    length = torch.where(torch.arange(n) % 2 == 0, torch.full((n,), speed), torch.rand(n, generator=g) * 1.5)
    d = torch.stack([ang.cos(), ang.sin()], -1) * length[:, None]
    radius = 0.2 + torch.rand(n, generator=g)
    ts = torch.linspace(0, 1, 2001)
    gap = (f[:, None] + ts[:, None] * d[:, None]).norm(dim=-1) - (radius[:, None] + speed * ts)  # [n, T]
    truth, clear = gap.amin(-1) < -1e-4, gap.amin(-1) > 1e-4  # leave out the grazing cases
    got = _disk_hit(f[:, 0], f[:, 1], d[:, 0], d[:, 1], radius, speed)
    assert (got[truth]).all() and not (got[clear]).any()
    assert truth.sum() > 1000 and clear.sum() > 1000
