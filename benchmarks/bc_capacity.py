"""Behaviour cloning on fixed rows, by network width (issue #28): does a wider actor fit, and generalise, better?

Fits a fresh actor network (:class:`~rsac_rl.models.residual.ResidualMLP`, the run's depth, input layout and
target bearing; the continuous actor's action is ``tanh`` of its first two outputs) on every row of one
run's aggregated ``demos.pt`` (``--train``: the expert's demonstrations and its DAgger rounds) with the
pre-training's objective (squared error to the label; Adam, batch 512, a constant learning rate of 1e-3, where
the pre-training decays it on a cosine) for ``--steps`` steps at each ``--widths``, then reports
:func:`bc_fit.block_stats` on

* the training rows (block 0, the expert's; the last block, the states the run's actor reached), and
* the rows of another run of the same config and a different seed (``--validate``: other fields, other
  pairs, another actor's states): how the fit carries over to rows the network was not shown.

Neither DAgger nor the env is run: the rows are fixed, so widths differ only in the network.

    python benchmarks/bc_capacity.py --train RUN_A --validate RUN_B [--widths 256,512] [--steps 10000]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import torch

from rsac_rl.algorithms.pretrain import fit_supervised
from rsac_rl.evaluation.checkpoint import load_policy, read_checkpoint
from rsac_rl.models.policy import GreedyNet
from rsac_rl.models.residual import ResidualMLP

sys.path.insert(0, str(Path(__file__).parent))
from bc_fit import block_stats, head_commit  # noqa: E402


class TanhActor(torch.nn.Module):
    """``tanh`` of a network's first two outputs: the continuous actor's deterministic action ``[B, 2]``."""

    def __init__(self, net: ResidualMLP) -> None:
        super().__init__()
        self.net = net

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs)[..., :2])


def load_rows(run: Path) -> tuple[Any, dict[str, Any], int]:
    """A run's demos ``[(R + 1) * E, T]``, its ``pretrained.pt`` and ``E`` (robots per block)."""
    ckpt = read_checkpoint(run / "checkpoints" / "pretrained.pt")
    demos = torch.load(run / "checkpoints" / "demos.pt", weights_only=False)
    return demos, ckpt, int(ckpt["cfg"]["expert"]["num_envs"])


def fit_width(rows: Any, like: ResidualMLP, width: int, steps: int, seed: int) -> tuple[TanhActor, float, float]:
    """A fresh actor of ``width`` fitted on flat ``rows``; returns it, its last loss and the fit's seconds."""
    torch.manual_seed(seed)
    net = ResidualMLP(like.in_features, 4, hidden=width, depth=like.depth, bearing_at=like.bearing_at)
    actor = TanhActor(net)
    obs, label = rows["observation"], rows["expert_action"]

    def objective(idx: torch.Tensor) -> torch.Tensor:
        return (actor(obs[idx]) - label[idx]).pow(2).sum(-1).mean()

    t0 = time.perf_counter()
    losses = fit_supervised(list(net.parameters()), objective, obs.shape[0], steps, 512, 1e-3, seed, f"BC {width}")
    return actor.eval(), losses[-1], time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--train", required=True, help="run dir whose demos.pt is fitted")
    parser.add_argument("--validate", required=True, help="run dir of another seed: its rows are held out")
    parser.add_argument("--widths", default="256,512")
    parser.add_argument("--steps", type=int, default=10000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    train, ckpt, per = load_rows(Path(args.train))
    held, _, per_held = load_rows(Path(args.validate))
    like = GreedyNet(*load_policy(ckpt)).net  # the run's actor network: its input size, depth and bearing index
    flat = train.select("observation", "expert_action").reshape(-1)
    last, last_held = train.shape[0] // per - 1, held.shape[0] // per_held - 1
    out: dict[str, Any] = {
        "benchmark": "bc_capacity",
        "commit": head_commit(),
        "command": f"python benchmarks/bc_capacity.py --train {args.train} --validate {args.validate} "
        f"--widths {args.widths} --steps {args.steps}",
        "rows": int(flat.shape[0]),
        "depth": like.depth,
        "widths": {},
    }
    for width in (int(w) for w in args.widths.split(",")):
        net, loss, seconds = fit_width(flat, like, width, args.steps, args.seed)
        out["widths"][str(width)] = {
            "parameters": sum(p.numel() for p in net.parameters()),
            "fit_s": round(seconds, 1),
            "last_loss": round(loss, 4),
            "train_block0": block_stats(net, train[:per]),
            "train_last": block_stats(net, train[last * per :]),
            "held_block0": block_stats(net, held[:per_held]),
            "held_last": block_stats(net, held[last_held * per_held :]),
        }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
