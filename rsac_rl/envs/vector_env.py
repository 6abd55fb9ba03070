"""A native batched gymnasium ``VectorEnv`` over :class:`~rsac_rl.envs.FieldEnv` (``N`` robots in one env).

``gymnasium.make_vec("rsac_rl/AgriField-v0", num_envs=N)`` (``vectorization_mode="vector_entry_point"``,
the default for this id) returns it: one batched tensor step for all robots instead of ``N`` one-robot envs.
Autoreset follows gymnasium 1.x (``autoreset_mode``):

- ``NEXT_STEP`` (default): a robot whose episode ended is reset by the next ``step``, which returns its
  first observation with reward 0 and both flags False (its action is ignored).
- ``SAME_STEP``: it is reset in the step that ended the episode; ``infos["final_obs"]`` (``[N, obs_dim]``,
  masked by ``infos["_final_obs"]``) holds the last observation. This is exactly what TorchRL's
  ``FieldEnv.step_and_maybe_reset`` does, so both give the same numbers for the same seed.
- ``DISABLED``: no reset; call ``reset(options={"reset_mask": mask})``.

Threads: the ``FieldEnv`` it builds sets torch's intra-op threads by :mod:`rsac_rl.threads`'s rule (1 unless
the user chose: ``threads=``, ``RSAC_THREADS``, ``OMP_NUM_THREADS``, ``torch.set_num_threads``); with torch's
default of one per core, 256 robots ran 37x slower beside a busy core (``benchmarks/first_contact.py``).

Shapes: observations ``(N, 5 + 2R)`` float32, rewards ``(N,)`` float64, terminations and truncations
``(N,)`` bool; ``infos`` hold ``position``, ``target`` ``(N, 2)``, ``path_length``, ``success``,
``collision``, ``out_of_field`` ``(N,)``, each with its ``_key`` mask (all True).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from rsac_rl.envs.field_env import FieldEnv

__all__ = ["AgriFieldVectorEnv"]

_INFO_KEYS = ("position", "target", "path_length", "success", "collision", "out_of_field")


class AgriFieldVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` robots of one :class:`FieldEnv` (other keyword arguments as ``FieldEnv``'s).

    Args:
        num_envs: the number of robots ``N``.
        autoreset_mode: an :class:`gymnasium.vector.AutoresetMode` or its value (module docstring).
    """

    def __init__(
        self,
        num_envs: int = 1,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **env_kwargs: Any,
    ) -> None:
        env_kwargs.pop("max_episode_steps", None)  # the env truncates at env.max_steps itself
        self._env = FieldEnv(num_envs=num_envs, **env_kwargs)
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        self.metadata = {"autoreset_mode": self.autoreset_mode, "render_modes": []}
        self.single_observation_space = gym.spaces.Box(-2.0, 2.0, shape=(self._env.obs_dim,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        if self._env.action_mode == "continuous":
            self.single_action_space: gym.Space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        else:
            self.single_action_space = gym.spaces.Discrete(self._env.num_headings)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._obs: torch.Tensor | None = None
        self._pending = torch.zeros(num_envs, dtype=torch.bool)  # NEXT_STEP: reset at the next step
        self._true = np.ones(num_envs, dtype=bool)

    @property
    def field_env(self) -> FieldEnv:
        """The underlying batched :class:`FieldEnv`."""
        return self._env

    def _infos(self, out: dict[str, torch.Tensor]) -> dict[str, Any]:
        infos: dict[str, Any] = {}
        for k in _INFO_KEYS:
            v = out[k].numpy()
            infos[k] = v.copy() if v.shape[-1] == 2 else v[:, 0].copy()
            infos["_" + k] = self._true
        return infos

    def _reset_where(self, mask: torch.Tensor, obs: torch.Tensor) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """Reset the robots ``mask`` ``[N]``; their first observations replace their rows of ``obs``."""
        self._env._reset_rows(mask.nonzero().squeeze(-1))
        out = self._env._reset_outputs()
        return torch.where(mask.unsqueeze(-1), out["observation"], obs), out

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Reset every robot (or those of ``options["reset_mask"]``, ``(N,)`` bool); ``seed`` re-seeds."""
        if seed is not None:
            self._env.set_seed(int(seed if isinstance(seed, int) else seed[0]))
        mask = (options or {}).get("reset_mask")
        if mask is None or self._obs is None:
            mask_t = torch.ones(self.num_envs, dtype=torch.bool)
            prev = torch.zeros(self.num_envs, self._env.obs_dim)
        else:
            mask_t, prev = torch.as_tensor(np.asarray(mask, dtype=bool)), self._obs
        self._obs, out = self._reset_where(mask_t, prev)
        self._pending = self._pending & ~mask_t
        return self._obs.numpy(), self._infos(out)

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        """Step every robot: observations, rewards, terminations, truncations, infos (module docstring)."""
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        if self._env.action_mode == "continuous":
            a = torch.from_numpy(np.asarray(actions, dtype=np.float32).reshape(self.num_envs, 2))
        else:
            a = torch.from_numpy(np.asarray(actions, dtype=np.int64).reshape(self.num_envs))
        out = self._env._advance(a)
        obs, reward, term, trunc = (
            out["observation"],
            out["reward"][:, 0],
            out["terminated"][:, 0],
            out["truncated"][:, 0],
        )
        infos: dict[str, Any] = {}
        if self.autoreset_mode == AutoresetMode.NEXT_STEP and bool(self._pending.any()):
            mask = self._pending
            obs, reset_out = self._reset_where(mask, obs)
            out = {k: torch.where(mask.view(-1, 1), reset_out[k], out[k]) for k in _INFO_KEYS}
            reward = torch.where(mask, 0.0, reward)
            term, trunc = term & ~mask, trunc & ~mask
        done = term | trunc
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._pending = done
        elif self.autoreset_mode == AutoresetMode.SAME_STEP and bool(done.any()):
            infos["final_obs"], infos["_final_obs"] = obs.numpy().copy(), done.numpy().copy()
            infos["final_info"] = self._infos(out)
            obs, out = self._reset_where(done, obs)
        self._obs = obs
        infos.update(self._infos(out))
        return obs.numpy(), reward.numpy().astype(np.float64), term.numpy().copy(), trunc.numpy().copy(), infos
