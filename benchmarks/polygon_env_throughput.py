"""Polygon-field env throughput (issue 27). Prints ONE JSON object:

- ``paper_ab``: the paper map's ``FieldEnv`` at 4,096 robots (eager; dynamic obstacles, random starts and
  targets, 16 lidar rays) in this tree vs the tree of ``--before`` (a ``git worktree`` of the commit before
  the polygon step), each run in its own process, alternated (A B, B A, ...) over ``--rounds``; each run's
  figure is the median of ``--windows`` windows; ``ratio`` = median(now) / median(before) (target >= 0.9);
- ``polygon``: a 300 x 200 m non-convex field (12-vertex boundary) with 8 polygon obstacles of 8 edges
  each (64 obstacle edges + 12 boundary edges), 4,096 moving robots (robot radius 0.5 m, step 2 m, lidar
  16 rays x 30 m): eager (near pairs, :mod:`rsac_rl.envs.polygon_near`; target >= 0.3 M robot-steps/s) and
  compiled (``compile=True``: an AOTInductor package, built once, of the grid-culled dense forms of
  :mod:`rsac_rl.envs.polygon_dense`; target >= 1 M), alternated in one process, and the compiled step
  without lidar (what bounds it).

    python benchmarks/polygon_env_throughput.py [--before /tmp/before] [--rounds 5] [--windows 9]

Rates are robot-steps/s of ``step_and_maybe_reset`` with random actions. One intra-op thread (the project's
default), then ``two_threads``: eager and compiled with two (both cores here). On a shared
2-core machine figures spread widely between runs: compare within one run (``spread`` lists every run).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
PAPER_KW = dict(dynamic=True, start="random", target="random", lidar_rays=16)
N = 4096

_MEASURE = """
import json, sys, time, torch
from rsac_rl.envs import FieldEnv
torch.set_num_threads(1)
env = FieldEnv(num_envs={n}, seed=0, **{kw})
td = env.reset()
g = torch.Generator().manual_seed(0)
acts = [torch.rand({n}, 2, generator=g) * 2 - 1 for _ in range(8)]
for i in range(5):
    _, td = env.step_and_maybe_reset(td.set("action", acts[i % 8]))
rates = []
for w in range({windows}):
    t0 = time.perf_counter()
    for i in range({steps}):
        _, td = env.step_and_maybe_reset(td.set("action", acts[i % 8]))
    rates.append({n} * {steps} / (time.perf_counter() - t0))
print(json.dumps(rates))
"""


def _paper_run(tree: Path, windows: int, steps: int) -> float:
    """One process in ``tree``: the median rate over ``windows`` windows of ``steps`` steps."""
    code = _MEASURE.format(n=N, kw=repr(PAPER_KW), windows=windows, steps=steps)
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1", "RSAC_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", code], cwd=tree, env=env, capture_output=True, text=True, check=True)
    return statistics.median(json.loads(out.stdout.strip().splitlines()[-1]))


def paper_ab(before: Path, rounds: int, windows: int, steps: int) -> dict:
    """The paper map now vs ``before``, alternated; every run's figure kept."""
    runs: dict[str, list[float]] = {"now": [], "before": []}
    for r in range(rounds):
        order = (("now", ROOT), ("before", before)) if r % 2 == 0 else (("before", before), ("now", ROOT))
        for name, tree in order:
            runs[name].append(_paper_run(tree, windows, steps))
    now, old = statistics.median(runs["now"]), statistics.median(runs["before"])
    return {"now": now, "before": old, "ratio": now / old, "spread": runs}


def bench_field():  # noqa: ANN201 (a rsac_rl.fields.Field)
    """The benchmark field: a 300 x 200 m 12-gon with every third vertex pulled in (non-convex) and 8
    octagonal obstacles (every other one star-shaped: non-convex)."""
    import numpy as np

    from rsac_rl.fields import Field

    a = np.linspace(0, 2 * math.pi, 12, endpoint=False)
    rad = np.where(np.arange(12) % 3 == 1, 0.7, 1.0)
    ring = np.stack([150 + 150 * rad * np.cos(a), 100 + 100 * rad * np.sin(a)], -1)
    ring -= ring.min(0)
    centres = [(80, 70), (150, 60), (220, 80), (90, 140), (160, 140), (230, 130), (120, 100), (190, 100)]
    polys = []
    for i, (cx, cy) in enumerate(centres):
        b = np.linspace(0, 2 * math.pi, 8, endpoint=False) + 0.3 * i
        r = 10 * np.where(np.arange(8) % 2, 1.0, 0.6 if i % 2 else 1.0)
        polys.append(tuple(map(tuple, np.stack([cx + r * np.cos(b), cy + r * np.sin(b)], -1))))
    return Field(tuple(map(tuple, ring)), polygons=tuple(polys), name="benchmark field")


def window_rate(env: Any, tds: dict, name: str, acts: list, windows: int, steps: int) -> float:
    """The median rate (robot-steps/s) of ``env`` over ``windows`` windows of ``steps`` steps after one warm-up
    window, from its TensorDict ``tds[name]`` (left there for the next call)."""
    td, rates = tds[name], []
    for w in range(windows + 1):
        t1 = time.perf_counter()
        for i in range(steps):
            _, td = env.step_and_maybe_reset(td.set("action", acts[i % len(acts)]))
        if w:  # the first window warms up
            rates.append(env.num_envs * steps / (time.perf_counter() - t1))
    tds[name] = td
    return statistics.median(rates)


def alternate(envs: dict, tds: dict, acts: list, rounds: int, windows: int, steps: int) -> dict[str, list[float]]:
    """:func:`window_rate` of every env per round, in turn (reversed every other round)."""
    runs: dict[str, list[float]] = {k: [] for k in envs}
    for r in range(rounds):
        for name in list(envs) if r % 2 == 0 else list(envs)[::-1]:
            runs[name].append(window_rate(envs[name], tds, name, acts, windows, steps))
    return runs


def polygon(rounds: int, windows: int, steps: int) -> dict:
    """Eager and compiled rates on :func:`bench_field`, alternated in this process."""
    import torch

    from rsac_rl.envs import FieldEnv

    torch.set_num_threads(1)
    field = bench_field()
    kw = dict(num_envs=N, layout=field, start="random", target="random", dynamic=True, step_length=2.0)
    kw |= dict(goal_radius=2.0, lidar_range=30.0, obstacle_speed=0.5, robot_radius=0.5, min_target_distance=20.0)
    t0 = time.perf_counter()
    envs = {"eager": FieldEnv(**kw), "compiled": FieldEnv(**kw, compile=True)}
    build_s = time.perf_counter() - t0
    no_lidar = FieldEnv(**kw | dict(lidar_rays=0), compile=True)
    g = torch.Generator().manual_seed(0)
    acts = [torch.rand(N, 2, generator=g) * 2 - 1 for _ in range(8)]
    tds = {k: e.reset() for k, e in envs.items()} | {"compiled_no_lidar": no_lidar.reset()}
    envs["compiled_no_lidar"] = no_lidar
    runs = alternate(envs, tds, acts, rounds, windows, steps)
    # both cores of the machine (the compiled package's loops are OpenMP-parallel over robots; the eager step
    # is many small ops): measured after the one-thread rounds, on the same envs
    torch.set_num_threads(2)
    envs["compiled"] = FieldEnv(**kw, compile=True)  # its own package: inductor bakes the thread count in
    tds["compiled"] = envs["compiled"].reset()
    two: dict[str, list[float]] = {"eager": [], "compiled": []}
    for name in (*two, *reversed(two)):
        two[name].append(window_rate(envs[name], tds, name, acts, windows, steps))
    torch.set_num_threads(1)
    p = envs["eager"]._tables.poly
    shape = {"edges": int(p.edges.shape[0]), "obstacles": envs["eager"].num_obstacles}
    shape |= {"obstacle_pieces_x_planes": list(p.planes.shape[1:]), "outside_pieces": int(p.out_planes.shape[1])}
    out = {k: statistics.median(v) for k, v in runs.items()}
    out["two_threads"] = {k: statistics.median(v) for k, v in two.items()} | {"spread": two}
    return {**out, "targets": {"eager": 3e5, "compiled": 1e6}, "field": shape, "build_s": build_s, "spread": runs}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", type=Path, default=Path("/tmp/before"), help="worktree of the commit before")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--windows", type=int, default=9)
    ap.add_argument("--steps", type=int, default=10)
    args = ap.parse_args()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    result: dict = {"commit": commit.stdout.strip(), "machine": platform.processor() or platform.machine()}
    result["cpus"] = os.cpu_count()
    if args.before.is_dir():
        before = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=args.before, capture_output=True, text=True
        )
        result["paper_ab"] = {"before_commit": before.stdout.strip()}
        result["paper_ab"] |= paper_ab(args.before, args.rounds, args.windows, args.steps)
    result["polygon"] = polygon(args.rounds, args.windows, args.steps)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
