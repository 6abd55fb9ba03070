"""One robot's :func:`~rsac_rl.envs.step.env_step` in numpy float32: the same floats, ~10x fewer microseconds.

Why: eager torch pays ~1.5-3 us of dispatch per op whatever the tensor's size, and one step of one robot is
~150 ops on tensors of 1 to 128 elements (``benchmarks/first_contact.py``'s profile: ~1.8 ms a step, of
which ``physics_step`` ~80 %). Here the robot's own values are numpy float32 *scalars* (~50 ns an op) and
the ``K`` obstacles (``[K]`` planes) and the lidar's ``R x K`` (ray, obstacle) pairs numpy arrays, so a step
costs ~60 array ops and ~100 scalar ops. Used by :class:`~rsac_rl.envs.gym_env.AgriFieldGymEnv` on the CPU.

Same floats: every op is the IEEE float32 operation torch performs, on the same operands in the same order
(Python constants rounded to float32 where torch rounds them), so the results are torch's bit for bit
(``tests/test_gym.py`` and ``tests/test_env_fast_paths.py`` compare the bits). What that takes:

- torch's CPU ``norm`` of a 2-vector is ``sqrt(fma(y, y, x * x))`` on x86 (one rounding for the second
  square and the sum), not ``sqrt(x * x + y * y)``: :func:`_norm_fused` forms the fused sum exactly
  (:func:`_pick_norm` checks which formula this torch build uses).
- ``number / tensor`` is ``tensor.reciprocal() * number`` in torch (``Tensor.__rtruediv__``).
- The obstacles' direction cosines come from torch (:func:`obstacle_trig`): libm's ``cosf`` and numpy's
  SIMD cosine differ in the last bit.
- Signed zeros: numpy's ``minimum`` / ``maximum`` keep the second operand of a tie, as torch's clamps and
  vectorised chunks do on x86; the wall distances' ``amin`` keeps the first, and readings of 0 at an
  obstacle's face (whose sign torch's chunking decides) are read by torch itself (:func:`_torch_lidar`).

:func:`rsac_rl.envs.lean_check.matches_torch` checks a config's steps against ``env_step`` on states built
to touch walls, corners and faces; the gym env uses this step where that check passes (other CPUs may round
differently).

State (:class:`LeanState`): position ``px, py``, target ``tx, ty``, ``boxes`` ``[4, K]`` (x, y, w, h planes of
the obstacles, not inflated), ``path_length``, ``steps``, the episode's ``success``, ``collision``,
``out_of_field``, ``dist`` and ``lidar`` ``[R]``: :data:`rsac_rl.envs.step.STATE_KEYS` for one robot.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import torch

from rsac_rl.envs.geometry import AXIS_EPS, RayTable, ray_cast_table

if TYPE_CHECKING:
    from rsac_rl.envs.field_env import FieldEnv

__all__ = ["LeanConsts", "LeanState", "lean_observation", "lean_step", "obstacle_trig"]

F32 = np.float32
_F0, _F1, _F2, _F4, _INF = F32(0.0), F32(1.0), F32(2.0), F32(4.0), F32(np.inf)
_EPS = F32(AXIS_EPS)
_PACK = struct.Struct("<d")
_BITS = struct.Struct("<q")


class LeanConsts(NamedTuple):
    """The env's constants as float32 numbers and arrays (:meth:`from_env`); ``R`` rays, ``K`` obstacles.

    ``field`` ``[2, 1]``; ``wall_*`` ``[R, 2]`` (the wall each ray leaves through, ``1/u`` on moving axes,
    ``-0.0`` or ``inf``); ``inv`` ``[2, R, 1]`` (``1/u``, +-inf on a zero component); ``headings`` ``[H, 2]``.
    """

    width: np.float32
    height: np.float32
    longer: np.float32  # max(width, height)
    step: np.float32
    two_step: np.float32
    goal_r2: np.float32
    radius: float  # robot_radius (Python: 0 skips the inflation, as torch's inflate does)
    r32: np.float32
    two_r32: np.float32
    grow: np.float32  # robot_radius + 1e-3: the obstacle-move test's margin
    two_grow: np.float32
    speed: np.float32
    lidar_range: np.float32
    reward: tuple[np.float32, ...]  # progress, closer, farther, step, collision, out_of_field, goal
    max_steps: int
    wall_bound: np.ndarray
    wall_inv: np.ndarray
    wall_off: np.ndarray
    inv: np.ndarray
    field: np.ndarray
    headings: np.ndarray
    rays: RayTable  # torch's, for the readings that touch an obstacle (:func:`_lidar`)
    norm: Callable[[np.float32, np.float32], np.float32]  # torch's 2-vector norm (:func:`_pick_norm`)

    @classmethod
    def from_env(cls, env: FieldEnv) -> LeanConsts:
        """The constants of ``env`` (a CPU :class:`~rsac_rl.envs.field_env.FieldEnv`)."""
        g, rc, rays = env._geom, env.reward_cfg, env._tables.rays
        r, grow = g.robot_radius, g.robot_radius + 1e-3
        walls = rays.wall_planes.numpy()  # [3, 2, R]: bound, inv, -0.0 or inf
        inv = rays.inv_full.numpy()
        rewards = (rc.progress, rc.closer, rc.farther, rc.step, rc.collision, rc.out_of_field, rc.goal)
        return cls(
            *map(F32, (g.width, g.height, max(g.width, g.height), g.step_length, 2 * g.step_length)),
            F32(g.goal_radius * g.goal_radius),
            r,
            *map(F32, (r, 2 * r, grow, 2 * grow, g.obstacle_speed, g.lidar_range)),
            tuple(map(F32, rewards)),
            int(env.max_steps),
            *(np.ascontiguousarray(w.T) for w in walls),
            np.ascontiguousarray(inv.T[:, :, None]),
            np.array([[g.width], [g.height]], dtype=F32),
            env._tables.headings.numpy().copy(),
            rays,
            _pick_norm(),
        )


@dataclass(slots=True)
class LeanState:
    """One robot's state (module docstring): float32 scalars, ``boxes`` ``[4, K]`` and ``lidar`` ``[R]``."""

    px: np.float32
    py: np.float32
    tx: np.float32
    ty: np.float32
    boxes: np.ndarray
    path_length: np.float32
    steps: int
    success: bool
    collision: bool
    out_of_field: bool
    dist: np.float32
    lidar: np.ndarray

    @classmethod
    def from_torch(cls, s: dict[str, torch.Tensor]) -> LeanState:
        """The state of robot 0 of a :mod:`rsac_rl.envs.step` state dict (``[1, ...]`` tensors)."""
        (px, py), (tx, ty) = (map(F32, s[k][0].tolist()) for k in ("position", "target"))
        flags = (bool(s[k][0, 0]) for k in ("success", "collision", "out_of_field"))
        return cls(
            px,
            py,
            tx,
            ty,
            np.ascontiguousarray(s["obstacles"][0].numpy().T),
            F32(s["path_length"][0, 0].item()),
            int(s["steps"][0, 0]),
            *flags,
            F32(s["dist"][0].item()),
            s["lidar"][0].numpy().copy(),
        )

    def to_torch(self, layout_seed: torch.Tensor) -> dict[str, torch.Tensor]:
        """The state as a :mod:`rsac_rl.envs.step` state dict of ``[1, ...]`` tensors (new tensors)."""
        flag = dict(dtype=torch.bool)
        return {
            "position": torch.tensor([[self.px, self.py]], dtype=torch.float32),
            "target": torch.tensor([[self.tx, self.ty]], dtype=torch.float32),
            "obstacles": torch.from_numpy(self.boxes.T.copy()).unsqueeze(0),
            "layout_seed": layout_seed,
            "path_length": torch.tensor([[self.path_length]], dtype=torch.float32),
            "steps": torch.tensor([[self.steps]], dtype=torch.int64),
            "success": torch.tensor([[self.success]], **flag),
            "collision": torch.tensor([[self.collision]], **flag),
            "out_of_field": torch.tensor([[self.out_of_field]], **flag),
            "dist": torch.tensor([self.dist], dtype=torch.float32),
            "lidar": torch.from_numpy(self.lidar.copy()).unsqueeze(0),
        }


def obstacle_trig(theta: torch.Tensor) -> np.ndarray:
    """``[cos, sin]`` ``[2, K]`` of the move directions ``theta`` ``[1, K]`` (uniform [0, 1) draws), computed by
    torch on ``[K]`` as :func:`~rsac_rl.envs.physics._move_obstacles` computes them (libm's, not numpy's)."""
    ang = theta.reshape(-1) * (2 * math.pi)
    return torch.stack((ang.cos(), ang.sin())).numpy()


def _norm_fused(x: np.float32, y: np.float32) -> np.float32:
    """torch's CPU ``norm`` of ``[x, y]`` (float32) with FMA: ``sqrt(fma(y, y, x * x))``, the fused
    multiply-add rounded once. ``x * x`` rounded to float32 and ``y * y`` are exact in float64; their sum is
    made exact to float32 rounding by rounding it to odd (a float64 sum off by its error gets its last bit set,
    which 53 >= 24 + 2 bits make a correct rounding to float32), and sqrt of a float32 in float64, rounded, is
    float32's correctly rounded sqrt."""
    xx = float(x * x)
    yy = float(y) * float(y)
    s = xx + yy
    bp = s - xx
    err = (xx - (s - bp)) + (yy - bp)
    if err != 0.0 and not _BITS.unpack(_PACK.pack(s))[0] & 1:
        s = math.nextafter(s, math.inf if err > 0 else -math.inf)
    return F32(math.sqrt(F32(s)))


def _norm_plain(x: np.float32, y: np.float32) -> np.float32:
    """``sqrt(x * x + y * y)`` in float32: torch's ``norm`` where its kernel uses no FMA."""
    return np.sqrt(x * x + y * y)


@cache
def _pick_norm() -> Callable[[np.float32, np.float32], np.float32]:
    """The formula that gives this torch build's ``norm`` of 2-vectors, bit for bit, on 512 vectors of
    mixed scales (fused on x86 with FMA); the plain one if neither does (:func:`matches_torch` then fails)."""
    g = torch.Generator().manual_seed(0)
    v = torch.randn(512, 2, generator=g) * torch.tensor([1e-3, 1.0, 100.0, 600.0]).repeat(128)[:, None]
    want = v.norm(dim=-1).view(torch.int32).tolist()
    pairs = [tuple(map(F32, row)) for row in v.tolist()]
    for norm in (_norm_fused, _norm_plain):
        if [int(np.asarray(norm(x, y)).view(np.int32)) for x, y in pairs] == want:
            return norm
    return _norm_plain


def _entry(p: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`rsac_rl.envs.geometry.entry_xy` with x and y stacked on a leading axis: points ``p``, moves
    ``d``, faces ``lo``, ``hi`` ``[2, ...]`` (broadcastable) -> ``(enter, hit)``, the branch-free slabs of
    :func:`rsac_rl.envs.geometry._slab`, one op for both axes."""
    d = d * (np.abs(d) > _EPS)
    t1 = (lo - p) / d
    t2 = (hi - p) / d
    t_in, t_out = np.minimum(t1, t2), np.maximum(t1, t2)
    enter = np.maximum(_F0, np.maximum(t_in[0], t_in[1]))  # clamp(min=0) keeps -0.0; numpy keeps the 2nd of ties
    leave = np.minimum(np.minimum(t_out[0], t_out[1]), _F1)
    return enter, enter < leave


def _inflate(boxes: np.ndarray, c: LeanConsts) -> tuple[np.ndarray, np.ndarray]:
    """Lower-left corners and sizes ``[2, K]`` of ``boxes`` ``[4, K]`` grown by ``robot_radius``
    (:func:`rsac_rl.envs.geometry.inflate`; the same arrays for a point robot)."""
    if c.radius == 0:
        return boxes[:2], boxes[2:]
    return boxes[:2] - c.r32, boxes[2:] + c.two_r32


def _move_obstacles(s: LeanState, d: np.ndarray, trig: np.ndarray, c: LeanConsts) -> tuple[np.float32, np.ndarray]:
    """:func:`rsac_rl.envs.physics._move_obstacles` for one robot (all pairs: its near-pair culling is exact)
    with the robot's move ``d`` ``[2, 1]``: the first entry time of the move and the moved obstacles ``[4, K]``."""
    xy, wh = s.boxes[:2], s.boxes[2:]
    v = np.minimum(np.maximum(_F0, xy + trig * c.speed), c.field - wh) - xy  # [2, K]
    lo = xy - c.grow  # the move test's margin
    pts = np.array([[s.px, s.tx], [s.py, s.ty]], dtype=F32)[..., None]  # [2 axes, 2 (robot, target), 1]
    blocked = _entry(pts, -v[:, None], lo[:, None], (lo + (wh + c.two_grow))[:, None])[1].any(0)
    v = np.where(blocked, _F0, v)
    b_xy, b_wh = _inflate(s.boxes, c)
    enter, hit = _entry(pts[:, :1, 0], d - v, b_xy, b_xy + b_wh)
    moved = np.empty_like(s.boxes)
    np.add(xy, v, out=moved[:2])
    moved[2:] = wh
    return np.where(hit, enter, _INF).min(), moved


def _goal_time(px, py, dx, dy, tx, ty, c: LeanConsts) -> np.float32:  # noqa: ANN001
    """:func:`rsac_rl.envs.geometry.segment_goal_time` of one segment (float32 scalars)."""
    fx, fy = px - tx, py - ty
    a = dx * dx + dy * dy
    b = _F2 * (fx * dx + fy * dy)
    cc = (fx * fx + fy * fy) - c.goal_r2
    disc = b * b - _F4 * a * cc
    safe_a = a if a > 0 else _F1
    root = np.sqrt(disc if disc >= 0 else _F0)
    t = _F0 if cc <= 0 else (-b - root) / (_F2 * safe_a)
    if cc <= 0 or (a > 0 and disc >= 0 and _F0 <= t <= _F1):
        return t if t >= 0 else _F0  # (t <= 1 here)
    return _INF


def _lidar(nx: np.float32, ny: np.float32, boxes: np.ndarray, c: LeanConsts) -> np.ndarray:
    """:func:`rsac_rl.envs.geometry.ray_cast_table` (its dense form) from ``(nx, ny)`` against ``boxes``
    ``[4, K]`` (grown by ``robot_radius`` here): ``[R]`` ranges."""
    p = np.array([nx, ny], dtype=F32)
    t_wall = (c.wall_bound - p) * c.wall_inv + c.wall_off  # [R, 2]; x + (-0.0) is x, as torch's where(moving)
    t_wall = np.maximum(_F0, np.minimum(t_wall[:, 1], t_wall[:, 0]))  # torch's amin keeps the 1st of tied zeros
    if boxes.shape[1] == 0:
        return np.minimum(t_wall, c.lidar_range)
    b_xy, b_wh = _inflate(boxes, c)
    lo = b_xy - p[:, None]  # [2, K]
    hi = lo + b_wh
    t1, t2 = lo[:, None] * c.inv, hi[:, None] * c.inv  # [2, R, K]
    t_in, t_out = np.minimum(t1, t2), np.maximum(t1, t2)
    t_lo = np.maximum(_F0, np.maximum(t_in[0], t_in[1]))
    t_hi = np.minimum(t_out[0], t_out[1])
    hits = np.where(t_lo < t_hi, t_lo, _INF).min(-1)
    if not hits.all():  # a reading of 0 at an obstacle's face: its sign hangs on torch's tie rules, so torch's
        return _torch_lidar(p, b_xy, b_wh, c)
    return np.minimum(np.minimum(t_wall, hits), c.lidar_range)


def _torch_lidar(p: np.ndarray, b_xy: np.ndarray, b_wh: np.ndarray, c: LeanConsts) -> np.ndarray:
    """The readings ``[R]`` by torch's :func:`~rsac_rl.envs.geometry.ray_cast_table` itself (one robot).

    For a robot touching an obstacle: a tie of -0.0 and 0.0 in torch's ``minimum`` / ``maximum`` keeps the
    second operand in its vectorised chunks of 16 and the first in a scalar tail (x86; other CPUs differ), so
    which zero a reading gets depends on where in the ``[R, K]`` tensor it lies. Rare; the readings' values
    are the same either way."""
    boxes = torch.from_numpy(np.concatenate([b_xy, b_wh]).T.copy()).unsqueeze(0)
    return ray_cast_table(torch.from_numpy(p).view(1, 2), c.rays, boxes, float(c.lidar_range))[0].numpy()


def displacement(action: np.ndarray | int, c: LeanConsts, discrete: bool) -> tuple[np.float32, np.float32]:
    """:func:`rsac_rl.envs.physics.displacement` of one action (``[2]`` float32, or a heading index)."""
    if discrete:
        hx, hy = c.headings[int(action)]
        return hx * c.step, hy * c.step
    dx, dy = action[0] * c.step, action[1] * c.step
    norm = c.norm(dx, dy)
    scale = (_F1 / (norm if norm >= c.step else c.step)) * c.step  # torch: number / t = t.reciprocal() * number
    return dx * scale, dy * scale


def _physics(s: LeanState, dx, dy, trig, c: LeanConsts) -> tuple:  # noqa: ANN001
    """:func:`rsac_rl.envs.physics.physics_step` of one robot: ``(nx, ny, boxes [4, K], step_len, success,
    collision, left, dist, lidar [R])``."""
    qx, qy = s.px + dx, s.py + dy
    p1x, p1y = (qx if qx >= 0 else _F0), (qy if qy >= 0 else _F0)  # clamp(min=0) keeps -0.0
    p1x, p1y = (p1x if p1x <= c.width else c.width), (p1y if p1y <= c.height else c.height)
    left = bool(p1x != qx or p1y != qy)
    dx, dy = p1x - s.px, p1y - s.py
    boxes = s.boxes
    if boxes.shape[1] and trig is not None:
        t_hit, boxes = _move_obstacles(s, np.array([[dx], [dy]], dtype=F32), trig, c)
    elif boxes.shape[1]:
        b_xy, b_wh = _inflate(boxes, c)
        p = np.array([[s.px], [s.py]], dtype=F32)
        enter, hit = _entry(p, np.array([[dx], [dy]], dtype=F32), b_xy, b_xy + b_wh)
        t_hit = np.where(hit, enter, _INF).min()
    else:
        t_hit = _INF
    t_goal = _goal_time(s.px, s.py, dx, dy, s.tx, s.ty, c)
    success = bool(np.isfinite(t_goal) and t_goal <= t_hit)
    collision = bool(np.isfinite(t_hit)) and not success
    t = t_goal if success else (_F0 if collision else _F1)
    nx, ny = s.px + dx * t, s.py + dy * t
    step_len = c.norm(nx - s.px, ny - s.py)
    dist = c.norm(s.tx - nx, s.ty - ny)
    lidar = _lidar(nx, ny, boxes, c) if c.inv.shape[1] else np.zeros(0, F32)
    return nx, ny, boxes, step_len, success, collision, left, dist, lidar


def lean_observation(s: LeanState, prev_lidar: np.ndarray, c: LeanConsts) -> np.ndarray:
    """:func:`rsac_rl.envs.physics.observation` ``[5 + 2R]`` of ``s`` (``prev_lidar``: before the step)."""
    R = s.lidar.shape[0]
    obs = np.empty(5 + 2 * R, dtype=F32)
    rx, ry = (s.tx - s.px) / c.longer, (s.ty - s.py) / c.longer
    obs[:5] = (s.px / c.width * _F2 - _F1, s.py / c.height * _F2 - _F1, rx, ry, c.norm(rx, ry))
    obs[5 : 5 + R] = s.lidar / c.lidar_range
    obs[5 + R :] = np.minimum(np.maximum((s.lidar - prev_lidar) / c.two_step, -_F1), _F1)
    return obs


def _reward(c: LeanConsts, d_prev, dist, success: bool, collision: bool, left: bool) -> tuple:  # noqa: ANN001
    """:func:`rsac_rl.envs.reward.step_reward` of one robot: ``(reward, out_now)``."""
    progress, closer, farther, step, hit, out, goal = c.reward
    reward = progress * (d_prev - dist) / c.step + step
    reward = reward + (closer if dist < d_prev else farther)
    out_now = left and not success and not collision
    reward = reward + (out if out_now else _F0) + (goal if success else _F0)
    return (hit if collision else reward), out_now


def lean_step(
    s: LeanState, action: np.ndarray | int, trig: np.ndarray | None, c: LeanConsts, discrete: bool
) -> tuple[LeanState, np.ndarray, np.float32, bool, bool]:
    """:func:`rsac_rl.envs.step.env_step` of one robot, the same floats.

    Args:
        s: the state before the step (not modified).
        action: ``[2]`` float32 (continuous, finite) or a heading index in ``[0, H)`` (``discrete``).
        trig: :func:`obstacle_trig` of this step's direction draws (moving obstacles), else None.

    Returns:
        The new state, the observation ``[5 + 2R]`` float32, the reward and ``terminated``, ``truncated``.
    """
    with np.errstate(all="ignore"):  # 0 * inf and x / 0 are part of the slab method (as in torch)
        dx, dy = displacement(action, c, discrete)
        nx, ny, boxes, step_len, success, collision, left, dist, lidar = _physics(s, dx, dy, trig, c)
        reward, out_now = _reward(c, s.dist, dist, success, collision, left)
        terminated = success or collision
        steps = s.steps + 1
        new = LeanState(
            nx,
            ny,
            s.tx,
            s.ty,
            boxes,
            s.path_length + step_len,
            steps,
            s.success or success,
            s.collision or collision,
            s.out_of_field or out_now,
            dist,
            lidar,
        )
        obs = lean_observation(new, s.lidar, c)
    return new, obs, reward, terminated, steps >= c.max_steps and not terminated
