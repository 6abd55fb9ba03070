"""A steering robot's observation and command in numpy (no torch): what ``FieldEnv`` computes for
``env.robot.kinematics=unicycle|ackermann`` (``rsac_rl.envs.robot_step.ego_observation`` and
``rsac_rl.envs.kinematics.commands``), in float32 with the same operations in the same order.

``kinematics`` is the mapping an exported file records (``constants["kinematics"]``, :data:`KINEMATICS_KEYS`):
``kind`` (``unicycle`` | ``ackermann``), ``v_min``, ``v_max`` (speed, field units per step), ``turn_max``
(unicycle: the largest turn rate ``w_max``, rad/step; ackermann: the largest steering angle ``max_steer``),
``accel`` (the largest speed change per step; 0: none), ``turn_rate`` (the largest change of ``w`` or of the
steering angle per step; 0: none) and ``wheelbase`` (ackermann: ``min_turn_radius * tan(max_steer)``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["KINEMATICS_KEYS", "command", "ego_observation", "heading_change", "speed_max"]

#: The keys of an exported steering robot's ``constants["kinematics"]``.
KINEMATICS_KEYS = ("kind", "v_min", "v_max", "turn_max", "accel", "turn_rate", "wheelbase")


def speed_max(kinematics: Mapping[str, Any]) -> float:
    """The largest ``|v|`` (field units per step): what the observation divides the speed by."""
    return max(abs(float(kinematics["v_min"])), abs(float(kinematics["v_max"])))


def _rows(x: Any, width: int) -> np.ndarray:
    """``x`` as float32 ``[N, width]`` (one robot's ``[width]`` as ``[1, width]``)."""
    return np.asarray(x, dtype=np.float32).reshape(-1, width)


def ego_observation(
    position: Any,
    heading: Any,
    target: Any,
    velocity: Any | None,
    lidar: Any,
    prev_lidar: Any | None = None,
    *,
    width: float,
    height: float,
    lidar_range: float,
    step_length: float,
    kinematics: Mapping[str, Any],
) -> np.ndarray:
    """A steering robot's observation ``[N, 9 + 2R]`` float32, exactly as ``FieldEnv`` builds it.

    From ``position`` ``[N, 2]``, ``heading`` ``[N]`` (or ``[N, 1]``; radians), ``target`` ``[N, 2]``,
    ``velocity`` ``[N, 2]`` (the last command ``(v, w)`` or ``(v, steering angle)``; None: at rest), ``lidar``
    ``[N, R]`` (ray ``k`` at ``heading + 2 pi k / R``) and ``prev_lidar`` (the step before; None: the same, as
    at an episode's start); one robot's unbatched values give ``[1, 9 + 2R]``. Columns: position scaled to
    ``[-1, 1]`` (2), ``cos, sin`` of the heading (2), the vector to the target in the robot's frame (x ahead,
    y to the left) and its length, over the field's longer side (3), speed over the top speed and turn over
    its limit (2), lidar over ``lidar_range`` (R) and its change over ``2 * step_length`` clipped to
    ``[-1, 1]`` (R)."""
    pos, tgt = _rows(position, 2), _rows(target, 2)
    n = pos.shape[0]
    h = np.asarray(heading, dtype=np.float32).reshape(n)
    vel = np.zeros((n, 2), np.float32) if velocity is None else _rows(velocity, 2)
    lid = np.asarray(lidar, dtype=np.float32).reshape(n, -1)
    ranges = np.minimum(lid, np.float32(lidar_range))
    prev = ranges if prev_lidar is None else np.minimum(_rows(prev_lidar, lid.shape[1]), np.float32(lidar_range))
    c, s = np.cos(h), np.sin(h)
    rel = (tgt - pos) / np.float32(max(width, height))
    ahead = rel[:, 0] * c + rel[:, 1] * s
    left = rel[:, 1] * c - rel[:, 0] * s
    field = np.array([width, height], dtype=np.float32)
    parts = [
        pos / field * 2 - 1,
        np.stack([c, s, ahead, left], -1),
        np.linalg.norm(rel, axis=-1, keepdims=True),
        vel[:, :1] / np.float32(speed_max(kinematics)),
        vel[:, 1:] / np.float32(kinematics["turn_max"]),
        ranges / np.float32(lidar_range),
        np.clip((ranges - prev) / np.float32(2 * step_length), -1, 1),
    ]
    return np.concatenate(parts, axis=-1).astype(np.float32)


def _limit(cmd: np.ndarray, prev: np.ndarray, rate: float) -> np.ndarray:
    return cmd if rate <= 0 else np.minimum(np.maximum(cmd, prev - np.float32(rate)), prev + np.float32(rate))


def command(action: Any, prev: Any | None, kinematics: Mapping[str, Any]) -> np.ndarray:
    """The command ``[N, 2]`` float32 a steering robot executes for policy actions ``[N, 2]`` in ``[-1, 1]``
    (clipped), as the env does: ``v = v_min + (a_0 + 1) / 2 (v_max - v_min)`` and ``u = a_1 turn_max``
    (unicycle: the turn rate ``w``; ackermann: the steering angle), each within ``accel`` / ``turn_rate`` of
    the previous command ``prev`` ``[N, 2]`` (None: at rest)."""
    a = np.clip(_rows(action, 2), np.float32(-1.0), np.float32(1.0))
    old = np.zeros_like(a) if prev is None else _rows(prev, 2)
    v_min, v_max = float(kinematics["v_min"]), float(kinematics["v_max"])
    v = np.float32(v_min) + (a[:, 0] + np.float32(1.0)) * np.float32(0.5 * (v_max - v_min))
    u = a[:, 1] * np.float32(kinematics["turn_max"])
    v = _limit(v, old[:, 0], float(kinematics["accel"]))
    u = _limit(u, old[:, 1], float(kinematics["turn_rate"]))
    return np.stack([v, u], -1).astype(np.float32)


def heading_change(cmd: Any, kinematics: Mapping[str, Any]) -> np.ndarray:
    """The heading change ``[N]`` (radians) of one step at command ``cmd`` ``[N, 2]``: ``w`` (unicycle) or
    ``v tan(steering) / wheelbase`` (ackermann)."""
    c = _rows(cmd, 2)
    if kinematics["kind"] == "unicycle":
        return c[:, 1].copy()
    return c[:, 0] * np.tan(c[:, 1]) / np.float32(kinematics["wheelbase"])
