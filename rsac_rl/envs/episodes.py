"""New episodes' first states, drawn many at a time: what :class:`~rsac_rl.envs.field_env.FieldEnv` resets
robots to.

A reset of ``M`` robots used to sample ``M`` fields, starts, targets and lidar readings with ~100 small
tensor ops whatever ``M`` (a few robots finish each step), which cost a batched env about a quarter of its
step. :class:`EpisodePool` draws them for many episodes in one vectorised call and hands out rows in order,
so a reset is a few copies. The episodes come from the env's own generator (which also draws the moving
obstacles' directions) in pool-sized batches, so what a seeded env draws depends on its seed and on its
sequence of steps and resets, as before; robots take the rows in the order they finish (lowest index first).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import torch

from rsac_rl.envs.geometry import inflate, ray_cast_table
from rsac_rl.envs.physics import observation
from rsac_rl.envs.polygon_env import sample_poly_points
from rsac_rl.envs.polygon_physics import poly_lidar
from rsac_rl.envs.sampling import sample_free_points

if TYPE_CHECKING:
    from rsac_rl.envs.field_env import FieldEnv

__all__ = ["EpisodePool", "draw_episodes"]


class EpisodePool:
    """First states of future episodes, ``size`` drawn at a time by ``draw`` (the first batch: as many as
    the first :meth:`take` asks for).

    Args:
        draw: ``draw(m)`` returns ``m`` new episodes as a dict of ``[m, ...]`` tensors (the env's generator).
        size: episodes drawn per refill (a refill keeps the rows not handed out yet, first).
    """

    def __init__(self, draw: Callable[[int], dict[str, torch.Tensor]], size: int) -> None:
        if size < 1:
            raise ValueError(f"size must be >= 1, got {size}")
        self._draw, self.size = draw, size
        self._rows: dict[str, torch.Tensor] | None = None
        self._next = 0

    def clear(self) -> None:
        """Drop the rows drawn so far (after the env is re-seeded)."""
        self._rows, self._next = None, 0

    def state(self) -> dict[str, Any]:
        """The rows drawn and not handed out yet, and the cursor (for a run that resumes mid-episode)."""
        rows = None if self._rows is None else {k: v.clone() for k, v in self._rows.items()}
        return {"rows": rows, "next": self._next}

    def load_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`state` returned."""
        self._rows, self._next = state["rows"], int(state["next"])

    def _available(self) -> int:
        return 0 if self._rows is None else next(iter(self._rows.values())).shape[0] - self._next

    def take(self, m: int) -> dict[str, torch.Tensor]:
        """The next ``m`` episodes, ``[m, ...]`` per key. If fewer are left, ``max(size, m)`` more are drawn
        first — or exactly ``m`` by the first take after construction or :meth:`clear`, so the first reset
        of a (re-)seeded env draws what a reset of ``m`` robots drew without a pool (an evaluation's
        episodes, for one, are the same as before pools)."""
        if m == 0 and self._rows is None:  # nothing to hand out, and the first real take still draws exactly
            return self._draw(0)
        if self._available() < m:
            count = m if self._rows is None else max(self.size, m)
            new = {k: v.contiguous() for k, v in self._draw(count).items()}
            if self._rows is not None:
                new = {k: torch.cat([v[self._next :], new[k]]) for k, v in self._rows.items()}
            self._rows, self._next = new, 0
        start, self._next = self._next, self._next + m
        return {k: v[start : self._next] for k, v in self._rows.items()}  # type: ignore[union-attr]


def draw_episodes(env: FieldEnv, m: int) -> dict[str, torch.Tensor]:
    """``m`` new episodes of ``env``, from its generator: ``position``, ``target`` ``[m, 2]`` (fixed, or free
    points sampled by :func:`~rsac_rl.envs.sampling.sample_free_points`), ``dist`` ``[m]``, ``lidar``
    ``[m, R]`` and, for random or moving fields, ``obstacles`` ``[m, K, 4]`` (and ``layout_seed`` ``[m, 1]``
    for random fields), and the first observation ``observation`` ``[m, 5 + 2R]``."""
    dev, K = env.device, env.num_obstacles
    rows: dict[str, torch.Tensor] = {}
    if env._layout_cache is not None:
        lo, hi = env.layout_seeds
        seeds = torch.randint(lo, hi, (m,), generator=env.rng, device=dev)
        rows["layout_seed"] = seeds.unsqueeze(-1)
        rows["obstacles"] = boxes = env._layout_cache.obstacles(seeds).to(dev)
    else:
        boxes = env.layout.obstacle_tensor().to(dev).reshape(1, K, 4).expand(m, K, 4)  # type: ignore[union-attr]
        if env.dynamic:
            rows["obstacles"] = boxes
    gap = max(env.min_target_distance, 2 * env.goal_radius)

    poly = env._tables.poly

    def free(avoid: torch.Tensor | None) -> torch.Tensor:
        if poly is not None:  # a polygon field (fixed): its own sampler
            return sample_poly_points(env, m, avoid, gap)
        return sample_free_points(boxes, avoid, env._field, env.rng, env.robot_radius, gap, env.edge_target_prob)

    fixed_start, fixed_target = env._start, env._target
    start = (free(None) if fixed_start is None else torch.tensor(fixed_start, device=dev)).expand(m, 2)
    tgt = (free(start) if fixed_target is None else torch.tensor(fixed_target, device=dev)).expand(m, 2)
    rows |= {"position": start, "target": tgt, "dist": (tgt - start).norm(dim=-1)}
    lidar = start.new_zeros(m, 0)
    if env.lidar_rays and poly is not None:
        rows["lidar"] = lidar = poly_lidar(start, None, poly, env._cfg.poly, env.lidar_range)  # type: ignore[arg-type]
    elif env.lidar_rays:
        grown = inflate(boxes, env.robot_radius)
        rows["lidar"] = lidar = ray_cast_table(start, env._tables.rays, grown, env.lidar_range)
    rows["observation"] = observation(start, tgt, lidar, lidar, env._field, env._geom)
    return rows
