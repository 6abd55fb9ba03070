"""The project's one evaluator: batched rollouts -> per-target metrics -> ``eval.json``.

Any policy that reads a :class:`~rsac_rl.envs.FieldEnv` TensorDict and writes ``action`` can be scored:
a learned actor from a checkpoint, the expert, or anything else. All episodes of one target are one
``FieldEnv(num_envs=episodes)`` rollout (:func:`rsac_rl.evaluation.rollout.rollout`); each robot's first
episode counts.

Metrics per target (``eval.json`` → ``targets`` → ``"x,y"`` or ``"random"``, see
:mod:`rsac_rl.evaluation.metrics`): ``episodes``; the endings ``success_rate``, ``collision_rate``,
``timeout_rate`` (they sum to 1) and ``stuck_rate`` (time-outs without progress); ``touched_boundary_rate``
(tried to leave the field at least once: not an ending, the robot is held at the boundary and goes on;
``out_of_field_rate`` is its older name, the same number); ``mean_steps`` and ``mean_path_length`` (over
successful episodes); ``optimal_path_length`` (the exact optimum to the goal disk, over every episode with a
path) and ``optimal_path_length_success`` (the same over the successful episodes, the ones
``mean_path_length`` averages); ``optimality_ratio``, ``spl``, ``unreachable``, ``mean_reward_sum`` and
``target``. ``eval.json`` carries each key's definition under ``definitions``
(:data:`~rsac_rl.evaluation.metrics.METRIC_DEFINITIONS`).

CLI: ``rsac-eval`` (:mod:`rsac_rl.cli.eval`).
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict

from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.metrics import METRIC_DEFINITIONS, optimal_lengths, summarize
from rsac_rl.evaluation.rollout import rollout
from rsac_rl.paper import target_key

__all__ = ["evaluate", "optimal_lengths", "rollout", "summarize", "write_eval_json"]

log = logging.getLogger(__name__)


def evaluate(
    policy: Any,
    env_kwargs: dict[str, Any],
    targets: Sequence[Sequence[float] | str] | None = None,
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
        policy: a TensorDict module writing ``action`` (e.g. an actor, :class:`ExpertPolicy`); a policy with
            ``bind_env`` (:class:`~rsac_rl.planning.expert.EnvBoundExpert`) is bound to each target's env.
        env_kwargs: :class:`FieldEnv` keyword arguments (``num_envs``, ``target`` and ``seed`` are set here).
        targets: fixed targets ``[x, y]`` and/or ``"random"``; None uses ``env_kwargs["target"]``.
        episodes: episodes per target, all in one batched rollout.
        seed: env seed (random starts/targets, moving obstacles); the same seed gives the same episodes.
        deterministic: act with the policy's mode, else sample.
        max_steps: step limit of the episodes (None: the env's ``max_steps``).
        keep_rollouts: also return the episode results (for plots and notebooks) under ``"rollouts"``.
        start: start of the fixed-target episodes (None: ``env_kwargs["start"]``); a ``"random"`` target
            always gets random starts (random start/target pairs).
        random_episodes: episodes of a ``"random"`` target (None: ``episodes``).

    Returns:
        ``{"targets": {key: row}, "eval_wall_s": ..., ["rollouts": {key: TensorDict [N]}]}``; a kept
        rollout is :func:`~rsac_rl.evaluation.rollout.rollout`'s result plus ``optimal_path_length`` ``[N]``
        (each episode's optimum to the goal disk).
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
        optimal = optimal_lengths(res, env)  # planned once per target: the metrics and the kept rollouts
        key = "random" if rand else target_key(tgt)
        rows[key] = summarize(res, optimal)
        if hasattr(policy, "summary"):  # e.g. a SafetyShield's intervention counts for this target
            rows[key] |= policy.summary()
        rows[key]["target"] = tgt if rand else [float(v) for v in tgt]
        if keep_rollouts:
            res["optimal_path_length"] = optimal
            rollouts[key] = res
        log.info("eval %s: %s", key, rows[key])
    out: dict[str, Any] = {"targets": rows, "eval_wall_s": round(time.perf_counter() - t0, 3)}
    if keep_rollouts:
        out["rollouts"] = rollouts
    return out


def write_eval_json(result: dict[str, Any], path: str | Path, **extra: Any) -> dict[str, Any]:
    """Write ``eval.json`` (the rollouts, if any, are left out; ``extra`` keys added, then ``definitions``:
    what each metric of a target row means, :data:`~rsac_rl.evaluation.metrics.METRIC_DEFINITIONS`) and
    return what was written."""
    data = {k: v for k, v in result.items() if k != "rollouts"}
    data.update(extra)
    data["definitions"] = dict(METRIC_DEFINITIONS)
    Path(path).write_text(json.dumps(data, indent=1, default=_json_default))
    return data


def _json_default(o: Any) -> Any:
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, torch.Tensor):
        return o.tolist()
    return str(o)
