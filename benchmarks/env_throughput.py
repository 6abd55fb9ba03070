"""Env throughput (dynamic obstacles, random starts and targets, 16 lidar rays). Prints one JSON object:

- ``field_env``: robot-steps/s of ``FieldEnv.step_and_maybe_reset`` (what a collector calls) at 1 and
  4,096 robots, eager and with ``compile=True`` (the whole pure step in one compiled graph: an AOTInductor package);
- ``gym_one_robot``: steps/s of ``rsac_rl/AgriField-v0`` (eager, and ``compile=True``: the one-robot
  step compiled ahead of time by AOTInductor) vs ``benchmarks/numpy_field_env.py`` (a plain numpy
  one-robot env of the same field), measured interleaved, with their ratios and microseconds per step;
- ``gym_vector``: robot-steps/s of ``gymnasium.make_vec("rsac_rl/AgriField-v0", num_envs=4096)`` and its
  share of FieldEnv's batched eager rate.

    python benchmarks/env_throughput.py [--quick] [--threads N] [--only gym]

Threads default to 1 (``torch.set_num_threads``): on a shared 2-core machine a second intra-op thread
mostly waits. Compare ratios within one run; absolute figures are noisy there.
"""

from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path

import gymnasium
import numpy as np
import torch

import rsac_rl  # noqa: F401
from rsac_rl.envs import FieldEnv

sys.path.insert(0, str(Path(__file__).parent))
from numpy_field_env import NumpyFieldEnv  # noqa: E402

KW = dict(dynamic=True, start="random", target="random", lidar_rays=16)


def field_rate(num_envs: int, compile: bool, seconds: float) -> float:
    """Robot-steps/s of ``step_and_maybe_reset`` (step + partial reset of finished robots)."""
    env = FieldEnv(num_envs=num_envs, compile=compile, **KW)
    td = env.reset()
    g = torch.Generator().manual_seed(0)
    actions = [torch.rand(num_envs, 2, generator=g) * 2 - 1 for _ in range(8)]
    for i in range(3):  # warm-up (and compilation)
        td["action"] = actions[i]
        _, td = env.step_and_maybe_reset(td)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        td["action"] = actions[steps % 8]
        _, td = env.step_and_maybe_reset(td)
        steps += 1
    return steps * num_envs / (time.perf_counter() - t0)


def gym_rates(envs: dict[str, gymnasium.Env], seconds: float, rounds: int = 10) -> dict[str, float]:
    """Steps/s of one-robot gymnasium envs under random actions (reset on episode end), measured
    interleaved: ``rounds`` turns of ``seconds / rounds`` each per env, so load changes hit all alike."""
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (64, 2)).astype(np.float32)
    steps = dict.fromkeys(envs, 0)
    spent = dict.fromkeys(envs, 0.0)
    for env in envs.values():
        env.reset(seed=0)
        for a in actions[:8]:  # warm-up
            env.step(a)
    for _ in range(rounds):
        for name, env in envs.items():
            n, t0 = steps[name], time.perf_counter()
            while time.perf_counter() - t0 < seconds / rounds:
                _, _, term, trunc, _ = env.step(actions[n % 64])
                if term or trunc:
                    env.reset()
                n += 1
            spent[name] += time.perf_counter() - t0
            steps[name] = n
    return {name: steps[name] / spent[name] for name in envs}


def gym_one_robot(seconds: float) -> dict:
    """``rsac_rl/AgriField-v0`` (eager, and ``compile=True``: AOTInductor) against the numpy env."""
    t0 = time.perf_counter()
    compiled = gymnasium.make("rsac_rl/AgriField-v0", compile=True, **KW)  # compiled once, then from disk
    build_s = time.perf_counter() - t0
    envs = {"eager": gymnasium.make("rsac_rl/AgriField-v0", **KW), "compiled": compiled, "numpy": NumpyFieldEnv()}
    r = gym_rates(envs, 3 * seconds)
    return {
        "agrifield_eager": round(r["eager"]),
        "agrifield_compiled": round(r["compiled"]),
        "numpy_env": round(r["numpy"]),
        "ratio_eager": round(r["eager"] / r["numpy"], 2),
        "ratio_compiled": round(r["compiled"] / r["numpy"], 2),
        "us_per_step": {k: round(1e6 / v, 1) for k, v in r.items()},
        "compiled_build_s": round(build_s, 2),
    }


def vector_rate(num_envs: int, seconds: float) -> float:
    """Robot-steps/s of the native vector env (autoreset NEXT_STEP)."""
    venv = gymnasium.make_vec("rsac_rl/AgriField-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", **KW)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, (num_envs, 2)).astype(np.float32) for _ in range(8)]
    for i in range(3):
        venv.step(actions[i])
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        venv.step(actions[steps % 8])
        steps += 1
    return steps * num_envs / (time.perf_counter() - t0)


def main() -> None:
    quick = "--quick" in sys.argv
    threads = int(sys.argv[sys.argv.index("--threads") + 1]) if "--threads" in sys.argv else 1
    only = sys.argv[sys.argv.index("--only") + 1] if "--only" in sys.argv else None
    if only not in (None, "gym"):
        raise SystemExit(f"--only takes 'gym', got {only!r}")
    torch.set_num_threads(threads)
    secs = 1.0 if quick else 3.0
    big = 512 if quick else 4096
    out: dict = {
        "benchmark": "env_throughput",
        "unit": "robot-steps/s",
        "config": {**KW, "layout": "paper"},
        "torch": torch.__version__,
        "threads": threads,
        "machine": platform.processor() or platform.machine(),
        "field_env": {"eager": {}, "compiled": {}},
    }
    if only == "gym":
        del out["field_env"]
        out["gym_one_robot"] = gym_one_robot(secs)
        print(json.dumps(out, indent=1))
        return
    for n in (1, big):
        out["field_env"]["eager"][str(n)] = round(field_rate(n, False, secs))
        out["field_env"]["compiled"][str(n)] = round(field_rate(n, True, secs))
    out["gym_one_robot"] = gym_one_robot(secs)
    vec = vector_rate(big, secs)
    batched = out["field_env"]["eager"][str(big)]
    out["gym_vector"] = {str(big): round(vec), "share_of_field_env_eager": round(vec / batched, 2)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
