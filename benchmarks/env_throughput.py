"""Robot-steps per second of FieldEnv.step (eager and torch.compile'd physics) and of gymnasium's
SyncVectorEnv over the one-robot gymnasium env, static and dynamic, 16 lidar rays. Prints one JSON object.

    python benchmarks/env_throughput.py [--quick]
"""

from __future__ import annotations

import json
import platform
import sys
import time

import gymnasium
import torch

import rsac_rl  # noqa: F401
from rsac_rl.envs import FieldEnv


def field_rate(num_envs: int, dynamic: bool, compile: bool, seconds: float = 1.5) -> float:
    env = FieldEnv(num_envs=num_envs, dynamic=dynamic, start="random", target="random", compile=compile)
    td = env.reset()
    g = torch.Generator().manual_seed(0)
    actions = [torch.rand(num_envs, 2, generator=g) * 2 - 1 for _ in range(8)]
    for i in range(3):  # warm-up (and compilation)
        td["action"] = actions[i]
        _, td = env.step_and_maybe_reset(td)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        td["action"] = actions[steps % 8]
        _, td = env.step_and_maybe_reset(td)  # step + partial reset of finished robots, as a collector does
        steps += 1
    return steps * num_envs / (time.perf_counter() - t0)


def gym_vector_rate(num_envs: int, dynamic: bool, seconds: float = 1.5) -> float:
    venv = gymnasium.vector.SyncVectorEnv(
        [lambda: gymnasium.make("rsac_rl/AgriField-v0", dynamic=dynamic, start="random", target="random")] * num_envs
    )
    venv.reset(seed=0)
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        venv.step(venv.action_space.sample())
        steps += 1
    venv.close()
    return steps * num_envs / (time.perf_counter() - t0)


def main() -> None:
    quick = "--quick" in sys.argv
    sizes = [1, 256] if quick else [1, 256, 4096, 16384]
    out: dict = {
        "benchmark": "env_throughput",
        "unit": "robot-steps/s",
        "lidar_rays": 16,
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "machine": platform.processor() or platform.machine(),
        "field_env": {},
        "field_env_compiled": {},
        "gym_sync_vector": {},
    }
    for mode in ("static", "dynamic"):
        dyn = mode == "dynamic"
        out["field_env"][mode] = {str(n): round(field_rate(n, dyn, False)) for n in sizes}
        out["field_env_compiled"][mode] = {str(n): round(field_rate(n, dyn, True)) for n in sizes if n >= 4096}
        out["gym_sync_vector"][mode] = {str(n): round(gym_vector_rate(n, dyn)) for n in (1, 16)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
