"""gymnasium views of FieldEnv: the one-robot env (checker, same numbers as FieldEnv), the batched vector env
(autoreset modes against FieldEnv for the same seed) and a short Stable-Baselines3 SAC run."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import rsac_rl  # noqa: F401  (registers the gymnasium id)
from rsac_rl.envs import FieldEnv
from rsac_rl.envs.vector_env import AgriFieldVectorEnv

KW = dict(dynamic=True, start="random", target="random", max_steps=40, seed=3)


def _actions(n: int, steps: int, seed: int = 0) -> torch.Tensor:
    return (torch.rand(steps, n, 2, generator=torch.Generator().manual_seed(seed)) * 2 - 1) * 1.3


@pytest.mark.parametrize("action", ["continuous", "discrete"])
def test_one_robot_env_passes_checker(action):
    env = gymnasium.make("rsac_rl/AgriField-v0", action=action, target=[500, 500])
    check_env(env.unwrapped, skip_render_check=True)


def test_one_robot_env_equals_field_env():
    gym_env = gymnasium.make("rsac_rl/AgriField-v0", **KW).unwrapped
    obs, info = gym_env.reset(seed=3)
    ref = FieldEnv(num_envs=1, **KW)
    td = ref.reset()
    assert np.array_equal(obs, td["observation"][0].numpy())
    for a in _actions(1, 120):
        obs, r, term, trunc, info = gym_env.step(a[0].numpy())
        td["action"] = a
        out, td_next = ref.step_and_maybe_reset(td)
        nxt = out["next"]
        assert np.array_equal(obs, nxt["observation"][0].numpy())
        assert r == nxt["reward"].item() and term == nxt["terminated"].item() and trunc == nxt["truncated"].item()
        assert info["path_length"] == nxt["path_length"].item()
        td = td_next
        if term or trunc:
            obs, _ = gym_env.reset()
            assert np.array_equal(obs, td["observation"][0].numpy())


def test_make_vec_returns_native_vector_env():
    venv = gymnasium.make_vec("rsac_rl/AgriField-v0", num_envs=5, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, AgriFieldVectorEnv)
    obs, infos = venv.reset(seed=0)
    assert obs.shape == (5, 37) and venv.single_observation_space.contains(obs[0])
    obs, rew, term, trunc, infos = venv.step(venv.action_space.sample())
    assert rew.shape == (5,) and term.dtype == bool and infos["position"].shape == (5, 2)


@pytest.mark.parametrize("discrete", [False, True])
def test_vector_same_step_equals_step_and_maybe_reset(discrete):
    N = 6
    kw = {**KW, "action": "discrete"} if discrete else KW
    venv = AgriFieldVectorEnv(num_envs=N, autoreset_mode=AutoresetMode.SAME_STEP, **kw)
    ref = FieldEnv(num_envs=N, **kw)
    obs, _ = venv.reset()
    td = ref.reset()
    assert np.array_equal(obs, td["observation"].numpy())
    ends = 0
    for t, a in enumerate(_actions(N, 150)):
        if discrete:
            a = (a[:, 0] * 4 + 4).long().clamp(0, 7)
        obs, rew, term, trunc, infos = venv.step(a.numpy())
        td["action"] = a
        out, td = ref.step_and_maybe_reset(td)
        nxt = out["next"]
        assert np.array_equal(obs, td["observation"].numpy()), t
        assert np.array_equal(rew, nxt["reward"][:, 0].double().numpy()), t
        assert np.array_equal(term, nxt["terminated"][:, 0].numpy()) and np.array_equal(
            trunc, nxt["truncated"][:, 0].numpy()
        )
        if "final_obs" in infos:
            done = infos["_final_obs"]
            assert np.array_equal(infos["final_obs"][done], nxt["observation"].numpy()[done])
            ends += int(done.sum())
    assert ends > 0


def test_vector_next_step_autoreset():
    """NEXT_STEP: identical to FieldEnv until an episode ends; the next step returns the reset observation,
    reward 0 and no flags (as FieldEnv.step followed by a reset of the robots that had finished)."""
    N = 6
    venv = AgriFieldVectorEnv(num_envs=N, **KW)
    ref = FieldEnv(num_envs=N, **KW)
    obs, _ = venv.reset()
    td = ref.reset()
    pending = torch.zeros(N, 1, dtype=torch.bool)
    resets = 0
    for t, a in enumerate(_actions(N, 150)):
        obs, rew, term, trunc, _ = venv.step(a.numpy())
        td["action"] = a
        nxt = ref.step(td)["next"]
        reward, flags = nxt["reward"][:, 0].clone(), nxt["terminated"][:, 0] | nxt["truncated"][:, 0]
        td = nxt.exclude("reward", "done", "terminated", "truncated")
        if pending.any():
            td["_reset"] = pending
            td = ref.reset(td)
            reward[pending[:, 0]] = 0.0
            flags = flags & ~pending[:, 0]
            resets += int(pending.sum())
        assert np.array_equal(obs, td["observation"].numpy()), t
        assert np.array_equal(rew, reward.double().numpy()), t
        assert np.array_equal(term | trunc, flags.numpy()), t
        pending = torch.as_tensor(term | trunc).unsqueeze(-1)
    assert resets > 0


def test_vector_partial_reset_mask():
    venv = AgriFieldVectorEnv(num_envs=4, autoreset_mode="Disabled", **KW)
    obs0, _ = venv.reset(seed=1)
    obs1, *_ = venv.step(np.zeros((4, 2), dtype=np.float32))
    mask = np.array([True, False, True, False])
    obs2, _ = venv.reset(options={"reset_mask": mask})
    assert np.array_equal(obs2[~mask], obs1[~mask]) and not np.array_equal(obs2[mask], obs1[mask])


def test_stable_baselines3_sac_trains():
    sb3 = pytest.importorskip("stable_baselines3")
    torch.set_num_threads(1)
    env = gymnasium.make("rsac_rl/AgriField-v0", lidar_rays=4, max_steps=100)
    model = sb3.SAC(
        "MlpPolicy",
        env,
        learning_starts=100,
        batch_size=32,
        seed=0,
        device="cpu",
        policy_kwargs=dict(net_arch=[32, 32]),
        verbose=0,
    )
    model.learn(total_timesteps=300)
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action)
