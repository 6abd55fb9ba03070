"""The polygon-field parts of :class:`~rsac_rl.envs.field_env.FieldEnv`: its step tables, fixed-point checks
and the free starts and targets of new episodes (the step itself: :mod:`rsac_rl.envs.polygon_physics`)."""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from typing import TYPE_CHECKING

import torch

from rsac_rl.envs.polygon_geometry import PolyGeometry, PolyTables, poly_tables, uses_polygons
from rsac_rl.envs.polygon_physics import free_points
from rsac_rl.fields import FieldError, check_point

if TYPE_CHECKING:
    from rsac_rl.envs.field_env import FieldEnv

__all__ = ["check_poly_point", "polygon_parts", "sample_poly_points"]

#: Polygon tables built, by (field, rays, step length, speed, radius, moving, device): the same field in many
#: envs (generated-field slots, evaluations, probes) is decomposed once; the tables are never written.
_TABLES: OrderedDict[tuple, tuple[PolyTables, PolyGeometry]] = OrderedDict()
_TABLES_KEPT = 512

#: Candidates per point and round of the rejection sampling (one: most points are free, and each test is
#: a few hundred plane tests), and rounds before giving up.
_CANDIDATES, _ROUNDS = 1, 2000


def polygon_parts(env: FieldEnv) -> tuple[PolyTables | None, PolyGeometry | None]:
    """The env's polygon tables (on its device) and geometry; ``(None, None)`` where the rectangle step applies
    (the paper map, random fields, rectangle layouts: :func:`~rsac_rl.envs.polygon_geometry.uses_polygons`)."""
    field = None if env.layout is None else env.layout.field
    if not uses_polygons(field, env.robot_radius):
        return None, None
    assert field is not None
    key = (field, tuple(env._ray_dirs.cpu().flatten().tolist()), env.step_length, env.obstacle_speed,
           env.robot_radius, env.dynamic, str(env.device))  # fmt: skip
    hit = _TABLES.get(key)
    if hit is None:
        t, g = poly_tables(field, env._ray_dirs.cpu(), env.step_length, env.obstacle_speed, env.robot_radius,
                           env.dynamic)  # fmt: skip
        hit = _TABLES[key] = (PolyTables(*(x.to(env.device) for x in t)), g)
        if len(_TABLES) > _TABLES_KEPT:
            _TABLES.popitem(last=False)
    _TABLES.move_to_end(key)
    return hit


def check_poly_point(env: FieldEnv, pt: tuple[float, float], name: str) -> bool:
    """For a polygon field: raise :class:`~rsac_rl.fields.FieldError` where ``pt`` is outside the field or not
    free for the robot (:func:`rsac_rl.fields.check_point`) and return True; False for other fields."""
    field = None if env.layout is None else env.layout.field
    if not uses_polygons(field, env.robot_radius):
        return False
    assert field is not None
    check_point(field, pt, name, env.robot_radius)
    return True


def check_step_free(env: FieldEnv, points: Sequence[tuple[tuple[float, float] | None, str]]) -> None:
    """For a polygon field: raise :class:`~rsac_rl.fields.FieldError` where a fixed point is free by the exact
    distance (:func:`check_poly_point`) but inside an obstacle as the step grows it (convex pieces' corners
    bevelled: up to ``sqrt(2)`` times the radius), where every step would count as a collision."""
    t, pg = env._tables.poly, env._cfg.poly
    if t is None or pg is None:
        return
    for pt, name in points:
        if pt is not None and not bool(free_points(torch.tensor([pt], dtype=torch.float32), t, pg, env.robot_radius)):
            raise FieldError(
                f"{name}={list(pt)} is within the robot's radius ({env.robot_radius:g}, grown at corners by up to "
                "sqrt(2)) of an obstacle or the boundary as the step tests it: move it a little further away"
            )


def sample_poly_points(env: FieldEnv, m: int, avoid: torch.Tensor | None, min_distance: float) -> torch.Tensor:
    """``m`` free points ``[m, 2]`` of the env's polygon field by rejection sampling from its generator: in the
    field, ``robot_radius + 1`` clear of every obstacle (as the rectangle sampler), at least ``min_distance``
    from their row of ``avoid`` ``[m, 2]`` (None: none).

    Raises:
        RuntimeError: a row found no free point in ``_ROUNDS`` rounds.
    """
    t, pg, dev = env._tables.poly, env._cfg.poly, env.device
    assert t is not None and pg is not None
    out = torch.zeros(m, 2, device=dev)
    todo = torch.ones(m, dtype=torch.bool, device=dev)
    for _ in range(_ROUNDS):
        idx = todo.nonzero().squeeze(-1)
        if idx.numel() == 0:
            return out
        cand = torch.rand(idx.numel(), _CANDIDATES, 2, generator=env.rng, device=dev) * env._field
        ok = torch.stack([free_points(cand[:, c], t, pg, env.robot_radius + 1.0) for c in range(_CANDIDATES)], 1)
        if avoid is not None:
            ok &= (cand - avoid[idx].unsqueeze(1)).norm(dim=-1) >= min_distance
        has = ok.any(-1)
        chosen = cand[torch.arange(idx.numel(), device=dev), ok.float().argmax(-1)]
        out[idx[has]] = chosen[has]
        todo[idx[has]] = False
    raise RuntimeError(f"could not sample a free start/target point in {env.layout.name} in {_ROUNDS} rounds")  # type: ignore[union-attr]
