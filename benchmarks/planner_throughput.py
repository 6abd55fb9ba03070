"""Planner throughput: plans per second for 1 and 1,024 robots, on the paper map and on random layouts.

Prints one JSON object. ``plan_batch`` is timed in float64 (the default) and float32; ``shortest_path``
(one robot, the whole path) for B = 1. On the paper map every robot shares the obstacles (``[K, 4]``, the
corner graph is built once per call); on random layouts every robot has its own field (``[B, K, 4]``),
as in dynamic mode where obstacles move every step.

    .venv/bin/python benchmarks/planner_throughput.py [--threads N] [--device cpu|cuda] [--seconds S]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable

import torch

from rsac_rl import paper
from rsac_rl.envs.layouts import RandomLayoutSpec, random_layout
from rsac_rl.planning import plan_batch, shortest_path

W, H = paper.FIELD_SIZE


def _rate(fn: Callable[[], object], robots: int, seconds: float, sync: Callable[[], None]) -> dict:
    fn()  # warm-up
    sync()
    calls, t0 = 0, time.perf_counter()
    while True:
        fn()
        calls += 1
        sync()
        dt = time.perf_counter() - t0
        if (dt >= seconds and calls >= 2) or dt >= 4 * seconds:
            break
    return {
        "plans_per_s": round(robots * calls / dt, 1),
        "ms_per_call": round(1e3 * dt / calls, 3),
        "calls": calls,
    }


def _free_points(n: int, obstacles: torch.Tensor, g: torch.Generator) -> torch.Tensor:
    """``n`` points outside the obstacles (``[n, K, 4]`` or ``[K, 4]``)."""
    obs = obstacles.expand(n, -1, -1) if obstacles.ndim == 2 else obstacles
    pts = torch.empty(n, 2, dtype=torch.float64)
    todo = torch.ones(n, dtype=torch.bool)
    while todo.any():
        cand = torch.rand(n, 2, generator=g, dtype=torch.float64) * torch.tensor([W, H], dtype=torch.float64)
        lo, hi = obs[..., :2], obs[..., :2] + obs[..., 2:]
        inside = ((cand.unsqueeze(1) > lo) & (cand.unsqueeze(1) < hi)).all(-1).any(-1)
        take = todo & ~inside
        pts[take] = cand[take]
        todo &= ~take
    return pts


def _measure(inputs: dict, big: int, dev: torch.device, seconds: float, sync: Callable[[], None]) -> dict:
    results: dict[str, dict] = {}
    for name, (obs, s, t) in inputs.items():
        for b in (1, big):
            for dtype in (torch.float64, torch.float32):
                o = obs if obs.ndim == 2 else obs[:b]
                o_, s_, t_ = (v.to(dev, dtype) for v in (o, s[:b], t[:b]))
                key = f"{name}/plan_batch/B={b}/{str(dtype).removeprefix('torch.')}"
                results[key] = _rate(
                    lambda o_=o_, s_=s_, t_=t_, dtype=dtype: plan_batch(s_, t_, o_, W, H, dtype=dtype),
                    b,
                    seconds,
                    sync,
                )
        o1 = obs if obs.ndim == 2 else obs[0]
        s1, t1 = s[0].tolist(), t[0].tolist()
        results[f"{name}/shortest_path/B=1"] = _rate(
            lambda o1=o1, s1=s1, t1=t1: shortest_path(s1, t1, o1, W, H), 1, seconds, lambda: None
        )
    return results


def _expert_rate(seconds: float) -> dict:
    """Robot-steps/s of the expert (re-planning every step) acting in FieldEnv with moving obstacles."""
    from rsac_rl.envs import FieldEnv
    from rsac_rl.planning.expert import ExpertPolicy

    out = {}
    for n in (1, 256, 1024):
        env = FieldEnv(num_envs=n, dynamic=True, start="random", target="random")
        expert = ExpertPolicy.for_env(env, clearance=5.0)
        td = env.reset()
        steps, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds or steps < 3:
            expert(td)
            _, td = env.step_and_maybe_reset(td)
            steps += 1
        out[str(n)] = round(steps * n / (time.perf_counter() - t0))
    return {"threads": 1, "robots": out}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--threads",
        type=int,
        nargs="*",
        default=None,
        help="torch thread counts to time (default: torch's default, then 1 if that differs)",
    )
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--seconds", type=float, default=1.0, help="time per measurement")
    ap.add_argument("--batch", type=int, default=1024)
    args = ap.parse_args(argv)
    default_threads = torch.get_num_threads()
    threads = args.threads or sorted({default_threads, 1}, reverse=True)
    dev = torch.device(args.device)
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)
    g = torch.Generator().manual_seed(0)
    spec = RandomLayoutSpec()
    t_start = time.perf_counter()

    paper_obs = torch.tensor(paper.OBSTACLES, dtype=torch.float64)
    big = args.batch
    rnd_obs = torch.stack([random_layout(10_000 + i, spec).obstacle_tensor(torch.float64) for i in range(big)])
    inputs = {
        "paper": (paper_obs, _free_points(big, paper_obs, g), _free_points(big, paper_obs, g)),
        "random": (rnd_obs, _free_points(big, rnd_obs, g), _free_points(big, rnd_obs, g)),
    }
    results: dict[str, dict] = {}
    for n_threads in threads:
        torch.set_num_threads(n_threads)
        results[f"threads={n_threads}"] = _measure(inputs, big, dev, args.seconds, sync)
    torch.set_num_threads(1)
    results["expert_dynamic_steps_per_s"] = _expert_rate(args.seconds)
    torch.set_num_threads(default_threads)

    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    out = {
        "benchmark": "planner_throughput",
        "commit": commit,
        "device": str(dev) if dev.type != "cuda" else torch.cuda.get_device_name(dev),
        "torch_threads": threads,
        "torch_default_threads": default_threads,
        "cpu_count": os.cpu_count(),
        "load_average_1m": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
        "torch": torch.__version__,
        "python": platform.python_version(),
        "obstacles_per_field": len(paper.OBSTACLES),
        "segments_per_robot": "4K(4K-1)/2 + 8K + 1 (corner pairs built once when shared)",
        "results": results,
        "wall_s": round(time.perf_counter() - t_start, 1),
    }
    json.dump(out, sys.stdout, indent=1)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
