"""Whether :func:`~rsac_rl.envs.lean_step.lean_step` gives ``env_step``'s bits for a config on this machine.

The numpy step reproduces torch's float32 rounding and its signed-zero tie rules as they are on x86 (AVX2 /
AVX-512); another CPU, or another torch build, may round a norm or break a tie differently. The gym env runs
:func:`matches_torch` once per construction (~24 steps, a few ms) and steps with FieldEnv's own torch step
where it fails.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from rsac_rl.envs.lean_step import F32, LeanConsts, LeanState, lean_step, obstacle_trig
from rsac_rl.envs.step import env_step

if TYPE_CHECKING:
    from rsac_rl.envs.field_env import FieldEnv

__all__ = ["matches_torch"]


def matches_torch(env: FieldEnv, steps: int = 24) -> bool:
    """Whether :func:`lean_step` gives ``env_step``'s bits for ``env``'s config on this machine: ``steps``
    steps from states at the field's corners and walls and beside obstacles (from a generator of its own:
    ``env``'s generator and state are left alone), with moves along the axes and beyond the action box."""
    g = torch.Generator().manual_seed(0)
    c, discrete, K = LeanConsts.from_env(env), env.action_mode == "discrete", env.num_obstacles
    w, h = env.width, env.height
    spots = [(0.0, 0.0), (0.0, h), (w, 0.0), (w, h), (w / 2, 0.0), (0.0, h / 2), (w, h / 2), (w / 2, h)]
    boxes = env._s["obstacles"][0]
    spots += [(float(x), float(y)) for x, y in boxes[:, :2].tolist()]  # obstacles' lower-left corners
    for i in range(steps):
        x, y = spots[i % len(spots)] if i < 2 * len(spots) else (torch.rand(2, generator=g) * env._field).tolist()
        state = {**env._s, "position": torch.tensor([[x, y]]), "steps": torch.full((1, 1), i % max(env.max_steps, 1))}
        state["dist"] = (state["target"] - state["position"]).norm(dim=-1)
        state["lidar"] = torch.rand(1, env.lidar_rays, generator=g) * env.lidar_range
        axis = torch.tensor([[(-1.0) ** i * 2, 0.0]] if i % 2 else [[0.0, (-1.0) ** (i // 2) * 2]])
        action = torch.randint(0, env.num_headings, (1,), generator=g) if discrete else axis
        theta = torch.rand(1, K, generator=g) if env._cfg.moving else None
        new, out = env_step(state, action, theta, env._tables, env._cfg)
        a = int(action[0]) if discrete else action[0].numpy()
        trig = None if theta is None else obstacle_trig(theta)
        lean, obs, reward, term, trunc = lean_step(LeanState.from_torch(state), a, trig, c, discrete)
        got = (*_bits(obs), *_bits(np.float32(reward)), *_bits(lean.lidar), *_bits(lean.boxes.T), term, trunc)
        got += (*_bits(np.array([lean.px, lean.py, lean.path_length, lean.dist], dtype=F32)), lean.steps)
        want = (*_bits(out["observation"]), *_bits(out["reward"]), *_bits(new["lidar"]), *_bits(new["obstacles"]))
        want += (bool(out["terminated"]), bool(out["truncated"]))
        want += (*_bits(torch.cat([new["position"][0], new["path_length"][0], new["dist"]])), int(new["steps"]))
        if got != want:
            return False
    return True


def _bits(x: np.ndarray | torch.Tensor) -> list[int]:
    """float32 values as their bit patterns (``-0.0`` and ``0.0`` differ)."""
    a = x.numpy() if isinstance(x, torch.Tensor) else np.asarray(x, dtype=F32)
    return a.astype(F32).view(np.int32).ravel().tolist()
