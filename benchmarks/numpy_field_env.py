"""A plain numpy one-robot field env, written as a gymnasium user would: the baseline that
``benchmarks/env_throughput.py`` and ``benchmarks/first_contact.py`` compare ``rsac_rl/AgriField-v0`` against.

Same field as ``FieldEnv(dynamic=True, start="random", target="random")``: the paper's 600 x 600 map, eight
moving obstacles, a 5-unit step, swept collisions (in each moving obstacle's frame), 16 lidar rays and the
same observation layout. Not bit-identical to FieldEnv (float64, simpler corner cases); only for timing.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

from rsac_rl import paper

W, H = (float(v) for v in paper.FIELD_SIZE)
STEP, GOAL, SPEED, LIDAR_RANGE, R = 5.0, 5.0, 2.0, 100.0, 16


def _entry_time(p: np.ndarray, d: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """First time in [0, 1] that p + t d (``[K, 2]``) enters each box interior (``inf``: never)."""
    lo, hi = boxes[:, :2], boxes[:, :2] + boxes[:, 2:]
    moving = np.abs(d) > 1e-9
    safe = np.where(moving, d, 1.0)
    t1, t2 = (lo - p) / safe, (hi - p) / safe
    inside = (p > lo) & (p < hi)
    t_lo = np.where(moving, np.minimum(t1, t2), np.where(inside, -np.inf, np.inf))
    t_hi = np.where(moving, np.maximum(t1, t2), np.where(inside, np.inf, -np.inf))
    enter, leave = np.clip(t_lo.max(-1), 0, None), np.clip(t_hi.min(-1), None, 1)
    return np.where(enter < leave, enter, np.inf)


class NumpyFieldEnv(gym.Env):
    """One robot, moving obstacles, lidar; observation ``(37,)`` float32, action ``Box(-1, 1, (2,))``."""

    def __init__(self, max_steps: int = 1000) -> None:
        self.observation_space = gym.spaces.Box(-2.0, 2.0, shape=(5 + 2 * R,), dtype=np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.layout = np.array(paper.OBSTACLES, dtype=np.float64)
        ang = np.arange(R) * 2 * np.pi / R
        self.rays = np.stack([np.cos(ang), np.sin(ang)], -1)
        self.rays[np.abs(self.rays) < 1e-12] = 0.0
        self.max_steps = max_steps

    def _free_point(self, avoid: np.ndarray | None) -> np.ndarray:
        while True:
            p = self.np_random.uniform(0, 1, 2) * (W, H)
            lo, hi = self.boxes[:, :2] - 1, self.boxes[:, :2] + self.boxes[:, 2:] + 1
            if ((p > lo) & (p < hi)).all(-1).any():
                continue
            if avoid is None or np.linalg.norm(p - avoid) >= 50:
                return p

    def _lidar(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / self.rays  # [R, 2]
            t_wall = np.where(self.rays > 0, (np.array([W, H]) - self.pos) * inv, -self.pos * inv)
            t_wall = np.where(self.rays != 0, t_wall, np.inf).min(-1)
            lo = self.boxes[None, :, :2] - self.pos  # [1, K, 2]
            hi = lo + self.boxes[None, :, 2:]
            t1, t2 = lo * inv[:, None], hi * inv[:, None]  # [R, K, 2]
            t_lo = np.minimum(t1, t2).max(-1)
            t_hi = np.maximum(t1, t2).min(-1)
            t_box = np.where((t_lo < t_hi) & (t_hi > 0), np.clip(t_lo, 0, None), np.inf).min(-1)
        return np.minimum(np.minimum(t_wall, t_box), LIDAR_RANGE)

    def _obs(self, lidar: np.ndarray, prev: np.ndarray) -> np.ndarray:
        rel = (self.target - self.pos) / max(W, H)
        parts = [self.pos / (W, H) * 2 - 1, rel, [np.linalg.norm(rel)], lidar / LIDAR_RANGE]
        parts.append(np.clip((lidar - prev) / (2 * STEP), -1, 1))
        return np.concatenate(parts).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.boxes = self.layout.copy()
        self.pos = self._free_point(None)
        self.target = self._free_point(self.pos)
        self.dist, self.steps = np.linalg.norm(self.target - self.pos), 0
        self.lidar = self._lidar()
        return self._obs(self.lidar, self.lidar), {}

    def step(self, action):
        d = np.asarray(action, dtype=np.float64) * STEP
        d = d * (STEP / max(np.linalg.norm(d), STEP))
        p1 = np.clip(self.pos + d, 0, (W, H))
        left = bool((p1 != self.pos + d).any())
        d = p1 - self.pos
        ang = self.np_random.uniform(0, 2 * np.pi, len(self.boxes))
        v = np.stack([np.cos(ang), np.sin(ang)], -1) * SPEED
        new_xy = np.minimum(np.clip(self.boxes[:, :2] + v, 0, None), np.array([W, H]) - self.boxes[:, 2:])
        v = new_xy - self.boxes[:, :2]
        grown = np.concatenate([self.boxes[:, :2] - 1e-3, self.boxes[:, 2:] + 2e-3], -1)
        blocked = np.isfinite(_entry_time(self.pos, -v, grown)) | np.isfinite(_entry_time(self.target, -v, grown))
        v[blocked] = 0.0
        t_hit = _entry_time(self.pos, d - v, self.boxes).min()
        self.boxes[:, :2] += v
        f = self.pos - self.target
        a, b, c = d @ d, 2 * f @ d, f @ f - GOAL**2
        disc = b * b - 4 * a * c
        t_goal = 0.0 if c <= 0 else ((-b - np.sqrt(disc)) / (2 * a) if a > 0 and disc >= 0 else np.inf)
        success = 0 <= t_goal <= 1 and t_goal <= t_hit
        collision = np.isfinite(t_hit) and not success
        self.pos = self.pos + d * (t_goal if success else 0.0 if collision else 1.0)
        dist = np.linalg.norm(self.target - self.pos)
        reward = (self.dist - dist) / STEP + (0.0 if dist < self.dist else -0.1)
        reward += (-1.0 if left and not (success or collision) else 0.0) + (10.0 if success else 0.0)
        reward = -10.0 if collision else reward
        self.dist, self.steps = dist, self.steps + 1
        prev, self.lidar = self.lidar, self._lidar()
        trunc = self.steps >= self.max_steps and not (success or collision)
        return self._obs(self.lidar, prev), float(reward), bool(success or collision), bool(trunc), {}
