"""Env throughput (dynamic obstacles, random starts and targets, 16 lidar rays). Prints one JSON object:

- ``field_env``: robot-steps/s of ``FieldEnv.step_and_maybe_reset`` (what a collector calls) at 1 and
  4,096 robots, eager and with ``compile=True`` (the whole pure step in one ``torch.compile`` graph);
- ``gym_one_robot``: steps/s of ``rsac_rl/AgriField-v0`` vs ``benchmarks/numpy_field_env.py`` (a plain
  numpy one-robot env of the same field), with their ratio;
- ``gym_vector``: robot-steps/s of ``gymnasium.make_vec("rsac_rl/AgriField-v0", num_envs=4096)`` and its
  share of FieldEnv's batched eager rate.

    python benchmarks/env_throughput.py [--quick] [--threads N]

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


def gym_rate(env: gymnasium.Env, seconds: float) -> float:
    """Steps/s of a one-robot gymnasium env under random actions (reset on episode end)."""
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (64, 2)).astype(np.float32)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, term, trunc, _ = env.step(actions[steps % 64])
        if term or trunc:
            env.reset()
        steps += 1
    return steps / (time.perf_counter() - t0)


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
    for n in (1, big):
        out["field_env"]["eager"][str(n)] = round(field_rate(n, False, secs))
        out["field_env"]["compiled"][str(n)] = round(field_rate(n, True, secs))
    ours = gym_rate(gymnasium.make("rsac_rl/AgriField-v0", **KW), secs)
    ours_c = gym_rate(gymnasium.make("rsac_rl/AgriField-v0", compile=True, **KW), secs)
    plain = gym_rate(NumpyFieldEnv(), secs)
    out["gym_one_robot"] = {
        "agrifield_eager": round(ours),
        "agrifield_compiled": round(ours_c),
        "numpy_env": round(plain),
        "ratio_eager": round(ours / plain, 2),
        "ratio_compiled": round(ours_c / plain, 2),
    }
    vec = vector_rate(big, secs)
    batched = out["field_env"]["eager"][str(big)]
    out["gym_vector"] = {str(big): round(vec), "share_of_field_env_eager": round(vec / batched, 2)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
