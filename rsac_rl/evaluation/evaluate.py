"""The project's one evaluator: batched rollouts -> per-target metrics -> ``eval.json`` (and path plots).

Any policy that reads a :class:`~rsac_rl.envs.FieldEnv` TensorDict and writes ``action`` can be scored:
a learned actor from a checkpoint, the expert, or anything else. All episodes of one target are one
``FieldEnv(num_envs=episodes)`` rollout; each robot's first episode counts.

Metrics per target (``eval.json`` → ``targets`` → ``"x,y"`` or ``"random"``):
``episodes``, ``success_rate``, ``collision_rate``, ``out_of_field_rate``, ``timeout_rate``,
``mean_steps`` and ``mean_path_length`` (over successful episodes), ``optimal_path_length`` (the exact
shortest path from the episode's start to within ``goal_radius`` of its target among the obstacles as
they were at the start, the same finish line the robot has), ``optimality_ratio`` (mean over successful
episodes of path length / optimal length, never below 1 in static fields) and ``spl`` (Success weighted
by Path Length, Anderson et al. 2018: mean of ``S * l / max(p, l)``).

CLI: ``rsac-eval policy=expert env.target=[500,500]`` or ``rsac-eval checkpoint=PATH env.dynamic=true
eval.episodes=1000`` (a Hydra app over the same config tree as ``rsac-train``).
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from rsac_rl.envs import FieldEnv
from rsac_rl.paper import target_key
from rsac_rl.planning.visgraph import plan_batch

log = logging.getLogger(__name__)


@torch.no_grad()
def rollout(env: FieldEnv, policy: Any, deterministic: bool = True, max_steps: int | None = None) -> TensorDict:
    """Run every robot of ``env`` until its first episode ends; returns per-episode results.

    Returns a TensorDict with batch ``[N]``: ``start``, ``target`` ``[N, 2]``, ``obstacles_start`` and
    ``obstacles_end`` ``[N, K, 4]``, ``steps`` ``[N]``, ``path_length`` ``[N]``, ``success``,
    ``collision``, ``out_of_field``, ``timeout`` ``[N]`` bool, ``positions`` ``[N, T + 1, 2]`` (frozen after
    the episode ended), ``reward_sum`` ``[N]``, and ``rewards`` ``[N, T]``.
    """
    N = env.num_envs
    limit = env.max_steps if max_steps is None else min(max_steps, env.max_steps)
    td = env.reset()
    res = TensorDict(
        {
            "start": td["position"].clone(),
            "target": td["target"].clone(),
            "obstacles_start": td["obstacles"].clone(),
            "obstacles_end": td["obstacles"].clone(),
            "steps": torch.zeros(N, dtype=torch.long),
            "path_length": torch.zeros(N),
            "success": torch.zeros(N, dtype=torch.bool),
            "collision": torch.zeros(N, dtype=torch.bool),
            "out_of_field": torch.zeros(N, dtype=torch.bool),
            "timeout": torch.zeros(N, dtype=torch.bool),
            "reward_sum": torch.zeros(N),
        },
        batch_size=[N],
    )
    alive = torch.ones(N, dtype=torch.bool)
    positions, rewards = [td["position"].clone()], []
    mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    with set_exploration_type(mode):
        for _ in range(limit):
            policy(td)
            nxt = env.step(td)["next"]
            r = torch.where(alive, nxt["reward"].squeeze(-1), torch.zeros(N))
            res["reward_sum"] += r
            rewards.append(r)
            done = nxt["done"].squeeze(-1)
            newly = done & alive
            if newly.any():
                for key in ("success", "collision", "out_of_field"):
                    res[key] = torch.where(newly, nxt[key].squeeze(-1), res[key])
                res["timeout"] = torch.where(newly, nxt["truncated"].squeeze(-1), res["timeout"])
                res["steps"] = torch.where(newly, nxt["steps"].squeeze(-1), res["steps"])
                res["path_length"] = torch.where(newly, nxt["path_length"].squeeze(-1), res["path_length"])
                res["obstacles_end"] = torch.where(newly[:, None, None], nxt["obstacles"], res["obstacles_end"])
            positions.append(torch.where(alive.unsqueeze(-1), nxt["position"], positions[-1]))
            alive &= ~done
            if not alive.any():
                break
            td = nxt.exclude("reward", "done", "terminated", "truncated")
    if alive.any():  # eval.max_steps shorter than the env's: count the rest as timeouts
        res["timeout"] |= alive
        res["steps"] = torch.where(alive, nxt["steps"].squeeze(-1), res["steps"])
        res["path_length"] = torch.where(alive, nxt["path_length"].squeeze(-1), res["path_length"])
    res.batch_size = []
    res["positions"] = torch.stack(positions, 1)
    res["rewards"] = torch.stack(rewards, 1) if rewards else torch.zeros(N, 0)
    res.batch_size = [N]
    return res


def optimal_lengths(res: TensorDictBase, env: FieldEnv) -> torch.Tensor:
    """Exact shortest path length ``[N]`` from each episode's start to its goal disk (inf: no path)."""
    plan = plan_batch(
        res["start"].double(),
        res["target"].double(),
        res["obstacles_start"].double(),
        env.width,
        env.height,
        radius=env.robot_radius,
        goal_radius=env.goal_radius,
    )
    return plan.length.float()


def summarize(res: TensorDictBase, optimal: torch.Tensor) -> dict[str, Any]:
    """The metric row of one target (see the module docstring)."""
    n = res.batch_size[0]
    s = res["success"]
    reachable = torch.isfinite(optimal)
    p, l = res["path_length"], optimal
    ratio = torch.where(s & reachable, p / l.clamp(min=1e-9), torch.full_like(p, float("nan")))
    spl_terms = torch.where(s & reachable, l / torch.maximum(p, l).clamp(min=1e-9), torch.zeros_like(p))

    def mean(x: torch.Tensor) -> float | None:
        x = x[~torch.isnan(x)]
        return None if x.numel() == 0 else round(float(x.mean()), 4)

    return {
        "episodes": n,
        "success_rate": round(float(s.float().mean()), 4),
        "collision_rate": round(float(res["collision"].float().mean()), 4),
        "out_of_field_rate": round(float(res["out_of_field"].float().mean()), 4),
        "timeout_rate": round(float(res["timeout"].float().mean()), 4),
        "mean_steps": mean(torch.where(s, res["steps"].float(), torch.tensor(float("nan")))),
        "mean_path_length": mean(torch.where(s, p, torch.tensor(float("nan")))),
        "optimal_path_length": mean(torch.where(reachable, l, torch.tensor(float("nan")))),
        "optimality_ratio": mean(ratio),
        "spl": round(float(spl_terms[reachable].mean()), 4) if reachable.any() else None,
        "unreachable": int((~reachable).sum()),
        "mean_reward_sum": round(float(res["reward_sum"].mean()), 4),
    }


def evaluate(
    policy: Any,
    env_kwargs: dict[str, Any],
    targets: Sequence[Sequence[float]] | None = None,
    episodes: int = 1,
    seed: int = 0,
    deterministic: bool = True,
    max_steps: int | None = None,
    keep_rollouts: bool = False,
    start: Sequence[float] | str | None = None,
    random_episodes: int | None = None,
) -> dict[str, Any]:
    """Score ``policy`` on each target (or on the env's own target / random targets).

    Args:
        policy: a TensorDict module writing ``action`` (e.g. an actor, :class:`ExpertPolicy`).
        env_kwargs: :class:`FieldEnv` keyword arguments (``num_envs`` and ``target`` are set here).
        targets: fixed targets; None uses ``env_kwargs["target"]`` (which may be ``"random"``).
        episodes: episodes per target, all in one batched rollout.
        seed: env seed (random starts/targets, moving obstacles); the same seed gives the same episodes.
        keep_rollouts: also return the raw rollouts (for plots and notebooks) under ``"rollouts"``.
        start: start of the fixed-target episodes (None: ``env_kwargs["start"]``); a ``"random"`` target
            always gets random starts (random start/target pairs).
        random_episodes: episodes of a ``"random"`` target (None: ``episodes``).

    Returns:
        ``{"targets": {key: row}, "eval_wall_s": ..., ["rollouts": {key: TensorDict}]}``.
    """
    if targets is None:
        targets = [env_kwargs.get("target", "random")]
    rows: dict[str, Any] = {}
    rollouts: dict[str, TensorDict] = {}
    t0 = time.perf_counter()
    for tgt in targets:
        rand = isinstance(tgt, str)
        n = int(random_episodes if rand and random_episodes else episodes)
        kw = {**env_kwargs, "num_envs": n, "target": tgt, "seed": seed}
        if rand:
            kw["start"] = "random"
        elif start is not None:
            kw["start"] = start
        env = FieldEnv(**kw)
        if hasattr(policy, "bind_env"):
            policy.bind_env(env)
        res = rollout(env, policy, deterministic=deterministic, max_steps=max_steps)
        key = "random" if isinstance(tgt, str) else target_key(tgt)
        rows[key] = summarize(res, optimal_lengths(res, env))
        rows[key]["target"] = tgt if isinstance(tgt, str) else [float(v) for v in tgt]
        if keep_rollouts:
            res["optimal_path_length"] = optimal_lengths(res, env)
            rollouts[key] = res
        log.info("eval %s: %s", key, rows[key])
    out: dict[str, Any] = {"targets": rows, "eval_wall_s": round(time.perf_counter() - t0, 3)}
    if keep_rollouts:
        out["rollouts"] = rollouts
    return out


def write_eval_json(result: dict[str, Any], path: str | Path, **extra: Any) -> dict[str, Any]:
    """Write ``eval.json`` (the rollouts, if any, are left out) and return what was written."""
    data = {k: v for k, v in result.items() if k != "rollouts"}
    data.update(extra)
    Path(path).write_text(json.dumps(data, indent=1, default=_json_default))
    return data


def _json_default(o: Any) -> Any:
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, torch.Tensor):
        return o.tolist()
    return str(o)


def main() -> None:
    """Console script ``rsac-eval`` (Hydra app over ``conf/``)."""
    import hydra
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import DictConfig

    from rsac_rl.configs import ConfigError, conf_dir, env_kwargs, eval_env_config, eval_env_record, to_plain, validate

    @hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="config")
    def _run(cfg: DictConfig) -> None:
        try:
            validate(cfg)
            kw = env_kwargs(eval_env_config(cfg))
            probe = FieldEnv(**{**kw, "num_envs": 1})
            if cfg.get("checkpoint"):
                from rsac_rl.evaluation.checkpoint import load_policy, read_checkpoint, trained_env

                ckpt = read_checkpoint(cfg.checkpoint)
                policy, meta = load_policy(ckpt)
                if meta["obs_dim"] != probe.obs_dim or meta["action"] != probe.action_mode:
                    raise ConfigError(
                        f"checkpoint={cfg.checkpoint!r} expects obs_dim {meta['obs_dim']} / action "
                        f"{meta['action']!r}, the env gives {probe.obs_dim} / {probe.action_mode!r}"
                    )
                name, train_env = str(cfg.checkpoint), trained_env(ckpt)
            elif cfg.get("policy") == "expert":
                from rsac_rl.planning.expert import EnvBoundExpert

                policy = EnvBoundExpert(clearance=float(cfg.expert.clearance))
                name, train_env = "expert", None
            else:
                raise ConfigError("rsac-eval needs policy=expert or checkpoint=PATH")
        except (ConfigError, ValueError) as e:
            log.error("%s", e)
            sys.exit(2)
        if cfg.get("threads"):
            torch.set_num_threads(int(cfg.threads))
        targets = to_plain(cfg.eval.targets)
        out_dir = Path(HydraConfig.get().runtime.output_dir)
        result = evaluate(
            policy,
            kw,
            targets=targets,
            episodes=int(cfg.eval.episodes),
            start=to_plain(cfg.eval.get("start")),
            random_episodes=cfg.eval.get("random_episodes"),
            seed=int(cfg.seed),
            deterministic=bool(cfg.eval.deterministic),
            max_steps=cfg.eval.max_steps,
            keep_rollouts=bool(cfg.eval.plots),
        )
        write_eval_json(result, out_dir / "eval.json", policy=name, **eval_env_record(cfg, train_env))
        if cfg.eval.plots:
            from rsac_rl.analysis.figures import plot_paths

            plot_paths(result["rollouts"], out_dir / "plots", probe)
        log.info("wrote %s", out_dir / "eval.json")

    _run()


if __name__ == "__main__":
    main()
