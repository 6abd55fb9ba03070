"""The polygon-field expert's cost and quality, as one JSON: ms per expert decision for 256 robots on a
shipped field, static (clean; and DART noise 0.3 with clearance 1 m, as the demonstrations use it) and among
moving obstacles (every robot planned again every step, and the default: kept paths checked against the
obstacles' current places, planned again when blocked or every 10 steps), and the static episodes'
success, collisions and path length over the exact optimum.

    python benchmarks/polygon_expert.py [--field conf/fields/f2c_test_parcel.geojson] [--robots 256]
        [--moving-steps 20] [--out benchmarks/results/polygon_expert_<commit>.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import time
from pathlib import Path

import torch

from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.metrics import optimal_lengths
from rsac_rl.planning.expert import make_expert
from rsac_rl.planning.polygon_expert import PolygonExpert

ROOT = Path(__file__).resolve().parents[1]
METRES = dict(robot_radius=0.5, step_length=1.0, goal_radius=1.0, lidar_rays=16, lidar_range=30.0)


def run(
    field: str, robots: int, steps: int, dynamic: bool, replan_every: int | None = None, **expert_kw: float
) -> dict:
    """Step ``robots`` robots ``steps`` times with the expert; ms per expert call (median, mean) and the
    first episodes' endings and path length / optimum (static runs to the end of every first episode)."""
    kw = dict(layout=field, start="random", target="random", max_steps=1000, min_target_distance=20.0)
    env = FieldEnv(num_envs=robots, seed=3, dynamic=dynamic, obstacle_speed=0.3, **METRES, **kw)
    if replan_every is None:
        expert = make_expert("exact", env, seed=3, **expert_kw)
    else:
        expert = PolygonExpert.for_env(env, seed=3, replan_every=replan_every, **expert_kw)
    td = env.reset()
    start, target, obst = td["position"].clone(), td["target"].clone(), td["obstacles"].clone()
    done = torch.zeros(robots, dtype=torch.bool)
    ok, hit, length = done.clone(), done.clone(), torch.zeros(robots)
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        expert(td)
        times.append(1e3 * (time.perf_counter() - t0))
        out, td = env.step_and_maybe_reset(td)
        nxt, live = out["next"], ~done
        length = torch.where(live, nxt["path_length"].squeeze(-1), length)
        ok |= live & nxt["success"].squeeze(-1)
        hit |= live & nxt["collision"].squeeze(-1)
        done |= nxt["done"].squeeze(-1)
        if bool(done.all()):
            break
    row = {"robots": robots, "steps": len(times), "expert_ms_per_step_median": round(statistics.median(times), 2),
           "expert_ms_per_step_mean": round(statistics.mean(times), 2),
           "first_step_ms": round(times[0], 2)}  # fmt: skip
    if not dynamic:
        res = {"start": start, "target": target, "obstacles_start": obst}
        opt = optimal_lengths(res, env)  # type: ignore[arg-type]
        ratio = length[ok] / opt[ok]
        row |= {"success_rate": round(float(ok.float().mean()), 4),
                "collision_rate": round(float(hit.float().mean()), 4),
                "ratio_mean": round(float(ratio.mean()), 5), "ratio_max": round(float(ratio.max()), 5)}  # fmt: skip
    return row


def main() -> None:
    """Parse the arguments, run the three cases, print (and optionally write) the JSON."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--field", default=str(ROOT / "conf" / "fields" / "f2c_test_parcel.geojson"))
    ap.add_argument("--robots", type=int, default=256)
    ap.add_argument("--static-steps", type=int, default=1000)
    ap.add_argument("--moving-steps", type=int, default=20)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    torch.set_num_threads(1)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout
    out = {
        "benchmark": "polygon_expert",
        "commit": commit.strip(),
        "field": Path(a.field).name,
        "env": METRES | {"obstacle_speed (moving)": 0.3},
        "static": run(a.field, a.robots, a.static_steps, False),
        "static_dart_noise0.3_clearance1": run(a.field, a.robots, 200, False, noise=0.3, clearance=1.0),
        "moving_replan_every_step": run(a.field, a.robots, a.moving_steps, True, replan_every=1),
        "moving_default_replan_every_10": run(a.field, a.robots, a.moving_steps, True),
        "threads": 1,
    }
    text = json.dumps(out, indent=1)
    print(text)
    if a.out:
        Path(a.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
