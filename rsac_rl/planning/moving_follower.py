"""The polygon expert's path follower among moving obstacles (``obstacle_speed > 0``, module docstring of
:mod:`~rsac_rl.planning.polygon_expert`): a row is planned again on the field translated to where its obstacles
are now when its episode starts, its target changes, it leaves its leg, one of its next ``_AHEAD`` legs enters
an obstacle where it is now, or every ``replan_every`` steps.

:class:`MovingPathFollower` is a mixin of :class:`~rsac_rl.planning.polygon_expert.PolygonExpert`: it reads the
expert's path cache (``_paths`` ``[B]`` of ``[V, 2]`` vertices, ``_k`` ``[B]`` next vertex, ``_wp``,
``_anchor`` ``[B, 2]``, ``_age`` ``[B]`` steps since the last plan) and calls its ``_unplanned``,
``_advance``, ``_plan_row`` and ``_blocked``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from rsac_rl.planning.field_variants import PAD, seg_dist, translated_field

__all__ = ["MovingPathFollower"]

#: Moving obstacles: legs of a kept path checked against the obstacles' current places every step.
_AHEAD = 3


class MovingPathFollower:
    """Re-planning among moving obstacles for a polygon expert (module docstring)."""

    robot_radius: float
    obstacle_speed: float
    replan_every: int
    plan_field: Any
    _paths: list[np.ndarray | None]
    _k: np.ndarray
    _wp: np.ndarray
    _anchor: np.ndarray
    _age: np.ndarray
    _unplanned: Any
    _advance: Any
    _plan_row: Any
    _blocked: Any

    def _legs_blocked(self, rows: np.ndarray, p: np.ndarray, off: torch.Tensor) -> np.ndarray:
        """Of ``rows``, those whose next ``_AHEAD`` legs (from ``p``) enter an obstacle where it is now, grown
        by ``robot_radius + obstacle_speed`` (the shield's test): ``[len(rows)]`` bool."""
        starts, ends, owner = [], [], []
        for n, i in enumerate(rows.tolist()):
            path, k = self._paths[i], int(self._k[i])
            pts = np.concatenate([p[i : i + 1], path[k : k + _AHEAD]])  # type: ignore[index]
            starts.append(pts[:-1])
            ends.append(pts[1:])
            owner += [n] * (len(pts) - 1)
        if not owner:
            return np.zeros(len(rows), dtype=bool)
        s0 = torch.as_tensor(np.concatenate(starts), dtype=torch.float32)
        mv = torch.as_tensor(np.concatenate(ends), dtype=torch.float32) - s0
        own = torch.as_tensor(owner)
        grow = self.robot_radius + self.obstacle_speed
        hit = self._blocked(s0, mv[:, None], off[torch.as_tensor(rows)][own], grow)[:, 0]
        out = np.zeros(len(rows), dtype=bool)
        np.logical_or.at(out, np.asarray(owner), hit.numpy())
        return out

    def _follow_moving(self, p: np.ndarray, t: np.ndarray, new: np.ndarray, off: torch.Tensor) -> None:
        """Moving obstacles: a row is planned again (on the field translated to its obstacles' offsets now)
        when its episode starts, its target changes, it left its leg, its next legs are blocked where the
        obstacles are now, or every ``replan_every`` steps; otherwise it follows its path."""
        first = self._unplanned(p, t, new)
        self._age += 1
        fresh = first | (self._age >= self.replan_every)
        tol = PAD / 2
        self._advance(p, ~fresh, tol)
        fresh |= ~fresh & (seg_dist(p, self._anchor, self._wp) > tol)
        keep = np.flatnonzero(~fresh)
        fresh[keep[self._legs_blocked(keep, p, off)]] = True
        off_np = off.double().numpy()
        for i in np.flatnonzero(fresh).tolist():
            self._plan_row(i, p[i], t[i], translated_field(self.plan_field, off_np[i]))
            self._age[i] = -(i % self.replan_every) if first[i] else 0  # rows' periodic re-plans staggered
