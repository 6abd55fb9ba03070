"""A single-robot gymnasium view of :class:`~rsac_rl.envs.FieldEnv` (``rsac_rl/AgriField-v0``).

Same dynamics, one robot: observations are the flat ``observation`` vector, actions a ``Box(-1, 1, (2,))``
or ``Discrete(num_headings)`` by ``action=``; ``info`` carries ``position``, ``target``, ``path_length``,
``success``, ``collision`` and ``out_of_field``. Stable-Baselines3 and other gymnasium users train on it
unchanged; batched training should use :class:`FieldEnv` directly.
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
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, render_mode: str | None = None, **env_kwargs: Any) -> None:
        env_kwargs.pop("num_envs", None)
        self._env = FieldEnv(num_envs=1, **env_kwargs)
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(-2.0, 2.0, shape=(self._env.obs_dim,), dtype=np.float32)
        if self._env.action_mode == "continuous":
            self.action_space: gym.Space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        else:
            self.action_space = gym.spaces.Discrete(self._env.num_headings)
        self._td = None

    @property
    def field_env(self) -> FieldEnv:
        """The underlying one-robot :class:`FieldEnv`."""
        return self._env

    def _info(self, td) -> dict[str, Any]:
        return {
            "position": td["position"][0].numpy().copy(),
            "target": td["target"][0].numpy().copy(),
            "path_length": float(td["path_length"][0, 0]),
            "success": bool(td["success"][0, 0]),
            "collision": bool(td["collision"][0, 0]),
            "out_of_field": bool(td["out_of_field"][0, 0]),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: observation ``(obs_dim,)`` and ``info`` (``seed`` re-seeds the env)."""
        super().reset(seed=seed)
        if seed is not None:
            self._env.set_seed(seed)
        self._td = self._env.reset()
        return self._td["observation"][0].numpy().copy(), self._info(self._td)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One step: observation ``(obs_dim,)``, reward, terminated, truncated and ``info``."""
        if self._td is None:
            raise RuntimeError("call reset() before step()")
        if self._env.action_mode == "continuous":
            a = torch.as_tensor(np.asarray(action, dtype=np.float32)).reshape(1, 2)
        else:
            a = torch.as_tensor(int(np.asarray(action).item()), dtype=torch.int64).reshape(1)
        self._td["action"] = a
        nxt = self._env.step(self._td)["next"]
        self._td = nxt.exclude("reward", "done", "terminated", "truncated")
        return (
            nxt["observation"][0].numpy().copy(),
            float(nxt["reward"][0, 0]),
            bool(nxt["terminated"][0, 0]),
            bool(nxt["truncated"][0, 0]),
            self._info(nxt),
        )

    def render(self) -> np.ndarray | None:
        """An ``(H, W, 3)`` uint8 picture of the field (``render_mode="rgb_array"``), else None."""
        if self.render_mode != "rgb_array" or self._td is None:
            return None
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.patches import Rectangle

        fig, ax = plt.subplots(figsize=(3, 3), dpi=80)
        for x, y, w, h in self._td["obstacles"][0].tolist():
            ax.add_patch(Rectangle((x, y), w, h, color="0.4"))
        ax.plot(*self._td["position"][0].tolist(), "bo")
        ax.plot(*self._td["target"][0].tolist(), "r*")
        ax.set_xlim(0, self._env.width)
        ax.set_ylim(0, self._env.height)
        fig.canvas.draw()
        img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
        plt.close(fig)
        return img
