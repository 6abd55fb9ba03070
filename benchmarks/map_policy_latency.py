"""Decision latency of a map-conditioned policy (``env.map_observation``) beside a plain one, as JSON (issue #28).

Both checkpoints are exported to ONNX (a map-conditioned one with its field's raster: ``rsac-export ...
map=FIELD``; ``--plain`` may observe a map too, each gets its own view) and run by
:class:`rsac_rl.deploy.runtime.OnnxPolicy` (numpy + onnxruntime, one thread) on the same robots of that field:
``act`` (observation, map view, network, move) and the network alone, for 1 and 1,024 robots, timed in turn
(one of each per repeat, so other work on the machine slows both alike); medians.

    python benchmarks/map_policy_latency.py --plain RUN/checkpoints/last.pt --mapped RUN2/checkpoints/last.pt
        [--field conf/fields/f2c_test_parcel.geojson] [--repeats 300]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from rsac_rl.deploy.export import export_map, export_onnx
from rsac_rl.deploy.runtime import OnnxPolicy, observation
from rsac_rl.envs import FieldEnv
from rsac_rl.envs.map_view import MapSpec

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).parent))
from field_generators import base_env  # noqa: E402

from rsac_rl.evaluation.checkpoint import read_checkpoint, trained_env  # noqa: E402


def _readings(ckpt: Path, field: str, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, targets and lidar ranges of ``n`` robots just reset on ``field`` (in ``ckpt``'s env: its lidar)."""
    kw, _ = base_env(read_checkpoint(ckpt))
    env = FieldEnv(**{**kw, "layout": field, "num_envs": n, "start": "random", "target": "random", "seed": 3})
    td = env.reset()
    return td["position"].numpy(), td["target"].numpy(), env._s["lidar"].numpy()


def _policy(ckpt: Path, path: Path, field: str) -> OnnxPolicy:
    """``ckpt`` exported to ``path`` and loaded (one thread), with ``field``'s map where it observes one."""
    path = export_onnx(ckpt, path)
    observes_map = MapSpec.from_any((trained_env(read_checkpoint(ckpt)) or {}).get("map_observation")).active
    return OnnxPolicy(path, threads=1, map=export_map(ckpt, field, f"{path}.map.npz") if observes_map else None)


def _calls(plain: OnnxPolicy, mapped: OnnxPolicy, readings: dict[str, tuple[np.ndarray, ...]]) -> dict:
    """What is timed: both policies' ``act``, their networks alone and the map view alone (``readings``: each
    policy's positions, targets and lidar ranges, :func:`_readings`)."""
    fm = mapped.field_map
    assert fm is not None

    def obs(policy: OnnxPolicy, pos: np.ndarray, tgt: np.ndarray, lidar: np.ndarray) -> np.ndarray:
        geom = {k: policy.constants[k] for k in ("lidar_range", "step_length")}
        return observation(pos, tgt, lidar, **geom, width=fm.width, height=fm.height)

    obs_plain, obs_lidar = obs(plain, *readings["plain"]), obs(mapped, *readings["mapped"])
    if plain.field_map is not None:  # two map-conditioned policies compared (each its own view)
        obs_plain = plain.with_map(obs_plain)
    obs_mapped = mapped.with_map(obs_lidar)
    return {
        "plain_act": lambda: plain.act(*readings["plain"]),
        "mapped_act": lambda: mapped.act(*readings["mapped"]),
        "plain_network": lambda: plain(obs_plain),
        "mapped_network": lambda: mapped(obs_mapped),
        "map_view": lambda: mapped.with_map(obs_lidar),
    }


def _time(fn, repeats: int) -> list[float]:  # noqa: ANN001
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append((time.perf_counter() - t) * 1e3)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--plain", type=Path, required=True)
    parser.add_argument("--mapped", type=Path, required=True)
    parser.add_argument("--field", default=str(ROOT / "conf" / "fields" / "f2c_test_parcel.geojson"))
    parser.add_argument("--repeats", type=int, default=300)
    args = parser.parse_args()
    torch.set_num_threads(1)
    tmp = Path(tempfile.mkdtemp())
    plain, mapped = (_policy(getattr(args, k), tmp / f"{k}.onnx", args.field) for k in ("plain", "mapped"))
    fm = mapped.field_map
    assert fm is not None
    out: dict = {"benchmark": "map_policy_latency", "plain": str(args.plain), "mapped": str(args.mapped)}
    out["map_observation"] = mapped.map_spec
    out["field"] = args.field
    for n in (1, 1024):
        readings = {k: _readings(getattr(args, k), args.field, n) for k in ("plain", "mapped")}
        calls = _calls(plain, mapped, readings)
        for fn in calls.values():  # warm up
            fn()
        times: dict[str, list[float]] = {k: [] for k in calls}
        for _ in range(args.repeats if n == 1 else max(20, args.repeats // 10)):
            for k, fn in calls.items():
                times[k] += _time(fn, 1)
        out[f"robots_{n}_ms"] = {k: round(statistics.median(v), 4) for k, v in times.items()}
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT)
    out |= {"commit": commit.stdout.strip(), "machine": f"{platform.machine()}, 1 thread", "repeats": args.repeats}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
