"""The TorchRL specs of :class:`~rsac_rl.envs.field_env.FieldEnv` (its TensorDict contract, in its docstring)."""

from __future__ import annotations

import torch
from torchrl.data import Bounded, Categorical, Composite, TensorSpec, Unbounded

__all__ = ["field_specs"]


def field_specs(
    n: int, k: int, obs_dim: int, action_mode: str, num_headings: int, steering: bool = False
) -> tuple[Composite, TensorSpec, TensorSpec, Composite]:
    """Observation, action, reward and done specs of ``n`` robots among ``k`` obstacles (``steering``: with
    ``heading`` ``[n, 1]`` and ``velocity`` ``[n, 2]``).

    Returns:
        ``(observation_spec, action_spec, reward_spec, done_spec)``; the action is ``[n, 2]`` in ``[-1, 1]``
        (``action_mode="continuous"``) or ``[n]`` heading indices below ``num_headings``.
    """
    flag = dict(n=2, dtype=torch.bool)
    observation = Composite(
        observation=Unbounded(shape=(n, obs_dim), dtype=torch.float32),
        position=Unbounded(shape=(n, 2), dtype=torch.float32),
        target=Unbounded(shape=(n, 2), dtype=torch.float32),
        obstacles=Unbounded(shape=(n, k, 4), dtype=torch.float32),
        path_length=Unbounded(shape=(n, 1), dtype=torch.float32),
        steps=Unbounded(shape=(n, 1), dtype=torch.int64),
        layout_seed=Unbounded(shape=(n, 1), dtype=torch.int64),
        success=Categorical(shape=(n, 1), **flag),
        collision=Categorical(shape=(n, 1), **flag),
        out_of_field=Categorical(shape=(n, 1), **flag),
        shape=(n,),
    )
    if steering:
        observation["heading"] = Unbounded(shape=(n, 1), dtype=torch.float32)
        observation["velocity"] = Unbounded(shape=(n, 2), dtype=torch.float32)
    if action_mode == "continuous":
        action: TensorSpec = Bounded(low=-1.0, high=1.0, shape=(n, 2), dtype=torch.float32)
    else:
        action = Categorical(n=num_headings, shape=(n,), dtype=torch.int64)
    reward = Unbounded(shape=(n, 1), dtype=torch.float32)
    done = Composite(
        done=Categorical(shape=(n, 1), **flag),
        terminated=Categorical(shape=(n, 1), **flag),
        truncated=Categorical(shape=(n, 1), **flag),
        shape=(n,),
    )
    return observation, action, reward, done
