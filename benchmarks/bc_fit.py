"""How well a run's pre-trained actor fits the rows it was trained on (issue #28): underfitting or not?

A pre-training with DAgger (``expert.dagger_rounds=R``) ends with ``checkpoints/demos.pt`` ``[(R + 1) * E, T]``:
the expert's demonstrations (block 0, ``E = expert.num_envs`` robots), then one block per DAgger round, each the
rollout of the actor of the round before with the planner's labels. ``pretrained.pt`` was fitted on all of them.
For each block and field kind (``KINDS[layout_seed % 3]``; rectangle fields have no kind: ``all`` only) this
prints, on the actor's deterministic action against the label:

* ``mse``: the BC loss (squared error of the action, summed over its two components);
* ``cos_lt_0.9`` / ``cos_lt_0``: the share of rows whose action is more than ~26 degrees off the label / points
  against it;
* the same split by where the label points: ``toward`` the target (within 90 degrees of the straight line) or
  ``away`` from it (a detour), with ``action_toward_target``, the share of actions that head for the target.

``--actor CKPT`` scores another checkpoint's actor on these rows (another seed's: rows it was not fitted on).

A network that fits its training rows well has small errors on every block; errors that grow with the rounds
(the states the actor itself reaches) and concentrate on detour labels are rows it cannot fit.

    python benchmarks/bc_fit.py --runs RUN[,RUN...] [--blocks 0,-1] [--actor OTHER_RUN/checkpoints/pretrained.pt]
"""

from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase

from rsac_rl.evaluation.checkpoint import load_policy, read_checkpoint
from rsac_rl.fields.generators import KINDS
from rsac_rl.models.policy import GreedyNet

ROOT = Path(__file__).resolve().parents[1]


def head_commit() -> str:
    """The checkout's short HEAD commit (what a results file records; the other ``bc_*`` scripts call this)."""
    return subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT
    ).stdout.strip()


def row_stats(
    action: torch.Tensor, label: torch.Tensor, keep: torch.Tensor, to_target: torch.Tensor | None = None
) -> dict[str, float]:
    """BC loss and disagreement shares of ``action`` ``[M, 2]`` against ``label`` ``[M, 2]`` on rows ``keep``;
    with ``to_target`` ``[M, 2]`` (the straight line to the target) also the share of actions toward it."""
    a, y = action[keep], label[keep]
    if a.shape[0] == 0:
        return {"rows": 0}
    cos = torch.nn.functional.cosine_similarity(a, y, dim=-1)
    out = {
        "rows": int(a.shape[0]),
        "mse": round(float((a - y).pow(2).sum(-1).mean()), 4),
        "cos_lt_0.9": round(float((cos < 0.9).float().mean()), 4),
        "cos_lt_0": round(float((cos < 0).float().mean()), 4),
    }
    if to_target is not None:
        out["action_toward_target"] = round(float(((a * to_target[keep]).sum(-1) > 0).float().mean()), 4)
    return out


def block_stats(net: GreedyNet, block: TensorDictBase) -> dict[str, Any]:
    """:func:`row_stats` of one block ``[E, T]`` overall, per field kind and per label direction."""
    obs = block["observation"].reshape(-1, block["observation"].shape[-1])
    label = block["expert_action"].reshape(-1, 2)
    with torch.no_grad():
        action = torch.cat([net(o) for o in obs.split(65536)])
    to_target = (block["target"] - block["position"]).reshape(-1, 2)
    away = (to_target * label).sum(-1) < 0

    def stats(keep: torch.Tensor) -> dict[str, float]:
        return row_stats(action, label, keep, to_target)

    out: dict[str, Any] = {"all": stats(torch.ones_like(away)), "all_away": stats(away)}
    if "layout_seed" in block.keys():
        kind = block["layout_seed"].reshape(-1) % len(KINDS)
        for i, name in enumerate(KINDS):
            on = kind == i
            out[name] = stats(on)
            out[f"{name}_toward"] = stats(on & ~away)
            out[f"{name}_away"] = stats(on & away)
    return out


def run_fit(run: Path, blocks: list[int], actor_of: Path | None = None) -> dict[str, Any]:
    """The fit of ``run``'s ``pretrained.pt`` (or the checkpoint ``actor_of``) on the chosen blocks of its
    ``demos.pt``."""
    ckpt = read_checkpoint(actor_of or run / "checkpoints" / "pretrained.pt")
    actor, meta = load_policy(ckpt)
    if meta["action"] != "continuous":
        raise SystemExit(f"{run}: bc_fit reads continuous actions only, this run's are {meta['action']!r}")
    net = GreedyNet(actor, meta).eval()
    demos = torch.load(run / "checkpoints" / "demos.pt", weights_only=False)
    own = ckpt if actor_of is None else read_checkpoint(run / "checkpoints" / "pretrained.pt")
    expert = own["cfg"]["expert"]  # the rows' block layout is the run's own
    per = int(expert["num_envs"])
    count = demos.shape[0] // per
    if count * per != demos.shape[0] or count != int(expert["dagger_rounds"]) + 1:
        raise SystemExit(f"{run}: demos.pt has {demos.shape[0]} robots, not (dagger_rounds + 1) x {per}")
    chosen = sorted({b % count for b in blocks})
    model = ckpt["cfg"]["model"]
    return {
        "model": {k: model.get(k) for k in ("hidden", "depth", "residual")},
        "blocks": count,
        "fit": {f"block{b}": block_stats(net, demos[b * per : (b + 1) * per]) for b in chosen},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", required=True, help="comma-separated run dirs (with checkpoints/demos.pt)")
    parser.add_argument("--blocks", default="0,-1", help="comma-separated blocks (0: demos; -1: last round)")
    parser.add_argument("--actor", default=None, help="score this checkpoint's actor instead (another seed's)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    blocks = [int(b) for b in args.blocks.split(",")]
    out = {
        "benchmark": "bc_fit",
        "commit": head_commit(),
        "command": f"python benchmarks/bc_fit.py --runs RUNS --blocks {args.blocks}"
        + (f" --actor {args.actor}" if args.actor else ""),
        "actor": args.actor,
        "runs": {run: run_fit(Path(run), blocks, args.actor and Path(args.actor)) for run in args.runs.split(",")},
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
