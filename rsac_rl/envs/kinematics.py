"""Steering robots: unicycle (differential drive) and ackermann (car-like) kinematics, as pure tensor math.

A step is one control period. The policy's action ``a`` ``[N, 2]`` in ``[-1, 1]`` commands

- the forward speed ``v = v_min + (a_0 + 1) / 2 * (v_max - v_min)`` (field units per step; reverse where
  ``v_min < 0``), limited to ``|v - v_prev| <= accel`` (``accel = 0``: no limit);
- ``unicycle``: the turn rate ``w = a_1 * w_max`` (radians per step), limited to ``|w - w_prev| <= w_accel``;
  ``ackermann``: the steering angle ``delta = a_1 * max_steer``, limited to ``|delta - delta_prev| <=
  steer_rate``; the turn of the step is ``v * tan(delta) / wheelbase`` with ``wheelbase = min_turn_radius *
  tan(max_steer)``, so the turning radius is never below ``min_turn_radius``.

The robot drives the exact arc of constant speed and turn rate over the step: after a fraction ``s`` of it
the robot is at ``p + s v sinc(s dtheta / 2) (cos(h + s dtheta / 2), sin(h + s dtheta / 2))`` with heading
``h + s dtheta`` (``sinc(x) = sin(x) / x``: exact for straight moves too). Collisions are tested on the arc's
``m`` chords (:func:`substeps`): a chord of arc length ``l`` turning by ``phi`` lies within ``l phi / 8`` of
its arc, so with ``m >= sqrt(v_max dtheta_max / (8 tol))`` every arc point is within ``tol`` of a tested chord
point; the env grows every obstacle by ``tol`` more than the robot's radius (``env.robot.arc_tolerance``), so
an arc whose chords miss the grown obstacles keeps the robot's radius clear of them. Conservative: a step
that passes within ``tol`` of an obstacle can count as a collision, none that enters one is missed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import torch

__all__ = ["KINEMATICS", "Kinematics", "arc_points", "commands", "stop_action", "substeps"]

#: The values of ``env.robot.kinematics`` (``holonomic``: the paper's point robot, no heading).
KINEMATICS = ("holonomic", "unicycle", "ackermann")


@dataclass(frozen=True)
class Kinematics:
    """The constants of a steering robot (hashable: a compiled step specialises on them).

    Attributes: ``kind`` (``unicycle`` | ``ackermann``), ``v_min``, ``v_max`` (speed per step), ``turn_max``
    (unicycle: ``w_max`` rad/step; ackermann: ``max_steer`` rad), ``accel`` (speed change per step, 0: none),
    ``turn_rate`` (unicycle: ``w_accel``; ackermann: ``steer_rate``; 0: none), ``wheelbase`` (ackermann),
    ``substeps`` (chords per step) and ``tolerance`` (their bound, added to the robot radius).
    """

    kind: str
    v_min: float
    v_max: float
    turn_max: float
    accel: float
    turn_rate: float
    wheelbase: float
    substeps: int
    tolerance: float

    @property
    def max_turn(self) -> float:
        """The largest heading change of one step (radians)."""
        if self.kind == "unicycle":
            return self.turn_max
        return max(abs(self.v_min), abs(self.v_max)) * math.tan(self.turn_max) / self.wheelbase

    @property
    def speed_max(self) -> float:
        """The largest ``|v|`` (distance per step)."""
        return max(abs(self.v_min), abs(self.v_max))


def substeps(speed: float, turn: float, tolerance: float) -> int:
    """Chords per step so that each lies within ``tolerance`` of its arc (module docstring)."""
    if turn <= 0 or speed <= 0:
        return 1
    return max(1, math.ceil(math.sqrt(speed * turn / (8 * tolerance)) - 1e-9))


def make_kinematics(robot: Mapping[str, Any] | None, step_length: float) -> Kinematics | None:
    """The :class:`Kinematics` of an ``env.robot`` mapping (None: holonomic); raises ValueError on bad values.

    Keys (all optional but ``kinematics``): ``v_min`` (0), ``v_max`` (``step_length``), ``w_max`` (pi/4),
    ``accel`` (0), ``w_accel`` (0), ``min_turn_radius`` (4 step lengths), ``max_steer`` (0.6), ``steer_rate``
    (0), ``arc_tolerance`` (1 % of the step length)."""
    from rsac_rl.configs import RobotConfig

    r = dict(robot or {})
    unknown = set(r) - {f.name for f in fields(RobotConfig)}
    if unknown:
        raise ValueError(f"env.robot has no key(s) {sorted(unknown)}; keys: {[f.name for f in fields(RobotConfig)]}")
    cfg = RobotConfig(**r)
    if cfg.kinematics not in KINEMATICS:
        raise ValueError(f"env.robot.kinematics must be one of {KINEMATICS}, got {cfg.kinematics!r}")
    if cfg.kinematics == "holonomic":
        return None
    v_max = step_length if cfg.v_max is None else float(cfg.v_max)
    v_min = float(cfg.v_min)
    if not v_min <= 0 < v_max:
        raise ValueError(f"env.robot needs v_min <= 0 < v_max (stopping must be possible), got {v_min}, {v_max}")
    tol = 0.01 * step_length if cfg.arc_tolerance is None else float(cfg.arc_tolerance)
    if tol <= 0:
        raise ValueError(f"env.robot.arc_tolerance must be > 0, got {tol}")
    if cfg.kinematics == "unicycle":
        if not 0 < cfg.w_max <= math.pi:
            raise ValueError(f"env.robot.w_max must be in (0, pi] radians per step, got {cfg.w_max}")
        turn_max, rate, wheelbase = float(cfg.w_max), float(cfg.w_accel), 0.0
    else:
        if not 0 < cfg.max_steer < math.pi / 2:
            raise ValueError(f"env.robot.max_steer must be in (0, pi/2), got {cfg.max_steer}")
        radius = 4 * step_length if cfg.min_turn_radius is None else float(cfg.min_turn_radius)
        if radius <= 0:
            raise ValueError(f"env.robot.min_turn_radius must be > 0, got {radius}")
        turn_max, rate, wheelbase = float(cfg.max_steer), float(cfg.steer_rate), radius * math.tan(cfg.max_steer)
    if cfg.accel < 0 or rate < 0:
        raise ValueError("env.robot's accel, w_accel and steer_rate must be >= 0 (0: no limit)")
    kin = Kinematics(cfg.kinematics, v_min, v_max, turn_max, float(cfg.accel), rate, wheelbase, 1, tol)
    m = substeps(kin.speed_max, min(kin.max_turn, 2 * math.pi), tol)
    return Kinematics(cfg.kinematics, v_min, v_max, turn_max, float(cfg.accel), rate, wheelbase, m, tol)


def _limit(cmd: torch.Tensor, prev: torch.Tensor, rate: float) -> torch.Tensor:
    return cmd if rate <= 0 else torch.minimum(torch.maximum(cmd, prev - rate), prev + rate)


def commands(action: torch.Tensor, prev: torch.Tensor, kin: Kinematics) -> tuple[torch.Tensor, torch.Tensor]:
    """The executed ``(v, u)`` ``[N, 2]`` (``u``: turn rate or steering angle) and the step's heading change
    ``[N]`` from actions ``[N, 2]`` in ``[-1, 1]`` (clipped) and the previous step's ``(v, u)`` ``prev``."""
    a = action.to(torch.float32).clamp(-1.0, 1.0)
    v = kin.v_min + (a[:, 0] + 1.0) * (0.5 * (kin.v_max - kin.v_min))
    u = a[:, 1] * kin.turn_max
    v = _limit(v, prev[:, 0], kin.accel)
    u = _limit(u, prev[:, 1], kin.turn_rate)
    turn = u if kin.kind == "unicycle" else v * torch.tan(u) / kin.wheelbase
    return torch.stack([v, u], -1), turn


def arc_points(
    p0: torch.Tensor, heading: torch.Tensor, v: torch.Tensor, turn: torch.Tensor, fractions: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Poses along the arcs: positions ``[S, N, 2]`` and headings ``[S, N]`` after the ``fractions`` ``[S]``
    of the step, from positions ``p0`` ``[N, 2]``, headings, speeds and heading changes ``[N]``."""
    s = fractions[:, None]  # [S, 1]
    half = s * turn * 0.5  # [S, N]
    chord = s * v * torch.sinc(half / math.pi)  # torch.sinc(x) = sin(pi x) / (pi x)
    mid = heading + half
    pos = p0 + chord[..., None] * torch.stack([mid.cos(), mid.sin()], -1)
    return pos, heading + s * turn


def stop_action(kin: Kinematics | None) -> tuple[float, float]:
    """The action that stands still (``v = 0``, no turn; holonomic: ``(0, 0)``)."""
    if kin is None:
        return 0.0, 0.0
    return 2 * (0.0 - kin.v_min) / (kin.v_max - kin.v_min) - 1.0, 0.0


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Angles wrapped to ``[-pi, pi)``."""
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi
