"""What a polygon expert's continuous label steps to along its path (``expert.label``, issue #28).

``waypoint``: a step to the next path vertex, shorter within a step of it, so labels shrink to zero before
every corner (round an orchard tree's 16-gon, 0.48 m legs, a tenth of them were under half a step), and a
policy imitating them slows down there. ``along_path``: the chord to the point one step further along the path,
past its vertices; a chord that cuts a corner into an obstacle (paths grazing a grown tree) tries shorter arcs,
then keeps the waypoint label. A robot that followed such a chord is on a later leg than its waypoint's: the
path follower (:meth:`AlongPathLabels._advance`) moves it on instead of reconnecting it.

:class:`AlongPathLabels` is a mixin of :class:`~rsac_rl.planning.polygon_expert.PolygonExpert`: it reads the
expert's path cache (``_paths`` ``[B]`` of ``[V, 2]`` vertices ending at the target, ``_k`` ``[B]`` next vertex,
``_wp``, ``_anchor`` ``[B, 2]``) and calls its ``_set_k`` and ``_blocked``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from rsac_rl.planning.field_variants import seg_dist

__all__ = ["LABELS", "AlongPathLabels"]

#: ``expert.label``: what a continuous label steps to.
LABELS = ("waypoint", "along_path")
#: ``along_path``: vertices a robot may pass in one step (short legs about a tree's polygon).
_PASSED = 8
#: ``along_path``: the arc lengths (in steps) a label tries, longest first, before the waypoint's.
_ALONG = (1.0, 0.7, 0.4)


class AlongPathLabels:
    """The path follower's vertex advance and the ``along_path`` label of a polygon expert (module docstring)."""

    label: str
    step_length: float
    robot_radius: float
    obstacle_speed: float
    _paths: list[np.ndarray | None]
    _k: np.ndarray
    _wp: np.ndarray
    _anchor: np.ndarray
    _set_k: Any
    _blocked: Any

    def _advance(self, p: np.ndarray, rows: np.ndarray, tol: float) -> None:
        """Rows ``rows`` (``[B]`` bool) at their waypoint head for the next one; with ``along_path`` labels
        (which cut corners) so do rows off their leg but on the one after it, up to ``_PASSED`` vertices a step."""
        for _ in range(_PASSED if self.label == "along_path" else 1):
            todo = rows & (np.linalg.norm(p - self._wp, axis=-1) <= tol)
            if self.label == "along_path":
                todo |= rows & (seg_dist(p, self._anchor, self._wp) > tol)
            moved = False
            for i in np.flatnonzero(todo).tolist():
                path, k = self._paths[i], int(self._k[i])
                if path is None or k >= len(path) - 1:
                    continue
                at_wp = np.linalg.norm(p[i] - self._wp[i]) <= tol
                if at_wp or seg_dist(p[i : i + 1], path[k : k + 1], path[k + 1 : k + 2])[0] <= tol:
                    self._set_k(i, k + 1, self._wp[i].copy())
                    moved = True
            if not moved:
                return

    def _along_path(
        self, p: np.ndarray, held: np.ndarray, offset: torch.Tensor, off: torch.Tensor | None
    ) -> torch.Tensor:
        """``expert.label=along_path``: each held row's offset ``[B, 2]`` to the point one ``step_length``
        along its path from ``p``, through the next waypoints (the path ends at the target). The chord cuts
        a corner by at most half a step into the planned clearance; one that could enter an obstacle (paths
        that graze a grown tree) tries the points ``_ALONG`` steps along instead, then keeps the waypoint
        ``offset``.
        """
        moves = torch.as_tensor(
            self._carrots(p, held, [f * self.step_length for f in _ALONG]) - p[:, None], dtype=torch.float32
        )  # [B, M, 2] fmt: skip
        grow, speed = self.robot_radius + 1e-3, self.obstacle_speed if off is not None else 0.0
        bad = self._blocked(torch.as_tensor(p, dtype=torch.float32), moves, off, grow, speed)  # [B, M]
        bad |= ~torch.as_tensor(held)[:, None]
        pick = torch.where(bad.all(-1), len(_ALONG), (~bad).int().argmax(-1))
        cand = torch.cat([moves, offset[:, None]], 1)
        return cand[torch.arange(len(p)), pick]

    def _carrots(self, p: np.ndarray, held: np.ndarray, arcs: list[float]) -> np.ndarray:
        """The points ``[B, M, 2]`` ``arcs[m]`` along each held row's path from ``p`` (each no shorter than the
        step to its waypoint; past the path's end, the target, that end): one walk of each path for all arcs.
        Rows without a path: ``p``."""
        out = np.repeat(p[:, None], len(arcs), 1)
        for i in np.flatnonzero(held).tolist():
            path = self._paths[i]
            assert path is not None
            pts = np.concatenate([p[i : i + 1], path[int(self._k[i]) :]])
            legs = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            ends = np.cumsum(legs)
            for m, arc in enumerate(arcs):
                s = max(arc, min(float(legs[0]), self.step_length))
                j = int(np.searchsorted(ends, s))  # the first leg that ends at or past s
                if j == len(legs):
                    out[i, m] = pts[-1]
                elif legs[j] > 0:
                    out[i, m] = pts[j] + (pts[j + 1] - pts[j]) * ((s - (ends[j] - legs[j])) / legs[j])
        return out
