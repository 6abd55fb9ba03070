"""rsac_rl: Residual-like Soft Actor-Critic path planning for agricultural robots (TorchRL + Hydra).

Importing the package registers the gymnasium environment ``rsac_rl/AgriField-v0`` (one robot, and with
``gymnasium.make_vec`` the batched :class:`~rsac_rl.envs.vector_env.AgriFieldVectorEnv`).
"""

import gymnasium as _gym

__version__ = "0.2.0"

if "rsac_rl/AgriField-v0" not in _gym.registry:
    _gym.register(
        id="rsac_rl/AgriField-v0",
        entry_point="rsac_rl.envs.gym_env:AgriFieldGymEnv",
        vector_entry_point="rsac_rl.envs.vector_env:AgriFieldVectorEnv",
        max_episode_steps=None,
    )
