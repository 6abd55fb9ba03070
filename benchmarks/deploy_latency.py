"""Decision latency of an exported policy vs replanning with the exact planner, as JSON.

One decision of the ONNX policy (onnxruntime, observation built with ``rsac_rl.deploy.runtime``) and of the
``torch.export`` program for one robot, against one replanning of the exact visibility-graph planner
(``plan_batch``, the expert's per-step replan among moving obstacles) on the same state; and the batched
figures (1,024 robots). The policy is the committed demo run's (3x256 residual-like actor).

``unicycle``: the same for a steering robot (``env.robot.kinematics=unicycle``): the demo's network shape
with a ``9 + 2R`` input (seeded, untrained weights: the time does not depend on them), the observation built
with the runtime's ``ego_observation`` and the action turned into the ``(v, w)`` command; no planner (the
exact planner plans for the holonomic robot). ``unicycle_over_holonomic_act``: the two ``act`` calls timed
in turn (one of each per repeat, so that other work on the machine slows both alike), medians and ratio.

    python benchmarks/deploy_latency.py [--repeats 500]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import torch

from rsac_rl.deploy.export import export_onnx, export_pt2
from rsac_rl.deploy.runtime import OnnxPolicy
from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.checkpoint import atomic_save, read_checkpoint, trained_env
from rsac_rl.models.policy import build_policy
from rsac_rl.planning import plan_batch

CKPT = Path(__file__).resolve().parents[1] / "tests" / "data" / "demo_run" / "checkpoints" / "best.pt"


def interleaved_median_s(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Median wall time of each ``fns`` entry, the entries called in turn ``repeats`` times (after warm-up)."""
    times: dict[str, list[float]] = {k: [] for k in fns}
    for i in range(repeats + 20):
        for k, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            if i >= 20:
                times[k].append(time.perf_counter() - t0)
    return {k: statistics.median(v) for k, v in times.items()}


def median_s(fn, repeats: int) -> float:
    """Median wall time of ``fn()`` over ``repeats`` calls (after 20 warm-up calls)."""
    for _ in range(20):
        fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def measure(policy: OnnxPolicy, program: torch.nn.Module, n: int, repeats: int) -> dict[str, float]:
    """The latencies for ``n`` robots on one seeded state of the paper map with moving obstacles."""
    c = policy.constants
    td = FieldEnv(num_envs=n, dynamic=True, start="random", target="random", seed=0).reset()
    pos, tgt, obs = td["position"].numpy(), td["target"].numpy(), td["observation"]
    lidar = obs[:, 5 : 5 + c["lidar_rays"]].numpy() * c["lidar_range"]

    def replan() -> object:
        return plan_batch(td["position"], td["target"], td["obstacles"], 600.0, 600.0, clearance=5.0, goal_radius=5.0)

    row = {
        "onnx_runtime_act": median_s(lambda: policy.act(pos, tgt, lidar, lidar), repeats),
        "onnx_runtime_network_only": median_s(lambda: policy(obs.numpy()), repeats),
        "torch_export_program": median_s(lambda: program(obs), repeats),
        "exact_planner_replan": median_s(replan, max(repeats // 5, 10)),
    }
    row = {k: round(1e3 * v, 4) for k, v in row.items()}
    row["planner_over_onnx_act"] = round(row["exact_planner_replan"] / row["onnx_runtime_act"], 1)
    return row


def steering_checkpoint(path: Path, kinematics: str = "unicycle") -> Path:
    """A checkpoint of the demo's network shape for a ``kinematics`` robot (``9 + 2R`` inputs, seeded weights)."""
    demo = read_checkpoint(CKPT)
    env = {**(trained_env(demo) or {}), "robot": {"kinematics": kinematics}}
    meta = {**demo["policy_meta"], "obs_dim": 9 + 2 * int(env.get("lidar_rays", 16))}
    torch.manual_seed(0)
    atomic_save({"policy_meta": meta, "actor": build_policy(meta).state_dict(), "cfg": {"env": env}}, path)
    return path


def steering_act(policy: OnnxPolicy, n: int) -> tuple[Callable[[], object], torch.Tensor]:
    """One decision of ``n`` steering robots on one seeded state (moving obstacles), and its observation."""
    kind = policy.constants["kinematics"]["kind"]
    env = FieldEnv(num_envs=n, dynamic=True, start="random", target="random", seed=0, robot={"kinematics": kind})
    td = env.reset()
    pos, tgt, obs = td["position"].numpy(), td["target"].numpy(), td["observation"]
    heading, lidar = td["heading"].numpy(), env._lidar.numpy()
    vel = torch.rand(n, 2, generator=torch.Generator().manual_seed(0)).numpy()  # a previous command in motion
    return lambda: policy.act(pos, tgt, lidar, lidar, heading=heading, velocity=vel), obs


def holonomic_act(policy: OnnxPolicy, n: int) -> Callable[[], object]:
    """One decision of ``n`` holonomic robots on the state :func:`measure` times."""
    td = FieldEnv(num_envs=n, dynamic=True, start="random", target="random", seed=0).reset()
    lidar = td["observation"][:, 5 : 5 + policy.constants["lidar_rays"]].numpy() * policy.constants["lidar_range"]
    pos, tgt = td["position"].numpy(), td["target"].numpy()
    return lambda: policy.act(pos, tgt, lidar, lidar)


def measure_steering(policy: OnnxPolicy, program: torch.nn.Module, n: int, repeats: int) -> dict[str, float]:
    """The latencies of a steering policy for ``n`` robots on one seeded state (moving obstacles)."""
    act, obs = steering_act(policy, n)
    row = {
        "onnx_runtime_act": median_s(act, repeats),
        "onnx_runtime_network_only": median_s(lambda: policy(obs.numpy()), repeats),
        "torch_export_program": median_s(lambda: program(obs), repeats),
    }
    return {k: round(1e3 * v, 4) for k, v in row.items()}


def _commit() -> str:
    git = ["git", "-C", str(Path(__file__).resolve().parents[1]), "rev-parse", "--short", "HEAD"]
    return subprocess.run(git, capture_output=True, text=True).stdout.strip() or "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=500)
    args = parser.parse_args()
    torch.set_num_threads(1)
    tmp = Path(tempfile.mkdtemp(prefix="deploy_bench_"))
    policy = OnnxPolicy(export_onnx(CKPT, tmp / "p.onnx"))
    program = torch.export.load(str(export_pt2(CKPT, tmp / "p.pt2"))).module()
    out: dict[str, object] = {"benchmark": "deploy_latency", "unit": "ms per decision (median)", "threads": 1}
    out |= {"commit": _commit(), "cpu": platform.processor() or platform.machine(), "cores": os.cpu_count()}
    out["load_average_1min_at_start"] = round(os.getloadavg()[0], 2)  # other work on the machine
    out["command"] = " ".join(["python", "benchmarks/deploy_latency.py", *sys.argv[1:]])
    out["robots_1"] = measure(policy, program, 1, args.repeats)
    out["robots_1024"] = measure(policy, program, 1024, max(args.repeats // 10, 20))
    steer = OnnxPolicy(export_onnx(steering_checkpoint(tmp / "unicycle.pt"), tmp / "u.onnx"))
    steer_program = torch.export.load(str(export_pt2(tmp / "unicycle.pt", tmp / "u.pt2"))).module()
    uni = {"robots_1": measure_steering(steer, steer_program, 1, args.repeats)}
    uni["robots_1024"] = measure_steering(steer, steer_program, 1024, max(args.repeats // 10, 20))
    out["unicycle"] = uni
    paired = {}
    for n, reps in ((1, args.repeats), (1024, max(args.repeats // 10, 20))):
        t = interleaved_median_s({"holonomic": holonomic_act(policy, n), "unicycle": steering_act(steer, n)[0]}, reps)
        row = {f"{k}_act": round(1e3 * v, 4) for k, v in t.items()}
        paired[f"robots_{n}"] = row | {"ratio": round(t["unicycle"] / t["holonomic"], 2)}
    out["unicycle_over_holonomic_act"] = paired
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    with torch.no_grad():
        main()
