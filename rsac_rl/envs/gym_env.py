"""A single-robot gymnasium view of :class:`~rsac_rl.envs.FieldEnv` (``rsac_rl/AgriField-v0``).

Same dynamics, one robot: observations are the flat ``observation`` vector, actions a ``Box(-1, 1, (2,))``
or ``Discrete(num_headings)`` by ``action=``; ``info`` carries ``position``, ``target``, ``path_length``,
``success``, ``collision`` and ``out_of_field``. Stable-Baselines3 and other gymnasium users train on it
unchanged; batched gymnasium users get :class:`~rsac_rl.envs.vector_env.AgriFieldVectorEnv` from
``gymnasium.make_vec("rsac_rl/AgriField-v0", num_envs=N)``, and TorchRL users :class:`FieldEnv` directly.

Fast path. The robot's whole state and the step's outputs live in one flat float32 buffer (layout
:data:`_SLOTS`), and a step is the pure :func:`~rsac_rl.envs.step.env_step` between two such buffers
(:class:`_FlatStep`): one tensor in, one out, its head (observation, reward, flags, info) read by one
``numpy()`` view and one ``tolist()``. With ``compile=True`` that function is compiled ahead of time by
AOTInductor and called through its C++ runner: a call costs ~20 us where ``torch.compile``'s Python-side
guards and wrappers alone cost ~35 us per call on one CPU thread (``benchmarks/env_throughput.py``).
A compilation takes ~15-20 s; its package is kept in inductor's cache folder (``rsac_rl_aoti/``), so
later processes with the same config load it in a fraction of a second.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from rsac_rl.envs import aot
from rsac_rl.envs.field_env import FieldEnv
from rsac_rl.envs.step import StepConfig, StepTables, env_step

log = logging.getLogger(__name__)

#: The flat buffer: (name, size) in order; ``K`` obstacles, ``R`` rays, ``D = 5 + 2R`` observation entries.
#: The head (observation, then the 11 values of :meth:`AgriFieldGymEnv._info`) is what a step returns;
#: bool flags are 0/1 and ``steps`` a float (exact below 2**24).
_SLOTS = (
    ("observation", "D"),
    ("reward", 1),
    ("terminated", 1),
    ("truncated", 1),
    ("position", 2),
    ("target", 2),
    ("path_length", 1),
    ("success", 1),
    ("collision", 1),
    ("out_of_field", 1),
    ("obstacles", "4K"),
    ("steps", 1),
    ("dist", 1),
    ("lidar", "R"),
)
_HEAD = 11  # reward .. out_of_field
_FLAGS = ("terminated", "truncated", "success", "collision", "out_of_field")


def _sizes(K: int, R: int) -> list[int]:
    dims = {"D": 5 + 2 * R, "4K": 4 * K, "R": R}
    return [dims[s] if isinstance(s, str) else s for _, s in _SLOTS]


def flatten_state(state: dict[str, torch.Tensor], out: dict[str, torch.Tensor]) -> torch.Tensor:
    """One robot's ``state`` (:mod:`rsac_rl.envs.step`, ``[1, ...]`` tensors) and step ``out`` (observation,
    reward, terminated, truncated) as the flat ``[5 + 2R + 11 + 4K + 2 + R]`` float32 buffer :data:`_SLOTS`."""
    both = {**state, **out}
    return torch.cat([both[k].reshape(-1).to(torch.float32) for k, _ in _SLOTS])


def unflatten_state(buf: torch.Tensor, K: int, R: int, layout_seed: torch.Tensor) -> dict[str, torch.Tensor]:
    """The state dict of :mod:`rsac_rl.envs.step` (``[1, ...]`` shapes) read back from a flat buffer."""
    parts = dict(zip((k for k, _ in _SLOTS), buf.split(_sizes(K, R)), strict=True))
    return {
        "position": parts["position"].view(1, 2),
        "target": parts["target"].view(1, 2),
        "obstacles": parts["obstacles"].view(1, K, 4),
        "layout_seed": layout_seed,
        "path_length": parts["path_length"].view(1, 1),
        "steps": parts["steps"].view(1, 1).to(torch.int64),
        "success": parts["success"].view(1, 1) > 0.5,
        "collision": parts["collision"].view(1, 1) > 0.5,
        "out_of_field": parts["out_of_field"].view(1, 1) > 0.5,
        "dist": parts["dist"].view(1),
        "lidar": parts["lidar"].view(1, R),
    }


class _FlatStep(torch.nn.Module):
    """:func:`env_step` of one robot between flat buffers: ``forward(buf [B], action [1, 2] float32 or
    [1] int64, theta [1, K] or None) -> buf [B]`` (``B`` the buffer length of :data:`_SLOTS`)."""

    def __init__(self, tables: StepTables, cfg: StepConfig, num_obstacles: int, lidar_rays: int) -> None:
        super().__init__()
        self.tables, self.cfg, self.K, self.R = tables, cfg, num_obstacles, lidar_rays

    def forward(self, buf: torch.Tensor, action: torch.Tensor, theta: torch.Tensor | None = None) -> torch.Tensor:
        seed = torch.full((1, 1), -1, dtype=torch.int64)  # passed through by env_step, not part of the buffer
        new, out = env_step(unflatten_state(buf, self.K, self.R, seed), action, theta, self.tables, self.cfg)
        return flatten_state(new, out)


def _aot_compiled(step: _FlatStep, args: tuple[torch.Tensor, ...], key: tuple) -> Callable:
    """``step`` compiled by AOTInductor (:func:`rsac_rl.envs.aot.aot_compiled`; ~15-20 s once, then from disk)."""
    path = aot.package_path("one_robot_step", key, step.tables, sources=(__name__,))
    return aot.aot_compiled(step, args, key, path)


class AgriFieldGymEnv(gym.Env):
    """gymnasium ``Env`` over a one-robot :class:`FieldEnv` (keyword arguments as ``FieldEnv``'s).

    Shapes: observation ``(5 + 2 * lidar_rays,)`` float32 in ``[-2, 2]``; action ``(2,)`` float32 or an int.
    A step calls the pure step (:func:`rsac_rl.envs.step.env_step`) on one flat buffer (module docstring),
    eagerly or, with ``compile=True``, compiled ahead of time by AOTInductor. The numbers are
    ``FieldEnv(num_envs=1)``'s for the same seed (``tests/test_gym.py``).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, render_mode: str | None = None, compile: bool = False, **env_kwargs: Any) -> None:
        env_kwargs.pop("num_envs", None)
        self._env = FieldEnv(num_envs=1, **env_kwargs)  # its own step is not used: no torch.compile of it
        self.render_mode = render_mode
        self.compiled = bool(compile)
        fe = self._env
        self.observation_space = gym.spaces.Box(-2.0, 2.0, shape=(fe.obs_dim,), dtype=np.float32)
        self._continuous = fe.action_mode == "continuous"
        if self._continuous:
            self.action_space: gym.Space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        else:
            self.action_space = gym.spaces.Discrete(fe.num_headings)
        self._moving = fe._cfg.moving
        self._all = torch.zeros(1, dtype=torch.long)
        self._buf: torch.Tensor | None = None  # compiled: the flat state after the last reset or step
        self._stale = False  # compiled: the FieldEnv's own state lags behind self._buf
        self._started = False
        self._run: Callable[[list[torch.Tensor]], list[torch.Tensor]] | None = None
        if self.compiled:
            flat = _FlatStep(fe._tables, fe._cfg, fe.num_obstacles, fe.lidar_rays)
            act = torch.zeros(1, 2) if self._continuous else torch.zeros(1, dtype=torch.int64)
            args = (torch.zeros(sum(_sizes(fe.num_obstacles, fe.lidar_rays))), act)
            args += (torch.zeros(1, fe.num_obstacles),) if self._moving else ()
            key = (fe._cfg, fe.num_obstacles, fe.lidar_rays, fe.num_headings, str(fe.device))
            try:
                self._run = _aot_compiled(flat, args, key)
            except Exception as e:  # e.g. no C++ compiler on this machine: the eager step, same math
                log.warning("AOTInductor compilation failed (%s: %s); stepping eagerly", type(e).__name__, e)
                self.compiled = False

    @property
    def field_env(self) -> FieldEnv:
        """The underlying one-robot :class:`FieldEnv` (its state brought up to date with the last step)."""
        if self._stale:
            s = self._env._s
            self._env._s = unflatten_state(
                self._buf.clone(), self._env.num_obstacles, self._env.lidar_rays, s["layout_seed"]
            )
            self._stale = False
        return self._env

    def _info(self, v: list[float]) -> dict[str, Any]:
        """``info`` from the head values reward .. out_of_field of the buffer (one ``tolist``)."""
        return {
            "position": np.array(v[3:5], dtype=np.float32),
            "target": np.array(v[5:7], dtype=np.float32),
            "path_length": v[7],
            "success": bool(v[8]),
            "collision": bool(v[9]),
            "out_of_field": bool(v[10]),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: observation ``(obs_dim,)`` and ``info`` (``seed`` re-seeds the env)."""
        super().reset(seed=seed)
        fe = self._env
        if seed is not None:
            fe.set_seed(seed)
        # a reset rewrites every state entry a step changes (static obstacles never change), so a stale
        # FieldEnv state needs no update first
        fe._reset_rows(self._all)
        self._stale = False
        out = {**fe._reset_outputs(), "reward": torch.zeros(1, 1)}
        if not self.compiled:
            self._started = True  # the state stays the FieldEnv's
            return out["observation"][0].numpy(), self._info(self._head(out))
        self._buf = flatten_state(fe._s, out)
        self._started = True
        a = self._buf.numpy()
        D = fe.obs_dim
        return a[:D], self._info(a[D : D + _HEAD].tolist())

    @staticmethod
    def _head(out: dict[str, torch.Tensor]) -> list[float | bool]:
        """The head values reward .. out_of_field of :data:`_SLOTS` from the eager step's outputs."""
        f = torch.cat([out[k] for k in _FLAGS], -1)[0].tolist()
        r, *v = torch.cat([out["reward"], out["position"], out["target"], out["path_length"]], -1)[0].tolist()
        return [r, f[0], f[1], *v, *f[2:]]

    def _action(self, action: Any) -> torch.Tensor:
        """The action as a ``[1, 2]`` float32 or ``[1]`` int64 tensor, validated on the host."""
        if self._continuous:
            arr = np.asarray(action, dtype=np.float32).reshape(1, 2)
            if not np.isfinite(arr).all():
                raise ValueError("action contains NaN or inf")
            return torch.from_numpy(arr if arr.flags.writeable else arr.copy())
        k = int(np.asarray(action).item())
        if not 0 <= k < self._env.num_headings:
            raise ValueError(f"action must be a heading index in [0, {self._env.num_headings}), got [{k}]")
        return torch.tensor([k], dtype=torch.int64)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One step: observation ``(obs_dim,)``, reward, terminated, truncated and ``info``."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        fe = self._env
        if not self.compiled:  # eager: FieldEnv's own state and step (the draw of theta included)
            out = fe._advance(self._action(action), checked=True)
            v = self._head(out)
            return out["observation"][0].numpy(), v[0], v[1], v[2], self._info(v)
        args = [self._buf, self._action(action)]
        if self._moving:  # the same draw, from the same generator, as FieldEnv's step
            args.append(torch.rand(1, fe.num_obstacles, generator=fe.rng, device=fe.device))
        self._buf = self._run(args)[0]  # type: ignore[misc]
        self._stale = True
        a = self._buf.numpy()  # a view; every step returns a new buffer, so earlier observations stay valid
        D = fe.obs_dim
        v = a[D : D + _HEAD].tolist()
        return a[:D], v[0], v[1] != 0.0, v[2] != 0.0, self._info(v)

    def render(self) -> np.ndarray | None:
        """An ``(H, W, 3)`` uint8 picture of the field (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array" or not self._started:
            return None
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        from matplotlib.patches import Rectangle

        fig = Figure(figsize=(3, 3), dpi=80)  # no pyplot: the caller's matplotlib backend is left alone
        canvas = FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        env = self.field_env
        state = env._s
        for x, y, w, h in state["obstacles"][0].tolist():
            ax.add_patch(Rectangle((x, y), w, h, color="0.4"))
        ax.plot(*state["position"][0].tolist(), "bo")
        ax.plot(*state["target"][0].tolist(), "r*")
        ax.set_xlim(0, env.width)
        ax.set_ylim(0, env.height)
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()
