"""A single-robot gymnasium view of :class:`~rsac_rl.envs.FieldEnv` (``rsac_rl/AgriField-v0``).

Same dynamics, one robot: observations are the flat ``observation`` vector, actions a ``Box(-1, 1, (2,))``
or ``Discrete(num_headings)`` by ``action=``; ``info`` carries ``position``, ``target``, ``path_length``,
``success``, ``collision`` and ``out_of_field``. Stable-Baselines3 and other gymnasium users train on it
unchanged; batched gymnasium users get :class:`~rsac_rl.envs.vector_env.AgriFieldVectorEnv` from
``gymnasium.make_vec("rsac_rl/AgriField-v0", num_envs=N)``, and TorchRL users :class:`FieldEnv` directly.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch

from rsac_rl.envs.field_env import FieldEnv


class AgriFieldGymEnv(gym.Env):
    """gymnasium ``Env`` over a one-robot :class:`FieldEnv` (keyword arguments as ``FieldEnv``'s).

    Shapes: observation ``(5 + 2 * lidar_rays,)`` float32 in ``[-2, 2]``; action ``(2,)`` float32 or an int.
    A step calls the env's pure step (:func:`rsac_rl.envs.step.env_step`) on tensors, without TensorDicts,
    and converts its results to numpy once.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, render_mode: str | None = None, **env_kwargs: Any) -> None:
        env_kwargs.pop("num_envs", None)
        self._env = FieldEnv(num_envs=1, **env_kwargs)
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(-2.0, 2.0, shape=(self._env.obs_dim,), dtype=np.float32)
        self._continuous = self._env.action_mode == "continuous"
        if self._continuous:
            self.action_space: gym.Space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        else:
            self.action_space = gym.spaces.Discrete(self._env.num_headings)
        self._started = False
        self._all = torch.zeros(1, dtype=torch.long)

    @property
    def field_env(self) -> FieldEnv:
        """The underlying one-robot :class:`FieldEnv`."""
        return self._env

    @staticmethod
    def _pack(out: dict[str, torch.Tensor]) -> list[float]:
        """position (2), target (2), path_length, success, collision, out_of_field as one list (one copy)."""
        flags = torch.cat([out["success"], out["collision"], out["out_of_field"]], -1).float()
        return torch.cat([out["position"], out["target"], out["path_length"], flags], -1)[0].tolist()

    @staticmethod
    def _info(v: list[float]) -> dict[str, Any]:
        return {
            "position": np.array(v[0:2], dtype=np.float32),
            "target": np.array(v[2:4], dtype=np.float32),
            "path_length": v[4],
            "success": bool(v[5]),
            "collision": bool(v[6]),
            "out_of_field": bool(v[7]),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: observation ``(obs_dim,)`` and ``info`` (``seed`` re-seeds the env)."""
        super().reset(seed=seed)
        if seed is not None:
            self._env.set_seed(seed)
        self._env._reset_rows(self._all)
        out = self._env._reset_outputs()
        self._started = True
        return out["observation"][0].numpy(), self._info(self._pack(out))

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One step: observation ``(obs_dim,)``, reward, terminated, truncated and ``info``."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self._continuous:  # validated here, on numpy (check_action's test, without a tensor op)
            arr = np.asarray(action, dtype=np.float32).reshape(1, 2)
            if not np.isfinite(arr).all():
                raise ValueError("action contains NaN or inf")
            out = self._env._advance(torch.from_numpy(arr), checked=True)
        else:
            out = self._env._advance(torch.tensor([int(np.asarray(action).item())], dtype=torch.int64))
        v = torch.cat([out["reward"], out["terminated"], out["truncated"]], -1)[0].tolist()
        return out["observation"][0].numpy(), v[0], bool(v[1]), bool(v[2]), self._info(self._pack(out))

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
        state = self._env._s
        for x, y, w, h in state["obstacles"][0].tolist():
            ax.add_patch(Rectangle((x, y), w, h, color="0.4"))
        ax.plot(*state["position"][0].tolist(), "bo")
        ax.plot(*state["target"][0].tolist(), "r*")
        ax.set_xlim(0, self._env.width)
        ax.set_ylim(0, self._env.height)
        canvas.draw()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()
