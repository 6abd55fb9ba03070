"""The safety shield on steering robots (unicycle, ackermann; :mod:`rsac_rl.safety.arc_moves`): its replay of
an arc is the env's, a shielded random policy never collides among moving obstacles (paper map, a polygon
field; with acceleration limits; under pose and heading noise within the bound), the braking horizon
is what keeps an accelerating robot safe, and the bound is what keeps a noisy one safe."""

from __future__ import annotations

import math

import pytest
import torch

from rsac_rl.envs import FieldEnv, Layout
from rsac_rl.evaluation.policies import UniformRandomPolicy
from rsac_rl.fields import Field
from rsac_rl.safety import SafetyShield

L_SHAPE = ((20, 20), (40, 20), (40, 28), (28, 28), (28, 40), (20, 40))
L_FIELD = Field(((0, 0), (60, 0), (60, 60), (0, 60)), polygons=(L_SHAPE,), name="L")
#: a polygon field whose pieces' bevels stay inside their bounding boxes grown by the radius (a rectangle, a
#: diamond, a bar); the L field: see test_a_standing_robot_is_never_hit_on_a_polygon_field
P_FIELD = Field(((0, 0), (60, 0), (60, 60), (0, 60)),
                polygons=(((20, 20), (40, 20), (40, 28), (20, 28)), ((45, 38), (52, 45), (45, 52), (38, 45)),
                          ((10, 34), (17, 34), (17, 52), (10, 52))), name="P")  # fmt: skip
#: env kwargs per field: the paper map (rectangles, 1000 x 1000) and the L field (polygons, 60 x 60)
FIELDS = {
    "paper": dict(layout="paper", obstacle_speed=2.0, robot_radius=2.0),
    "P": dict(layout=P_FIELD, obstacle_speed=0.5, robot_radius=0.5, step_length=2.0, min_target_distance=5.0),
}
LIMITS = {"unicycle": {"w_accel": 0.2}, "ackermann": {"steer_rate": 0.1}}


def _env(field: str, kind: str, accel: float = 0.0, noise: dict | None = None, n: int = 24, seed: int = 1):
    robot = {"kinematics": kind, "accel": accel, **(LIMITS[kind] if accel else {})}
    return FieldEnv(num_envs=n, dynamic=True, start="random", target="random", max_steps=60, robot=robot,
                    noise=noise, lidar_rays=0, seed=seed, **FIELDS[field])  # fmt: skip


def _rollout(env: FieldEnv, policy, steps: int, estimate=None) -> dict[str, int]:  # noqa: ANN001
    """Collisions, interventions and unresolved decisions of ``policy`` over ``steps`` steps (episodes restart);
    ``estimate(td)`` sets the pose the shield plans from."""
    policy.bind_env(env)
    td = env.reset()
    n = {"collisions": 0, "interventions": 0, "unresolved": 0}
    for _ in range(steps):
        if estimate is not None:
            estimate(td)
        out, td = env.step_and_maybe_reset(policy(td))
        n["collisions"] += int(out["next", "collision"].sum())
        if "shield_intervention" in out.keys():
            n["interventions"] += int(out["shield_intervention"].sum())
            n["unresolved"] += int(out["shield_unresolved"].sum())
    return n


# ----------------------------------------------------------------------------------- the replay is the env's
@pytest.mark.parametrize("field", ["paper", "P"])
@pytest.mark.parametrize("kind", ["unicycle", "ackermann"])
def test_the_replayed_arc_ends_where_the_env_puts_the_robot(field: str, kind: str):
    """:meth:`ArcFan.chords` of the first step sums to the env's move (robots start anywhere, many at a wall,
    with random velocities and actions); a step that would leave the field the env cancels: the robot stays."""
    env = FieldEnv(num_envs=256, start="random", target="random", robot={"kinematics": kind, "accel": 1.0},
                   lidar_rays=0, seed=4, **FIELDS[field])  # fmt: skip
    shield = SafetyShield(UniformRandomPolicy(seed=1))
    shield.bind_env(env)
    fan = shield._arc
    g = torch.Generator().manual_seed(2)
    td = env.reset()
    w, h = _size(field)
    pos = torch.rand(256, 2, generator=g) * torch.tensor([w, h])
    pos[::2, 0] = torch.where(torch.rand(128, generator=g) < 0.5, 0.3, w - 0.3)  # at a wall
    vel = (torch.rand(256, 2, generator=g) * 2 - 1) * torch.tensor([fan.kin.v_max, fan.kin.turn_max])
    env._s = {**env._s, "position": pos, "velocity": vel}  # the env's state: the step reads it
    action = torch.rand(256, 2, generator=g) * 2 - 1
    chords = fan.chords(pos, td["heading"][:, 0], vel, action)
    end = pos + chords.disp[:, : fan.kin.substeps].sum(1)
    out = env.step(td.set("action", action))["next"]
    free = ~(out["success"] | out["collision"]).reshape(-1)
    stayed = free & (out["position"] == pos).all(-1) & (out["velocity"][:, 0] == 0) & ((end - pos).norm(dim=-1) > 1e-3)
    assert free.sum() > 200 and bool(out["out_of_field"].any()) and bool(stayed.any())
    assert bool(out["out_of_field"][stayed].all())  # cancelled at the boundary, not elsewhere
    moved = free & ~stayed
    torch.testing.assert_close(out["position"][moved], end[moved], atol=1e-4, rtol=0)


def _size(field: str) -> tuple[float, float]:
    return (1000.0, 1000.0) if field == "paper" else (60.0, 60.0)


# ------------------------------------------------------------------------- a random policy never collides
@pytest.mark.parametrize(
    ("field", "kind", "accel"),
    [
        ("paper", "unicycle", 0.0),
        ("paper", "ackermann", 0.0),
        ("P", "unicycle", 0.0),
        ("P", "ackermann", 0.0),
        ("paper", "unicycle", 0.5),
        ("P", "ackermann", 0.4),
    ],  # fmt: skip
)
def test_a_shielded_random_steering_robot_never_collides(field: str, kind: str, accel: float):
    plain = _rollout(_env(field, kind, accel), UniformRandomPolicy(seed=0), 60)
    shielded = _rollout(_env(field, kind, accel), SafetyShield(UniformRandomPolicy(seed=0)), 60)
    assert plain["collisions"] >= 3  # the same robots without the shield do collide
    assert shielded["collisions"] == 0 and shielded["interventions"] > 0


@pytest.mark.parametrize(("field", "accel"), [("paper", 0.0), ("paper", 0.5), ("P", 0.4)])
def test_under_pose_and_heading_noise_the_shield_plans_from_what_the_robot_sees(field: str, accel: float):
    """The shield decodes the noisy pose from the observation (the TensorDict's is the true one) and grows the
    obstacles by the error's bound: no collision."""
    noise = {"pose_std": 0.5 if field == "paper" else 0.05, "heading_std": 0.05}
    plain = _rollout(_env(field, "unicycle", accel, noise), UniformRandomPolicy(seed=0), 60)
    shielded = _rollout(_env(field, "unicycle", accel, noise), SafetyShield(UniformRandomPolicy(seed=0)), 60)
    assert plain["collisions"] >= 3 and shielded["collisions"] == 0 and shielded["interventions"] > 0


def _noisy_estimate(pos_err: float, heading_err: float, seed: int):  # noqa: ANN202
    """An ``estimate(td)`` that writes ``estimated_position`` / ``estimated_heading``: the true pose off by
    exactly ``pos_err`` in a random direction and by ``+-heading_err``."""
    g = torch.Generator().manual_seed(seed)

    def estimate(td) -> None:  # noqa: ANN001
        n = td.batch_size[0]
        ang = torch.rand(n, generator=g) * 2 * math.pi
        off = torch.stack([ang.cos(), ang.sin()], -1) * pos_err
        sign = torch.where(torch.rand(n, 1, generator=g) < 0.5, -1.0, 1.0)
        td.set("estimated_position", td["position"] + off)
        td.set("estimated_heading", td["heading"] + sign * heading_err)

    return estimate


def test_errors_at_the_bound_are_safe_and_errors_beyond_it_are_not():
    """Given pose estimates off by exactly the bound of ``pose_std = 2``, ``heading_std = 0.1`` (3 sigma),
    no shielded robot collides; estimates off by 6x that (beyond the bound it was told) do collide."""
    from rsac_rl.envs.noise import make_noise, pose_bound

    noise = {"pose_std": 2.0, "heading_std": 0.1}
    bound = pose_bound(make_noise(noise))
    at = _rollout(_env("paper", "unicycle", 0.5, noise, n=32), SafetyShield(UniformRandomPolicy(seed=0)), 80,
                  _noisy_estimate(bound, 0.3, 5))  # fmt: skip
    beyond = _rollout(_env("paper", "unicycle", 0.5, noise, n=32), SafetyShield(UniformRandomPolicy(seed=0)), 80,
                      _noisy_estimate(6 * bound, 1.8, 5))  # fmt: skip
    assert at["collisions"] == 0 and at["interventions"] > 0
    assert beyond["collisions"] > 0


# ------------------------------------------------------------------------------- the braking horizon matters
class _Straight(torch.nn.Module):
    """Full speed straight ahead, always."""

    in_keys, out_keys = ["observation"], ["action"]

    def bind_env(self, env: FieldEnv) -> None:
        self.env = env

    def forward(self, td):
        td.set("action", torch.tensor([1.0, 0.0]).expand(td.batch_size[0], 2).clone())
        return td


def test_without_the_braking_horizon_an_accelerating_robot_crashes():
    """A car (accel 0.25 per step, min turning radius 20) drives at a wall 130 ahead that spans the field.
    Testing one step only, the shield lets it reach full speed, then no move of the next step is safe and
    braking is too late; with the horizon it brakes in time and stops."""
    wall = Layout(200.0, 200.0, ((150.0, 0.0, 10.0, 200.0),), name="wall")
    robot = {"kinematics": "ackermann", "accel": 0.25, "min_turn_radius": 20.0, "steer_rate": 0.05,
             "start_heading": 0.0}  # fmt: skip

    def run(horizon: bool) -> tuple[int, float]:
        env = FieldEnv(num_envs=1, layout=wall, start=(20.0, 100.0), target=(100.0, 190.0), robot=robot,
                       lidar_rays=0, max_steps=200)  # fmt: skip
        shield = SafetyShield(_Straight(), brake_horizon=horizon)
        shield.bind_env(env)
        td, crashed = env.reset(), 0
        for _ in range(80):
            td = env.step(shield(td))["next"]
            crashed += int(td["collision"].sum())
            if crashed:
                break
        return crashed, float(td["position"][0, 0])

    assert run(horizon=False)[0] == 1
    crashed, x = run(horizon=True)
    assert crashed == 0 and x > 100.0  # it did drive most of the way, and stopped before the wall


def test_a_standing_robot_is_never_hit_on_a_polygon_field():
    """What the shield's "a standing robot is safe" needs of the env. Robots stand 0.535 from the L's corner
    (radius 0.52: clear); the L moves 0.1 per step. The L's pieces are cut along the diagonal (20, 20)-(28, 28),
    and grown by the radius with one bevel at that corner they reach 0.04 left of x = 20 - 0.52: the env cancels
    a move whose bounding box grown by sqrt(2) radii covers the robot (by the radius alone, 82 of 256 were hit)."""
    env = FieldEnv(num_envs=256, layout=L_FIELD, dynamic=True, obstacle_speed=0.1, robot_radius=0.52,
                   start=(19.374, 20.1), target=(5.0, 50.0), lidar_rays=0, seed=0)  # fmt: skip
    td = env.reset()
    out = env.step(td.set("action", torch.zeros(256, 2)))["next"]
    assert torch.equal(out["position"], td["position"])
    assert int(out["collision"].sum()) == 0
