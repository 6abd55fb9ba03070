"""What a policy alone does where it gets stuck (issue #28): the last ``--window`` steps of every stuck or
timed-out episode, beside what the exact planner would do there.

For each checkpoint and field (row names as in ``policy_failures.py``), ``--episodes`` random start/target
pairs; over the last ``window`` steps of each stuck episode:

* ``step_m``: the robot's mean displacement per step (m; 1 m is a full step);
* ``reversals``: the share of consecutive steps that turn back (cosine of the two displacements < 0; steps
  under 5 cm left out): a limit cycle reverses about every other step;
* ``label_to_target_cos``: the cosine between the planner's action there (``expert.kind`` of the checkpoint's
  training config, its labels) and the straight line to the target, with ``label_away`` the share below 0:
  where the way on is a detour, away from the target;
* ``step_to_label_cos``: the cosine between the robot's step and the planner's action.

The same numbers over every step of the successful episodes are the reference (``reference``).

``--dagger RUN`` looks at a training run's last DAgger rollout instead (``checkpoints/demos.pt``: the actor of
the round before drove, the planner labelled): the states where a robot moved under 2 m in the next ``window``
steps without its episode ending (``stalled``) against the others, with how often the executed step turns back,
how much the planner's label changes from one step to the next (cosine of consecutive labels), how often it
points away from the target, and how well the run's pre-trained actor (``pretrained.pt``, fitted on these rows
too) agrees with the labels there (cosine).

    python benchmarks/stall_anatomy.py --checkpoints RUN/checkpoints/last.pt,RUN/checkpoints/pretrained.pt
        [--fields shipped/farmyard,held_out/farmyard:1000000] [--episodes 200] [--window 20]
    python benchmarks/stall_anatomy.py --dagger RUN[,RUN...]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from rsac_rl.configs import expert_options
from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.checkpoint import load_policy, read_checkpoint
from rsac_rl.evaluation.evaluate import evaluate
from rsac_rl.planning.expert import make_expert

sys.path.insert(0, str(Path(__file__).parent))
from field_generators import base_env  # noqa: E402
from policy_failures import layout_of  # noqa: E402

DEFAULT = "shipped/farmyard,held_out/farmyard:1000000,shipped/orchard"
MIN_STEP = 0.05  # m: a shorter displacement is standing still (no direction to reverse)


def windows(
    ep: Any, rows: list[int], window: int | None
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Positions ``[M, 2]`` before each step, the steps ``[M, 2]``, the episode ``[M]`` each belongs to and a
    mask ``[M - 1]`` of consecutive steps of one episode, over the last ``window`` steps of each episode in
    ``rows`` (None: all its steps)."""
    pos, steps = ep["positions"], ep["steps"].reshape(-1)
    at, step, row, pair = [], [], [], []
    for i in rows:
        n = int(steps[i])
        lo = 0 if window is None else max(0, n - window)
        p = pos[i, lo : n + 1]
        at.append(p[:-1])
        step.append(p[1:] - p[:-1])
        row.append(torch.full((len(p) - 1,), i))
        pair.append(torch.cat([torch.ones(len(p) - 2, dtype=torch.bool), torch.zeros(1, dtype=torch.bool)]))
    if not at:
        return torch.zeros(0, 2), torch.zeros(0, 2), torch.zeros(0, dtype=torch.long), torch.zeros(0, dtype=torch.bool)
    return torch.cat(at), torch.cat(step), torch.cat(row), torch.cat(pair)[:-1]


def labels(expert: Any, obstacles: torch.Tensor, at: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The planner's actions ``[M, 2]`` at positions ``at`` ``[M, 2]`` towards ``target`` ``[M, 2]`` on the field
    with ``obstacles`` ``[1, K, 4]``."""
    obstacles = obstacles.expand(len(at), -1, -1)
    steps = torch.zeros(len(at), 1, dtype=torch.long)  # every state a new episode: a plan from there
    td = TensorDict({"position": at, "target": target, "obstacles": obstacles, "steps": steps}, batch_size=[len(at)])
    return expert(td).get("expert_action").reshape(len(at), 2)


def anatomy(expert: Any, obstacles: torch.Tensor, ep: Any, rows: list[int], window: int | None) -> dict[str, float]:
    """The numbers of the module docstring over the episodes ``rows`` of rollout ``ep``."""
    at, step, row, pair = windows(ep, rows, window)
    if not len(at):
        return {"episodes": 0}
    tgt = ep["target"][row]
    lab = labels(expert, obstacles, at, tgt)
    cos = torch.nn.functional.cosine_similarity
    moving = step.norm(dim=-1) >= MIN_STEP
    both = pair & moving[:-1] & moving[1:]
    rev = cos(step[:-1], step[1:], dim=-1) < 0
    to_target = cos(lab, tgt - at, dim=-1)
    return {
        "episodes": len(rows),
        "steps": len(at),
        "step_m": round(float(step.norm(dim=-1).mean()), 3),
        "reversals": round(float(rev[both].float().mean()), 3) if both.any() else 0.0,
        "label_to_target_cos": round(float(to_target.mean()), 3),
        "label_away": round(float((to_target < 0).float().mean()), 3),
        "step_to_label_cos": round(float(cos(step[moving], lab[moving], dim=-1).mean()), 3) if moving.any() else 0.0,
    }


def field_row(ckpt: dict[str, Any], actor: Any, env_kw: dict[str, Any], args: argparse.Namespace) -> dict[str, Any]:
    """One checkpoint on one field: outcome counts, the stuck episodes' numbers and the reference."""
    with torch.no_grad():
        res = evaluate(actor, env_kw, targets=["random"], episodes=args.episodes, seed=args.seed, keep_rollouts=True)
    ep = res["rollouts"]["random"]
    ok, coll = ep["success"].reshape(-1), ep["collision"].reshape(-1)
    env = FieldEnv(**{**env_kw, "num_envs": 1})
    obstacles = env.reset()["obstacles"]  # [1, K, 4]: the field's
    e = OmegaConf.create(ckpt["cfg"]["expert"])
    expert = make_expert(e.kind, env, e.clearance, seed=0, **expert_options(e))
    stuck = (~ok & ~coll).nonzero().squeeze(-1).tolist()
    good = ok.nonzero().squeeze(-1).tolist()
    return {
        "success": round(float(ok.float().mean()), 4),
        "collisions": int(coll.sum()),
        "stuck": anatomy(expert, obstacles, ep, stuck, args.window),
        "reference": anatomy(expert, obstacles, ep, good, None),
    }


def dagger_rows(run: Path, window: int) -> dict[str, Any]:
    """The last DAgger rollout of ``run`` (``--dagger``, module docstring): stalled states against the others."""
    ckpt = read_checkpoint(run / "checkpoints" / "pretrained.pt")
    actor, _ = load_policy(ckpt)
    demos = torch.load(run / "checkpoints" / "demos.pt", weights_only=False)
    n = int(ckpt["cfg"]["expert"]["num_envs"])
    d = demos[-n:]  # [n, T]: the last round's rollout
    T = d.shape[1] - window
    pos, done = d["position"], d["next", "done"].reshape(d.shape)
    ends = done.float().cumsum(1)
    stalled = ((pos[:, window:] - pos[:, :-window]).norm(dim=-1) < 2.0) & (ends[:, window:] == ends[:, :-window])
    stalled = stalled[:, : T - 1]
    act, lab = d["action"], d["expert_action"]
    cos = torch.nn.functional.cosine_similarity
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        fit = actor(d[:, : T - 1].reshape(-1).select("observation").clone())["action"].reshape(n, T - 1, -1)
    per = {
        "reversals": cos(act[:, 1:T], act[:, : T - 1], dim=-1) < 0,
        "label_change_cos": cos(lab[:, 1:T], lab[:, : T - 1], dim=-1),
        "label_away": cos(lab[:, : T - 1], (d["target"] - pos)[:, : T - 1], dim=-1) < 0,
        "actor_to_label_cos": cos(fit, lab[:, : T - 1], dim=-1),
    }
    out: dict[str, Any] = {"states": int(stalled.numel()), "stalled_share": round(float(stalled.float().mean()), 4)}
    for name, mask in (("stalled", stalled), ("other", ~stalled)):
        out[name] = {k: round(float(v[mask].float().mean()), 3) for k, v in per.items()}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoints", default="", help="comma-separated checkpoint paths")
    parser.add_argument("--dagger", default="", help="comma-separated run dirs: their last DAgger rollout")
    parser.add_argument("--fields", default=DEFAULT, help="comma-separated row names (policy_failures.py)")
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--window", type=int, default=20, help="last steps of a stuck episode looked at")
    parser.add_argument("--seed", type=int, default=12)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    torch.set_num_threads(1)
    if not args.checkpoints and not args.dagger:
        parser.error("give --checkpoints, --dagger or both")
    out: dict[str, Any] = {"episodes": args.episodes, "window": args.window, "checkpoints": {}}
    if args.dagger:
        out["dagger"] = {run: dagger_rows(Path(run), args.window) for run in args.dagger.split(",")}
    for path in filter(None, args.checkpoints.split(",")):
        ckpt = read_checkpoint(path)
        actor, _ = load_policy(ckpt)
        kw, _ = base_env(ckpt)
        kw = {**kw, "dynamic": False, "start": "random", "target": "random"}
        rows = {
            name: field_row(ckpt, actor, {**kw, "layout": layout_of(name)}, args) for name in args.fields.split(",")
        }
        out["checkpoints"][path] = rows
        logging.warning("%s: %s", path, json.dumps(rows))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
