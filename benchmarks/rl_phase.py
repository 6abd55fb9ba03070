"""The RL phase alone, from a finished run's pre-trained policy: ``learn()`` and ``final_eval()`` of the
Trainer started from ``<run>/checkpoints/pretrained.pt`` (actor, critics) and ``<run>/checkpoints/demos.pt``
(the demonstrations, DAgger-grown), with config overrides. Arms that differ only in the RL phase (for
example ``algo.bc_online``, ``algo.shield``, ``algo.bc_weight``) then share one pre-training instead of
repeating it (11 of the generalist's 14 minutes here). Prints the eval.json rows as one JSON object and
leaves a normal run directory (eval.json, curves.json, checkpoints) in ``--out``.

    python benchmarks/rl_phase.py --run RUN_DIR --out OUT_DIR [overrides ...]
    e.g. python benchmarks/rl_phase.py --run /tmp/gen/run --out /tmp/rl_online algo.bc_online=true seed=1
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch
from omegaconf import OmegaConf

from rsac_rl.compose import compose_config
from rsac_rl.config_checks import validate
from rsac_rl.training.trainer import Trainer


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--run", type=Path, required=True, help="a finished rsac-train run (with pretrained.pt)")
    parser.add_argument("--out", type=Path, required=True, help="the new run directory")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides on top of the run's own")
    args = parser.parse_args()
    base = list(OmegaConf.load(args.run / ".hydra" / "overrides.yaml"))
    cfg = compose_config([*base, *args.overrides, "resume=false"])
    validate(cfg)
    t0 = time.perf_counter()
    trainer = Trainer(cfg, args.out)
    pre = torch.load(args.run / "checkpoints" / "pretrained.pt", weights_only=False)
    trainer.algo.loss.load_state_dict(pre["loss"])
    trainer.demos = torch.load(args.run / "checkpoints" / "demos.pt", weights_only=False)
    trainer.learn()
    out = trainer.final_eval()
    keep = ("success_rate", "collision_rate", "timeout_rate", "stuck_rate", "spl", "optimality_ratio")
    rows = {k: {m: r.get(m) for m in keep} for k, r in out["targets"].items()}
    wall = round(time.perf_counter() - t0, 1)
    print(json.dumps({"benchmark": "rl_phase", "run": str(args.run), "overrides": args.overrides, "wall_s": wall,
                      "targets": rows}, indent=1))  # fmt: skip


if __name__ == "__main__":
    main()
