"""A single-robot gymnasium view of :class:`~rsac_rl.envs.FieldEnv` (``rsac_rl/AgriField-v0``).

Same dynamics, one robot: observations are the flat ``observation`` vector, actions a ``Box(-1, 1, (2,))``
or ``Discrete(num_headings)`` by ``action=``; ``info`` carries ``position``, ``target``, ``path_length``,
``success``, ``collision`` and ``out_of_field``. Stable-Baselines3 and other gymnasium users train on it
unchanged; batched gymnasium users get :class:`~rsac_rl.envs.vector_env.AgriFieldVectorEnv` from
``gymnasium.make_vec("rsac_rl/AgriField-v0", num_envs=N)``, and TorchRL users :class:`FieldEnv` directly.

Three steps, the same floats (``tests/test_gym.py`` compares them with ``FieldEnv(num_envs=1)``'s), chosen
by ``backend``:

- ``"numpy"`` (the default on the CPU, where :func:`~rsac_rl.envs.lean_check.matches_torch` passes):
  :func:`~rsac_rl.envs.lean_step.lean_step`, the pure step of one robot in numpy float32 scalars and
  ``[K]`` / ``[R, K]`` arrays, bit for bit torch's: ~60-110 us a step, where the torch step pays ~1.5-3 us
  of dispatch for each of its ~150 ops (~1-2 ms); no compilation.
- ``"torch"`` (the default on other devices): ``FieldEnv``'s own eager step.
- ``"aot"`` (``compile=True``): the robot's whole state and the step's outputs live in one flat float32
  buffer (layout :data:`_SLOTS`) and a step is the pure :func:`~rsac_rl.envs.step.env_step` between two
  such buffers (:class:`_FlatStep`), compiled ahead of time by AOTInductor and called through its C++
  runner. A compilation takes ~15-30 s; its package is kept in inductor's cache folder (``rsac_rl_aoti/``),
  so later processes with the same config load it in a fraction of a second. If it fails: ``"numpy"``.

Resets are ``FieldEnv``'s own (its episode pool and generator); the moving obstacles' direction draws come
from ``FieldEnv``'s generator in every backend, so a seed gives the same episodes.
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
from rsac_rl.envs.lean_check import matches_torch
from rsac_rl.envs.lean_step import LeanConsts, LeanState, lean_observation, lean_step, obstacle_trig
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
BACKENDS = ("numpy", "torch", "aot")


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

    Args:
        render_mode: ``"rgb_array"`` or None.
        compile: step through the AOTInductor package (``backend="aot"``).
        backend: ``"numpy"``, ``"torch"`` or ``"aot"`` (module docstring); None: ``"aot"`` with ``compile``,
            else ``"numpy"`` on the CPU (where it checks out) and ``"torch"`` elsewhere. The numbers are
            ``FieldEnv(num_envs=1)``'s for the same seed in all three.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self, render_mode: str | None = None, compile: bool = False, backend: str | None = None, **env_kwargs: Any
    ) -> None:
        env_kwargs.pop("num_envs", None)
        self._env = FieldEnv(num_envs=1, **env_kwargs)  # its own step is not used: no torch.compile of it
        fe = self._env
        if fe.map_spec.active:
            raise ValueError("env.map_observation is not supported by the gymnasium env yet: use FieldEnv")
        if backend is None:
            backend = "aot" if compile else self._eager_backend()
        if backend not in BACKENDS or (backend == "numpy" and (fe.device.type != "cpu" or fe._cfg.poly is not None)):
            raise ValueError(
                f"backend must be one of {BACKENDS} ('numpy' on the CPU and rectangle fields only), got {backend!r}"
            )
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(-2.0, 2.0, shape=(fe.obs_dim,), dtype=np.float32)
        self._continuous = fe.action_mode == "continuous"
        if self._continuous:
            self.action_space: gym.Space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        else:
            self.action_space = gym.spaces.Discrete(fe.num_headings)
        self._moving = fe._cfg.moving
        self._all = torch.zeros(1, dtype=torch.long)
        self._buf: torch.Tensor | None = None  # aot: the flat state after the last reset or step
        self._lean: LeanState | None = None  # numpy: the state after the last reset or step
        self._stale = False  # aot / numpy: the FieldEnv's own state lags behind self._buf / self._lean
        self._started = False
        self._run: Callable[[list[torch.Tensor]], list[torch.Tensor]] | None = None
        if backend == "aot":
            try:
                self._run = self._compile()
            except Exception as e:  # e.g. no C++ compiler on this machine: a step of the same math
                backend = self._eager_backend()
                log.warning("AOTInductor compilation failed (%s: %s); stepping with %s", type(e).__name__, e, backend)
        self.backend = backend
        self.compiled = backend == "aot"
        self._consts = LeanConsts.from_env(fe) if backend == "numpy" else None

    def _eager_backend(self) -> str:
        """``"numpy"`` where it gives FieldEnv's bits on this machine (:func:`~rsac_rl.envs.lean_check.
        matches_torch`, a few ms), else ``"torch"`` (and always for polygon fields, without a check)."""
        fe = self._env
        if fe.device.type != "cpu" or fe._cfg.poly is not None:  # the numpy step knows only rectangle fields
            return "torch"
        if matches_torch(fe):
            return "numpy"
        log.warning("the numpy step differs from torch's on this machine; stepping with torch (~1.5 ms a step)")
        return "torch"

    def _compile(self) -> Callable[[list[torch.Tensor]], list[torch.Tensor]]:
        """The AOTInductor-compiled :class:`_FlatStep` of this env's config (from disk after the first build)."""
        fe = self._env
        flat = _FlatStep(fe._tables, fe._cfg, fe.num_obstacles, fe.lidar_rays)
        act = torch.zeros(1, 2) if self._continuous else torch.zeros(1, dtype=torch.int64)
        args = (torch.zeros(sum(_sizes(fe.num_obstacles, fe.lidar_rays))), act)
        args += (torch.zeros(1, fe.num_obstacles),) if self._moving else ()
        key = (fe._cfg, fe.num_obstacles, fe.lidar_rays, fe.num_headings, str(fe.device))
        return _aot_compiled(flat, args, key)

    @property
    def field_env(self) -> FieldEnv:
        """The underlying one-robot :class:`FieldEnv` (its state brought up to date with the last step)."""
        if self._stale:
            env = self._env
            seed = env._s["layout_seed"]
            if self._lean is not None:
                env._s = self._lean.to_torch(seed)
            else:
                env._s = unflatten_state(self._buf.clone(), env.num_obstacles, env.lidar_rays, seed)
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

    @staticmethod
    def _lean_info(s: LeanState) -> dict[str, Any]:
        """``info`` of the numpy backend's state."""
        return {
            "position": np.array((s.px, s.py), dtype=np.float32),
            "target": np.array((s.tx, s.ty), dtype=np.float32),
            "path_length": float(s.path_length),
            "success": s.success,
            "collision": s.collision,
            "out_of_field": s.out_of_field,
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
        self._started = True
        if self._consts is not None:
            self._lean = LeanState.from_torch(fe._s)
            return lean_observation(self._lean, self._lean.lidar, self._consts), self._lean_info(self._lean)
        out = {**fe._reset_outputs(), "reward": torch.zeros(1, 1)}
        if not self.compiled:  # the state stays the FieldEnv's
            return out["observation"][0].numpy(), self._info(self._head(out))
        self._buf = flatten_state(fe._s, out)
        a = self._buf.numpy()
        D = fe.obs_dim
        return a[:D], self._info(a[D : D + _HEAD].tolist())

    @staticmethod
    def _head(out: dict[str, torch.Tensor]) -> list[float | bool]:
        """The head values reward .. out_of_field of :data:`_SLOTS` from the eager step's outputs."""
        f = torch.cat([out[k] for k in _FLAGS], -1)[0].tolist()
        r, *v = torch.cat([out["reward"], out["position"], out["target"], out["path_length"]], -1)[0].tolist()
        return [r, f[0], f[1], *v, *f[2:]]

    def _checked(self, action: Any) -> np.ndarray | int:
        """The action as a ``[2]`` float32 array or a heading index, validated on the host."""
        if self._continuous:
            arr = np.asarray(action, dtype=np.float32).reshape(2)
            if not np.isfinite(arr).all():
                raise ValueError("action contains NaN or inf")
            return arr
        k = int(np.asarray(action).item())
        if not 0 <= k < self._env.num_headings:
            raise ValueError(f"action must be a heading index in [0, {self._env.num_headings}), got [{k}]")
        return k

    def _action(self, action: Any) -> torch.Tensor:
        """The action as a ``[1, 2]`` float32 or ``[1]`` int64 tensor, validated on the host."""
        a = self._checked(action)
        if self._continuous:
            return torch.from_numpy(a.reshape(1, 2).copy())
        return torch.tensor([a], dtype=torch.int64)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One step: observation ``(obs_dim,)``, reward, terminated, truncated and ``info``."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        fe = self._env
        if self._consts is not None:  # numpy: the same draw of theta, from the same generator, as FieldEnv's
            a = self._checked(action)
            theta = torch.rand(1, fe.num_obstacles, generator=fe.rng) if self._moving else None
            trig = None if theta is None else obstacle_trig(theta)
            self._lean, obs, r, term, trunc = lean_step(self._lean, a, trig, self._consts, not self._continuous)
            self._stale = True
            return obs, float(r), term, trunc, self._lean_info(self._lean)
        if not self.compiled:  # torch: FieldEnv's own state and step (the draw of theta included)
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
