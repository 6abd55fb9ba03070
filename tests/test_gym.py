"""gymnasium views of FieldEnv: the one-robot env (checker; the same bits as FieldEnv in every mode, with the
default numpy step and FieldEnv's torch step; the compiled step within float32 round-off), the batched
vector env (autoreset modes against FieldEnv for the same seed) and a short Stable-Baselines3 SAC run."""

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


#: The modes every backend must match FieldEnv in (static / dynamic, continuous / discrete, and a random
#: field with a round robot, whose obstacles are inflated).
MODES = {
    "static-continuous": dict(dynamic=False),
    "dynamic-continuous": dict(dynamic=True),
    "static-discrete": dict(dynamic=False, action="discrete"),
    "dynamic-discrete": dict(dynamic=True, action="discrete", num_headings=16),
    "random-field-round-robot": dict(dynamic=True, layout="random", robot_radius=2.0),
}


def _bits(x) -> list[int]:
    """float32 values as their bit patterns (so -0.0 and 0.0 differ, and NaN equals itself)."""
    return np.asarray(x, dtype=np.float32).view(np.int32).ravel().tolist()


def _same_as_field_env(gym_env, kw: dict, seed: int, steps: int) -> int:
    """Step the gym env and FieldEnv(num_envs=1, seed=seed) side by side under the same actions (random, some
    beyond the action box, every 5th a push along an axis into the walls) with resets; assert the same bits
    in observations, rewards and info, the same flags; return the number of finished episodes."""
    discrete = kw.get("action") == "discrete"
    obs, info = gym_env.reset(seed=seed)
    ref = FieldEnv(num_envs=1, **{**kw, "seed": seed})
    td = ref.reset()
    assert _bits(obs) == _bits(td["observation"][0])
    ends = 0
    g = torch.Generator().manual_seed(seed)
    for t in range(steps):
        if discrete:
            a = torch.randint(0, ref.num_headings, (1,), generator=g)
        elif t % 5 == 4:
            a = torch.tensor([[3.0, 0.0]]) * (1 - 2 * (t // 5 % 2)) if t % 10 else torch.tensor([[0.0, -3.0]])
        else:
            a = (torch.rand(1, 2, generator=g) * 2 - 1) * 1.3
        obs, r, term, trunc, info = gym_env.step(int(a[0]) if discrete else a[0].numpy())
        td["action"] = a
        out, td = ref.step_and_maybe_reset(td)
        nxt = out["next"]
        assert _bits(obs) == _bits(nxt["observation"][0]), t
        assert _bits(r) == _bits(nxt["reward"]) and isinstance(r, float), t
        assert (term, trunc) == (nxt["terminated"].item(), nxt["truncated"].item()), t
        for k in ("position", "target", "path_length"):
            assert _bits(info[k]) == _bits(nxt[k][0]), (t, k)
        assert all(info[k] is nxt[k].item() for k in ("success", "collision", "out_of_field")), t
        if term or trunc:
            ends += 1
            obs, _ = gym_env.reset()
            assert _bits(obs) == _bits(td["observation"][0])
    return ends


@pytest.mark.parametrize("backend", ["numpy", "torch"])
@pytest.mark.parametrize("mode", list(MODES))
def test_one_robot_env_equals_field_env(mode, backend):
    """The default step (numpy, on the CPU) and FieldEnv's own (torch): FieldEnv(num_envs=1)'s bits."""
    kw = {**KW, **MODES[mode]}
    gym_env = gymnasium.make("rsac_rl/AgriField-v0", backend=backend, **kw).unwrapped
    assert gym_env.backend == backend and not gym_env.compiled
    assert _same_as_field_env(gym_env, kw, 3, 150) >= 3  # time limits (max_steps 40) and collisions


@pytest.mark.parametrize("mode", list(MODES))
def test_the_numpy_step_checks_out_here_and_torch_steps_where_it_would_not(mode, monkeypatch):
    """The construction-time check (lean_check.matches_torch) passes on this machine in every mode; where it
    fails (another CPU's rounding), the default is FieldEnv's torch step."""
    import rsac_rl.envs.gym_env as gym_env

    kw = {**KW, **MODES[mode]}
    assert gymnasium.make("rsac_rl/AgriField-v0", **kw).unwrapped.backend == "numpy"
    monkeypatch.setattr(gym_env, "matches_torch", lambda env: False)
    assert gymnasium.make("rsac_rl/AgriField-v0", **kw).unwrapped.backend == "torch"


def test_numpy_backend_is_the_default_and_syncs_the_field_env():
    env = gymnasium.make("rsac_rl/AgriField-v0", **KW).unwrapped
    assert env.backend == "numpy"
    obs0, _ = env.reset(seed=5)
    keep = obs0.copy()
    obs1, *_ = env.step(np.array([1.0, 0.0], dtype=np.float32))
    env.step(np.array([0.0, 1.0], dtype=np.float32))
    assert np.array_equal(obs0, keep) and not np.array_equal(obs0, obs1)  # each step returns a new array
    s = env.field_env._s
    assert s["steps"].item() == 2 and s["steps"].dtype == torch.int64
    assert s["position"].shape == (1, 2) and s["obstacles"].shape == (1, 8, 4) and s["lidar"].shape == (1, 16)
    *_, info = env.step(np.array([0.0, 0.0], dtype=np.float32))
    np.testing.assert_array_equal(env.field_env._s["position"][0].numpy(), info["position"])
    with pytest.raises(ValueError, match="NaN"):
        env.step(np.array([np.nan, 0.0], dtype=np.float32))
    with pytest.raises(ValueError, match="backend"):
        gymnasium.make("rsac_rl/AgriField-v0", backend="jax")


def _trajectories_match(gym_env, kw: dict, seed: int, steps: int, discrete: bool = False) -> int:
    """Step the gym env and FieldEnv(num_envs=1, seed=seed) side by side under the same random actions
    (resets included); assert equal outputs and return the number of finished episodes.

    Tolerances are float32 round-off of a compiled kernel against eager torch: observations (in [-2, 2])
    1e-5; positions and path lengths 1e-5 relative (one ulp of 500 is 3e-5 field units); rewards 5e-5,
    as a reward is a difference of distances divided by step_length (one ulp of 600 / 5 = 1.2e-5);
    flags exactly."""
    obs, info = gym_env.reset(seed=seed)
    ref = FieldEnv(num_envs=1, **{**kw, "seed": seed})
    td = ref.reset()
    np.testing.assert_allclose(obs, td["observation"][0].numpy(), atol=1e-5, rtol=0)
    ends = 0
    for a in _actions(1, steps, seed):
        a = (a[:, 0] * 4 + 4).long().clamp(0, 7) if discrete else a
        obs, r, term, trunc, info = gym_env.step(a[0].numpy())
        td["action"] = a
        out, td = ref.step_and_maybe_reset(td)
        nxt = out["next"]
        np.testing.assert_allclose(obs, nxt["observation"][0].numpy(), atol=1e-5, rtol=0)
        assert abs(r - nxt["reward"].item()) <= 5e-5
        assert (term, trunc) == (nxt["terminated"].item(), nxt["truncated"].item())
        for k in ("position", "target"):
            np.testing.assert_allclose(info[k], nxt[k][0].numpy(), atol=1e-5, rtol=1e-5)
        assert info["path_length"] == pytest.approx(nxt["path_length"].item(), rel=1e-5, abs=1e-5)
        assert all(info[k] == nxt[k].item() for k in ("success", "collision", "out_of_field"))
        if term or trunc:
            ends += 1
            obs, _ = gym_env.reset()
            np.testing.assert_allclose(obs, td["observation"][0].numpy(), atol=1e-5, rtol=0)
    return ends


@pytest.fixture(scope="module")
def compiled_env():
    """The AOTInductor fast path (compiled once per machine: ~20 s the first time, then loaded from disk)."""
    return gymnasium.make("rsac_rl/AgriField-v0", compile=True, **KW).unwrapped


@pytest.mark.slow  # an AOTInductor build from a cold cache (~20-90 s): make test-slow
def test_compiled_one_robot_env_equals_field_env(compiled_env):
    """Same math as env_step: 4 seeds x 250 random steps (some beyond the action box, resets at the
    40-step time limit and on collisions) against the eager FieldEnv."""
    assert compiled_env.compiled
    ends = sum(_trajectories_match(compiled_env, KW, seed, 250) for seed in (0, 1, 2, 3))
    assert ends >= 4 * 6  # at least the time limits: 250 steps at max_steps=40


@pytest.mark.slow  # an AOTInductor build from a cold cache (~20-90 s): make test-slow
def test_compiled_env_outputs_stay_valid_and_sync_back(compiled_env):
    """Returned observations are views of a step's own buffer (the next step never overwrites them), and
    the FieldEnv under the gym env sees the compiled path's state."""
    obs0, _ = compiled_env.reset(seed=5)
    keep = obs0.copy()
    obs1, _, _, _, info = compiled_env.step(np.array([1.0, 0.0], dtype=np.float32))
    compiled_env.step(np.array([0.0, 1.0], dtype=np.float32))
    assert np.array_equal(obs0, keep) and not np.array_equal(obs0, obs1)
    s = compiled_env.field_env._s
    assert s["steps"].item() == 2 and s["steps"].dtype == torch.int64
    assert s["position"].shape == (1, 2) and s["obstacles"].shape == (1, 8, 4)
    _, _, _, _, info2 = compiled_env.step(np.array([0.0, 0.0], dtype=np.float32))
    np.testing.assert_array_equal(compiled_env.field_env._s["position"][0].numpy(), info2["position"])
    with pytest.raises(ValueError, match="NaN"):
        compiled_env.step(np.array([np.nan, 0.0], dtype=np.float32))


@pytest.mark.slow  # an AOTInductor build from a cold cache (~20-90 s): make test-slow
def test_compiled_env_without_the_private_boxed_call_gives_the_same_steps(compiled_env, monkeypatch):
    """``loader.boxed_run`` is not public API: without it the package's own call is used, same outputs."""
    from rsac_rl.envs import aot

    load = torch._inductor.aoti_load_package

    class Public:  # the package as a torch without ``loader.boxed_run`` would expose it
        def __init__(self, path: str) -> None:
            self.runner = load(path)

        def __call__(self, *xs):
            return self.runner(*xs)

    monkeypatch.setattr(aot, "_COMPILED", {})
    monkeypatch.setattr(torch._inductor, "aoti_load_package", Public)
    public = gymnasium.make("rsac_rl/AgriField-v0", compile=True, **KW).unwrapped
    a, _ = public.reset(seed=4)
    b, _ = compiled_env.reset(seed=4)
    for act in np.random.default_rng(0).uniform(-1, 1, (60, 2)).astype(np.float32):
        out_a, out_b = public.step(act), compiled_env.step(act)
        np.testing.assert_array_equal(out_a[0], out_b[0])
        assert out_a[1:4] == out_b[1:4]
        if out_a[2] or out_a[3]:
            public.reset(seed=5), compiled_env.reset(seed=5)


@pytest.mark.slow  # an AOTInductor build from a cold cache (~20-90 s): make test-slow
def test_compiled_env_passes_checker(compiled_env):
    check_env(compiled_env, skip_render_check=True)


@pytest.mark.slow
def test_compiled_discrete_static_env_equals_field_env():
    """The discrete, static-field variant of the fast path (its own compilation)."""
    kw = {**KW, "dynamic": False, "action": "discrete"}
    env = gymnasium.make("rsac_rl/AgriField-v0", compile=True, **kw).unwrapped
    assert sum(_trajectories_match(env, kw, seed, 200, discrete=True) for seed in (0, 1)) > 0
    with pytest.raises(ValueError, match="heading index"):
        env.step(8)


def test_default_env_equals_field_env_many_seeds():
    gym_env = gymnasium.make("rsac_rl/AgriField-v0", **KW).unwrapped
    assert sum(_same_as_field_env(gym_env, KW, seed, 120) for seed in (4, 7)) > 0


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


def test_compile_failure_falls_back_to_the_eager_step(monkeypatch):
    import rsac_rl.envs.gym_env as gym_env

    def broken(*a, **k):
        raise RuntimeError("no C++ compiler")

    monkeypatch.setattr(gym_env, "_aot_compiled", broken)
    env = gymnasium.make("rsac_rl/AgriField-v0", compile=True, **KW).unwrapped
    assert not env.compiled and env.backend == "numpy"
    obs, _ = env.reset(seed=0)
    assert env.step(np.array([1.0, 0.0], dtype=np.float32))[0].shape == obs.shape
