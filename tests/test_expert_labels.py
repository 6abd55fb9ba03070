"""What the polygon expert's continuous label steps to (``expert.label``) and how much margin its paths keep
(``expert.fallback_clearances``), issue #28.

``waypoint`` labels shrink to zero within a step of each path vertex (a policy that imitates them slows
down before every corner); ``along_path`` labels are the chord to the point one step further along the
path, checked here by hand on a corner. Both are a full step next to the goal (the path ends at the
target). The margin ladder keeps a path through a corridor too narrow for ``clearance`` as far from the
walls as the corridor allows.
"""

from __future__ import annotations

import numpy as np
import pytest
import shapely
import torch
from tensordict import TensorDict

from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.fields import Field
from rsac_rl.planning.expert import EnvBoundExpert, make_expert

METRES = dict(robot_radius=0.5, step_length=1.0, goal_radius=1.0, lidar_rays=0, min_target_distance=1.0)
SQUARE = ((0.0, 0.0), (40.0, 0.0), (40.0, 40.0), (0.0, 40.0))
#: A 20 x 20 m block in the middle of the square.
BLOCK = Field(SQUARE, rectangles=((10.0, 10.0, 20.0, 20.0),), name="block")
#: Two blocks leaving a 2 m corridor (y in [9, 11]) between x = 15 and x = 25.
CORRIDOR = Field(((0.0, 0.0), (40.0, 0.0), (40.0, 20.0), (0.0, 20.0)),
                 rectangles=((15.0, 0.0, 10.0, 9.0), (15.0, 11.0, 10.0, 9.0)), name="corridor")  # fmt: skip


def _state(pos: tuple[float, float], target: tuple[float, float], env: FieldEnv) -> TensorDict:
    td = env.reset()
    td.set("position", torch.tensor([pos], dtype=torch.float32))
    td.set("target", torch.tensor([target], dtype=torch.float32))
    td.set("steps", torch.ones(1, 1, dtype=torch.int64))
    return td


def _env(field: Field) -> FieldEnv:
    return FieldEnv(num_envs=1, layout=field, start="random", target="random", **METRES)


@pytest.mark.parametrize("label", ["waypoint", "along_path"])
def test_the_label_next_to_the_goal_is_a_full_step(label: str) -> None:
    """1.3 m from the target (goal radius 1 m, 1 m steps): a full step towards it (the env stops the robot
    where the step enters the goal disk), never a shrinking one."""
    env = _env(Field(SQUARE, name="open"))
    expert = make_expert("exact", env, label=label)
    got = expert(_state((20.0, 20.0), (21.3, 20.7), env))["expert_action"][0]
    want = torch.tensor([1.3, 0.7]) / torch.tensor([1.3, 0.7]).norm()
    assert torch.allclose(got, want, atol=1e-4), got


def test_the_along_path_label_cuts_a_corner_by_hand() -> None:
    """0.3 m before the path's corner: the waypoint label is the 0.3 m to the corner, the along-path label
    the chord to 0.7 m past it on the next leg."""
    env = _env(BLOCK)
    start, target = (5.0, 20.0), (35.0, 35.0)
    experts = {lab: make_expert("exact", env, clearance=1.0, label=lab) for lab in ("waypoint", "along_path")}
    for e in experts.values():
        e(_state(start, target, env))  # plans and keeps the path
    path = experts["waypoint"]._paths[0]
    assert np.allclose(path, experts["along_path"]._paths[0])
    c1, c2 = path[1], path[2]
    u1, u2 = (c1 - path[0]) / np.linalg.norm(c1 - path[0]), (c2 - c1) / np.linalg.norm(c2 - c1)
    assert np.linalg.norm(c2 - c1) > 1.0 and abs(float(u1 @ u2)) < 0.9  # a real corner, a long next leg
    p = c1 - 0.3 * u1
    got = {lab: e(_state(tuple(p), target, env))["expert_action"][0].double().numpy() for lab, e in experts.items()}
    assert np.allclose(got["waypoint"], 0.3 * u1, atol=1e-4), got
    assert np.allclose(got["along_path"], c1 + 0.7 * u2 - p, atol=1e-4), got
    assert 0.7 < np.linalg.norm(got["along_path"]) <= 1.0


def test_along_path_labels_reach_every_target_no_longer() -> None:
    """The expert acting on its along-path labels reaches every target without a collision, on paths no
    longer than the waypoint labels' (the chords cut corners), within 3 % of the exact optimum."""
    kw = dict(layout=BLOCK, max_steps=300, **METRES)
    rows = {}
    for lab in ("waypoint", "along_path"):
        res = evaluate(
            EnvBoundExpert("exact", label=lab), kw, targets=["random"], episodes=24, seed=5, keep_rollouts=True
        )
        rows[lab] = res["rollouts"]["random"]
        assert bool(rows[lab]["success"].all()) and not bool(rows[lab]["collision"].any()), lab
    ratio = rows["along_path"]["path_length"] / rows["along_path"]["optimal_path_length"]
    assert float(ratio.max()) <= 1.03, ratio
    assert bool((rows["along_path"]["path_length"] <= rows["waypoint"]["path_length"] + 1e-3).all())


@pytest.mark.parametrize("ladder, lo, hi", [((), 0.51 - 1e-6, 0.75), ((0.25,), 0.76 - 1e-6, 1.0)])
def test_the_margin_ladder_keeps_room_in_a_corridor(ladder: tuple[float, ...], lo: float, hi: float) -> None:
    """A 2 m corridor has no room for a 0.5 m robot with 1 m clearance: without a ladder the path grazes
    the walls (0.51 m from a corner, the planner's 1 cm pad); with 0.25 m on the ladder it keeps 0.76 m (the
    corridor's half-width is 1 m)."""
    env = _env(CORRIDOR)
    expert = make_expert("exact", env, clearance=1.0, fallback_clearances=ladder)
    expert(_state((5.0, 3.0), (35.0, 17.0), env))
    path = shapely.LineString(expert._paths[0])
    walls = shapely.union_all([shapely.box(x, y, x + w, y + h) for x, y, w, h in CORRIDOR.rectangles])
    assert lo <= path.distance(walls) <= hi, path.distance(walls)


def test_the_new_labels_need_a_polygon_field() -> None:
    with pytest.raises(ValueError, match="polygon field"):
        make_expert("exact", FieldEnv(num_envs=1), label="along_path")
    with pytest.raises(ValueError, match="bug expert"):
        make_expert("bug", FieldEnv(num_envs=1), fallback_clearances=(0.5,))
