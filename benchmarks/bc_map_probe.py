"""Does a wider view of the map carry the detours a policy must learn? BC on fixed rows (issue #28).

On fields it was not trained on, the pre-trained actor points the wrong way on about half of the rows where
the planner's way on is a detour (``bc_capacity.py``; a wider network does not change that). The robot's map
rays (64 ranges over 60 m) do not show where a fence's gate is from along the fence. This probe asks whether
a top-down view of the same map would: it appends to each row's observation a ``--cells x --cells``
occupancy view ``--cell-size`` apart around the robot (the library's own ``env.map_observation.kind=raster``
view, :class:`~rsac_rl.envs.map_view.MapView`, read from an area-averaged raster of that cell size), fits

* ``obs``: the actor's network on the observation alone (as trained today), and
* ``obs+view``: the same network on the observation beside a small CNN's encoding of the view,

on every row of one or more runs' ``demos.pt`` (``--train``) and scores both on another seed's rows (``--validate``:
other fields, other pairs) with :func:`bc_fit.block_stats`. The fields are regenerated from each row's
``layout_seed``. Neither DAgger nor the env runs: only the network's input differs between the two arms.

    python benchmarks/bc_map_probe.py --train RUN_A --validate RUN_B [--cells 20] [--cell-size 4] [--steps 10000]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import torch
from torch import nn

from rsac_rl.algorithms.pretrain import fit_supervised
from rsac_rl.envs.map_view import MapView, field_raster
from rsac_rl.evaluation.checkpoint import load_policy, read_checkpoint
from rsac_rl.fields.generators import NAMED_RADIUS, generated_field
from rsac_rl.models.policy import GreedyNet
from rsac_rl.models.residual import ResidualMLP
from rsac_rl.progress import progress_bar

sys.path.insert(0, str(Path(__file__).parent))
from bc_fit import block_stats, head_commit  # noqa: E402


def map_views(rows: Any, cells: int, cell_size: float) -> torch.Tensor:
    """The occupancy view ``[M, C * C]`` (float16) of every row ``[M]`` on its own field (``layout_seed``)."""
    spec = {"kind": "raster", "cells": cells, "cell_size": cell_size}
    seeds = rows["layout_seed"].reshape(-1)
    out = torch.empty(seeds.shape[0], cells * cells, dtype=torch.float16)
    for seed in progress_bar(seeds.unique().tolist(), desc="map views"):
        on = (seeds == seed).nonzero().squeeze(-1)
        field = generated_field("fields", int(seed))
        view = MapView(spec, field_raster(field, NAMED_RADIUS, cell_size, samples=8), steering=False)
        for part in on.split(65536):
            out[part] = view.view(rows["observation"][part]).half()
    return out


class ViewActor(nn.Module):
    """The actor's network on ``[obs, CNN(view)]`` (``view=False``: on ``obs`` alone); ``tanh`` of the first two
    outputs is the action ``[B, 2]``. The CNN: two 3x3 convolutions of stride 2 (8 and 16 channels) and a
    linear layer to 64 features (small: the 2 cores fit it in minutes)."""

    def __init__(self, like: ResidualMLP, width: int, cells: int, view: bool) -> None:
        super().__init__()
        self.cells = cells
        self.encoder = None
        extra = 0
        if view:
            side = (cells + 1) // 2
            side = (side + 1) // 2
            self.encoder = nn.Sequential(
                nn.Conv2d(1, 8, 3, stride=2, padding=1),
                nn.ReLU(),
                nn.Conv2d(8, 16, 3, stride=2, padding=1),
                nn.ReLU(),
                nn.Flatten(),
                nn.Linear(16 * side * side, 64),
                nn.ReLU(),
            )
            extra = 64
        # the target bearing stays at its index: the view's features go after the observation
        self.net = ResidualMLP(like.in_features + extra, 4, hidden=width, depth=like.depth, bearing_at=like.bearing_at)

    def forward(self, obs: torch.Tensor, view: torch.Tensor | None = None) -> torch.Tensor:
        x = obs
        if self.encoder is not None:
            x = torch.cat([obs, self.encoder(view.float().reshape(-1, 1, self.cells, self.cells))], -1)
        return torch.tanh(self.net(x)[..., :2])


class Bound(nn.Module):
    """``obs [M, D + V] -> action``: a :class:`ViewActor` on rows whose view is appended (for ``block_stats``)."""

    def __init__(self, actor: ViewActor, obs_dim: int) -> None:
        super().__init__()
        self.actor, self.obs_dim = actor, obs_dim

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.actor(x[:, : self.obs_dim], x[:, self.obs_dim :] if self.actor.encoder is not None else None)


def with_view(block: Any, view: torch.Tensor) -> Any:
    """A copy of ``block`` ``[E, T]`` whose observation carries ``view`` (flat rows ``[E * T, V]``)."""
    out = block.select("observation", "expert_action", "target", "position", "layout_seed").clone()
    out["observation"] = torch.cat([out["observation"], view.float().reshape(*block.shape, -1)], -1)
    return out


def fit(rows: Any, views: torch.Tensor, actor: ViewActor, steps: int, seed: int) -> tuple[float, float]:
    """Fit ``actor`` on flat ``rows`` ``[M]`` (with their ``views``); returns its last loss and seconds."""
    obs, label = rows["observation"], rows["expert_action"]
    use_view = actor.encoder is not None

    def objective(idx: torch.Tensor) -> torch.Tensor:
        return (actor(obs[idx], views[idx] if use_view else None) - label[idx]).pow(2).sum(-1).mean()

    t0 = time.perf_counter()
    name = "BC obs+view" if use_view else "BC obs"
    losses = fit_supervised(
        list(actor.parameters()), objective, obs.shape[0], steps, 512, 1e-3, seed, name, cosine=True
    )
    return losses[-1], time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--train", required=True, help="comma-separated run dirs whose demos.pt are fitted")
    parser.add_argument("--validate", required=True, help="run dir of another seed: its rows are held out")
    parser.add_argument("--cells", type=int, default=20)
    parser.add_argument("--cell-size", type=float, default=4.0)
    parser.add_argument("--width", type=int, default=256)
    parser.add_argument("--steps", type=int, default=10000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--arms", default="obs,obs+view", help="obs, obs+view or both")
    args = parser.parse_args()
    torch.set_num_threads(1)
    runs = [Path(r) for r in args.train.split(",")]
    ckpt = read_checkpoint(runs[0] / "checkpoints" / "pretrained.pt")
    like = GreedyNet(*load_policy(ckpt)).net  # the run's actor network: input size, depth, bearing index
    per = int(ckpt["cfg"]["expert"]["num_envs"])
    every = [torch.load(r / "checkpoints" / "demos.pt", weights_only=False) for r in runs]
    train = every[0]  # the train_* scores are on the first run's rows
    held = torch.load(Path(args.validate) / "checkpoints" / "demos.pt", weights_only=False)
    held = {"held_block0": held[:per], "held_last": held[held.shape[0] - per :]}
    flat = torch.cat([d.select("observation", "expert_action", "layout_seed").reshape(-1) for d in every])
    fields = set(flat["layout_seed"].unique().tolist())
    shared = fields & set(torch.cat([b["layout_seed"].reshape(-1) for b in held.values()]).unique().tolist())
    views = map_views(flat, args.cells, args.cell_size)
    held_views = {k: map_views(b.reshape(-1), args.cells, args.cell_size) for k, b in held.items()}
    obs_dim = flat["observation"].shape[-1]
    out: dict[str, Any] = {
        "benchmark": "bc_map_probe",
        "commit": head_commit(),
        "command": f"python benchmarks/bc_map_probe.py --train {args.train} --validate {args.validate} "
        f"--cells {args.cells} --cell-size {args.cell_size} --width {args.width} --steps {args.steps} "
        f"--arms {args.arms}",
        "rows": int(flat.shape[0]),
        "train_fields": len(fields),
        "validation_fields_also_trained": len(shared),
        "view": {"cells": args.cells, "cell_size": args.cell_size, "window_m": args.cells * args.cell_size},
        "arms": {},
    }
    for arm in args.arms.split(","):
        use_view = {"obs": False, "obs+view": True}[arm]
        torch.manual_seed(args.seed)
        actor = ViewActor(like, args.width, args.cells, use_view)
        loss, seconds = fit(flat, views, actor, args.steps, args.seed)
        net = Bound(actor.eval(), obs_dim)
        t, end = train.shape[1], train.shape[0]  # the first run's rows lead ``flat`` (and ``views``)
        scores = {"train_block0": block_stats(net, with_view(train[:per], views[: per * t]))}
        scores["train_last"] = block_stats(net, with_view(train[end - per :], views[(end - per) * t : end * t]))
        scores.update({k: block_stats(net, with_view(b, held_views[k])) for k, b in held.items()})
        parameters = sum(p.numel() for p in actor.parameters())
        out["arms"][arm] = {"parameters": parameters, "fit_s": round(seconds, 1), "last_loss": round(loss, 4), **scores}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
