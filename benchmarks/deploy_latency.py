"""Decision latency of an exported policy vs replanning with the exact planner, as JSON.

One decision of the ONNX policy (onnxruntime, observation built with ``rsac_rl.deploy.runtime``) and of the
``torch.export`` program for one robot, against one replanning of the exact visibility-graph planner
(``plan_batch``, the expert's per-step replan among moving obstacles) on the same state; and the batched
figures (1,024 robots). The policy is the committed demo run's (3x256 residual-like actor).

    python benchmarks/deploy_latency.py [--repeats 500]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import torch

from rsac_rl.deploy.export import export_onnx, export_pt2
from rsac_rl.deploy.runtime import OnnxPolicy
from rsac_rl.envs import FieldEnv
from rsac_rl.planning import plan_batch

CKPT = Path(__file__).resolve().parent / "results" / "demo_run" / "checkpoints" / "best.pt"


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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=500)
    args = parser.parse_args()
    torch.set_num_threads(1)
    tmp = Path(tempfile.mkdtemp(prefix="deploy_bench_"))
    policy = OnnxPolicy(export_onnx(CKPT, tmp / "p.onnx"))
    program = torch.export.load(str(export_pt2(CKPT, tmp / "p.pt2"))).module()
    out: dict[str, object] = {"benchmark": "deploy_latency", "unit": "ms per decision (median)", "threads": 1}
    out["robots_1"] = measure(policy, program, 1, args.repeats)
    out["robots_1024"] = measure(policy, program, 1024, max(args.repeats // 10, 20))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    with torch.no_grad():
        main()
