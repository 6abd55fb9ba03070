"""Generated real fields per episode (rsac_rl.envs.field_slots.GeneratedFieldEnv) and their expert."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

from rsac_rl.envs import FieldEnv, load_layout
from rsac_rl.envs.field_slots import GeneratedFieldEnv
from rsac_rl.fields.generators import generated_field, parse_generated
from rsac_rl.planning.expert import make_expert
from rsac_rl.planning.polygon_expert import PolygonExpert
from rsac_rl.safety.shield import SafetyShield

METRES = dict(robot_radius=0.5, step_length=1.0, goal_radius=1.0, lidar_range=20.0, min_target_distance=10.0)


def _env(n: int = 6, slots: int = 3, lifetime: int = 0, gen: str = "fields", **kw) -> FieldEnv:
    spec = dict(generator=gen, num_obstacles=320, field_slots=slots, slot_lifetime=lifetime)
    args = dict(layout="random", random_layout=spec, layout_seeds=[0, 1000], start="random", target="random")
    return FieldEnv(num_envs=n, **{**args, **METRES, **kw})


def _actions(n: int, seed: int) -> torch.Tensor:
    return torch.rand(n, 2, generator=torch.Generator().manual_seed(seed)) * 2 - 1


def test_generated_env_specs_slots_and_free_starts():
    env = _env(7, 3)
    assert isinstance(env, GeneratedFieldEnv)
    assert env.slot_bounds == [(0, 3), (3, 5), (5, 7)]  # robots split evenly, the first slots one more
    check_env_specs(env)
    td = env.reset()
    assert td["obstacles"].shape == (7, 320, 4) and td["observation"].shape == (7, 37)
    seeds = td["layout_seed"].squeeze(-1).tolist()
    for f, (a, b) in enumerate(env.slot_bounds):
        assert seeds[a:b] == [env.slot_seeds[f]] * (b - a)
        field = generated_field("fields", env.slot_seeds[f])
        assert field.contains(td["position"][a:b].double().numpy(), 0.5).all()
        assert field.contains(td["target"][a:b].double().numpy(), 0.5).all()


def test_a_slot_steps_exactly_as_a_fieldenv_of_its_field():
    """The slot is the plain polygon FieldEnv of its field: same outputs for the same actions and state."""
    env = _env(4, 2)
    td = env.reset()
    a, b = env.slot_bounds[1]
    ref = FieldEnv(num_envs=b - a, layout=generated_field("fields", env.slot_seeds[1]), start="random", target="random",
                   seed=123, **METRES)  # fmt: skip
    ref.load_rollout_state(env._slots[1].rollout_state())
    for t in range(12):
        td["action"] = act = _actions(4, t)
        out = env.step(td)["next"]
        r = ref._advance(act[a:b])
        for key in ("observation", "reward", "position", "done", "obstacles"):
            got = out[key][a:b] if key != "obstacles" else out[key][a:b, : ref.num_obstacles]
            assert torch.equal(got, r[key]), (t, key)
        assert not out["obstacles"][:, ref.num_obstacles :][a:b].any()  # padding rows are zeros
        if out["done"].any():
            break
        td = out.clone()


def test_one_robot_per_slot_gets_a_new_field_every_episode():
    env = _env(3, 3, max_steps=2)
    td = env.reset()
    first = td["layout_seed"].squeeze(-1).tolist()
    td["action"] = torch.zeros(3, 2)
    _, td = env.step_and_maybe_reset(td)
    td["action"] = torch.zeros(3, 2)
    out, td = env.step_and_maybe_reset(td)
    assert out["next", "truncated"].all()  # max_steps=2
    second = td["layout_seed"].squeeze(-1).tolist()
    assert all(s != f for s, f in zip(second, first, strict=True))
    for r, s in enumerate(second):
        assert generated_field("fields", s).contains(td["position"][r : r + 1].double().numpy(), 0.5).all()


def test_slot_lifetime_truncates_the_slot_and_draws_a_new_field():
    env = _env(4, 2, lifetime=3)
    td = env.reset()
    first = list(env.slot_seeds)
    for t in range(3):
        td["action"] = torch.zeros(4, 2)
        out, td = env.step_and_maybe_reset(td)
        if t < 2:
            assert not out["next", "done"].any()
    assert out["next", "done"].all() and out["next", "truncated"].all() and not out["next", "terminated"].any()
    assert all(s != f for s, f in zip(env.slot_seeds, first, strict=True))
    assert (td["layout_seed"].squeeze(-1) == torch.tensor([env.slot_seeds[0]] * 2 + [env.slot_seeds[1]] * 2)).all()


def test_rollout_state_round_trip_continues_bit_for_bit():
    env = _env(4, 2, lifetime=5)
    td = env.reset()
    for t in range(3):
        td["action"] = _actions(4, t)
        _, td = env.step_and_maybe_reset(td)
    saved, carrier = env.rollout_state(), td.clone()
    ref = []
    for t in range(3, 9):
        td["action"] = _actions(4, t)
        out, td = env.step_and_maybe_reset(td)
        ref.append(out["next", "observation"].clone())
    env2 = _env(4, 2, lifetime=5)
    env2.reset()
    env2.load_rollout_state(saved)
    td = carrier
    for i, t in enumerate(range(3, 9)):
        td["action"] = _actions(4, t)
        out, td = env2.step_and_maybe_reset(td)
        assert torch.equal(out["next", "observation"], ref[i]), t


def test_slot_expert_labels_each_row_with_its_fields_expert_and_never_collides():
    env = _env(8, 2, gen="polygons", max_steps=200)
    expert = make_expert("exact", env, clearance=1.0, noise=0.3, seed=0)
    td = env.reset()
    # the labels of the rows of slot 1 are those of that field's own polygon expert
    a, b = env.slot_bounds[1]
    own = PolygonExpert.for_env(env._slots[1], clearance=1.0, circle_sides=16)
    sub = td[a:b].select("position", "target", "obstacles", "steps").clone()
    sub["obstacles"] = sub["obstacles"][:, : env._slots[1].num_obstacles]
    expert(td)
    assert torch.equal(td["expert_action"][a:b], own(sub)["expert_action"])
    collisions = successes = 0
    for _ in range(150):
        expert(td)
        out, td = env.step_and_maybe_reset(td)
        collisions += int(out["next", "collision"].sum())
        successes += int(out["next", "success"].sum())
    assert collisions == 0 and successes >= 5  # paths of up to ~300 m at 1 m per step: a few arrive in 150


def test_generated_names_and_unsupported_uses():
    assert parse_generated("orchard:12") == ("orchard", 12)
    assert parse_generated("orchard") is None and parse_generated("conf/fields/a.geojson") is None
    assert parse_generated("meadow:3") is None and parse_generated("farmyard:x") is None
    lay = load_layout("farmyard:4")
    assert lay.field == generated_field("farmyard", 4) and lay.name == "farmyard:4"
    assert generated_field("fields", 4) == generated_field("orchard", 4)  # kind KINDS[4 % 3]
    with pytest.raises(ValueError, match="compile"):
        _env(2, 1, compile=True)
    with pytest.raises(ValueError, match="random on generated fields"):
        _env(2, 1, start=[1.0, 1.0])
    with pytest.raises(ValueError, match="one field per env"):
        SafetyShield(lambda td: td).bind_env(_env(2, 1))
    np.testing.assert_equal(_env(2, 1).describe()["layout"], "random:fields")


def test_expert_slot_lifetime_puts_more_fields_in_the_demos_and_is_checked():
    """``expert.slot_lifetime``: the demonstrations' env replaces its slots' fields that often (the RL env keeps
    its own), and the demos record each step's field (``layout_seed``). 2 slots, 7 steps: 3 fields each."""
    from fixtures.configs import compose_config

    from rsac_rl.config_checks import validate
    from rsac_rl.configs import ConfigError, demo_env_kwargs, env_kwargs
    from rsac_rl.data.expert_dataset import collect_expert_data

    cfg = compose_config("+experiment=generalist_fields", "env.random_layout.field_slots=2", "expert.slot_lifetime=3")
    validate(cfg)
    assert env_kwargs(cfg.env)["random_layout"]["slot_lifetime"] == 200  # the RL env's own
    counts = []
    for kw in (env_kwargs(cfg.env), demo_env_kwargs(cfg.env, cfg.expert)):
        data = collect_expert_data(kw, frames=4 * 7, num_envs=4, clearance=1.0, seed=1, progress=False)
        assert data["layout_seed"].shape == (4, 7, 1)
        counts.append(data["layout_seed"].unique().numel())
        assert (data["layout_seed"][:2] != data["layout_seed"][2:]).all()  # each slot its own field
    assert counts == [2, 2 * 3]  # steps 0-2, 3-5, 6: three fields per slot
    with pytest.raises(ConfigError, match="expert.slot_lifetime"):
        validate(compose_config("expert.slot_lifetime=50"))  # the paper map has no slots
