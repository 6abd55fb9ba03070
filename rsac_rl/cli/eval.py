"""``rsac-eval``: score a checkpoint or the expert with the project's evaluator (a Hydra app over the same
config tree as ``rsac-train``), writing ``eval.json`` and ``plots/path_*.png`` into the run dir.

``rsac-eval policy=expert env.target=[500,500]`` or ``rsac-eval checkpoint=PATH env.dynamic=true
eval.episodes=1000``. Bad input (config values, a missing or foreign checkpoint) gives one line
``[rsac_rl] ERROR: ...`` and exit status 2, and leaves no run dir behind; a missing checkpoint file or no
policy at all is found before torch loads.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

from omegaconf import DictConfig

from rsac_rl.cli.common import fail, hydra_app
from rsac_rl.configs import ConfigError, env_kwargs, eval_env_config, to_plain

if TYPE_CHECKING:
    from rsac_rl.envs import FieldEnv

__all__ = ["main"]

log = logging.getLogger(__name__)


def _policy(cfg: DictConfig, probe: FieldEnv) -> tuple[Any, str, Any]:
    """``(policy, name, training env config or None)`` of ``checkpoint=``, ``policy=expert`` or ``policy=random``.

    Raises:
        ConfigError, ValueError: neither is given, or the checkpoint is unreadable or does not fit ``probe``.
    """
    if cfg.checkpoint:
        from rsac_rl.evaluation.checkpoint import load_policy, read_checkpoint, trained_env

        ckpt = read_checkpoint(cfg.checkpoint)
        policy, meta = load_policy(ckpt)
        if meta["obs_dim"] != probe.obs_dim or meta["action"] != probe.action_mode:
            raise ConfigError(
                f"checkpoint={cfg.checkpoint!r} expects obs_dim {meta['obs_dim']} / action "
                f"{meta['action']!r}, the env gives {probe.obs_dim} / {probe.action_mode!r}"
            )
        trained = trained_env(ckpt)
        _warn_other_field(trained, eval_env_config(cfg).get("layout"))
        return policy, cfg.checkpoint, trained
    if cfg.policy == "expert":
        from rsac_rl.planning.expert import EnvBoundExpert

        e = cfg.expert
        expert = EnvBoundExpert(
            e.kind, clearance=e.clearance, seed=cfg.seed, kind_noise=e.kind_noise, headings=e.headings
        )
        return expert, "expert" if e.kind == "exact" else f"expert:{e.kind}", None
    if cfg.policy == "random":
        from rsac_rl.evaluation.policies import UniformRandomPolicy

        return UniformRandomPolicy(seed=cfg.seed), "random", None
    raise ConfigError("rsac-eval needs policy=expert, policy=random or checkpoint=PATH")


def _warn_other_field(trained: dict[str, Any] | None, layout: Any) -> None:
    """One warning line when the checkpoint was trained on another ``env.layout`` than the one it is scored on
    (``rsac-eval`` scores on the env of its own config: a field policy would silently meet the paper map)."""
    if trained is None or str(trained.get("layout")) == str(layout):
        return
    log.warning(
        "the checkpoint was trained on env.layout=%s and is scored on env.layout=%s (give env.layout=... to "
        "score it on its own field)",
        trained.get("layout"),
        layout,
    )


def _check(cfg: DictConfig) -> None:
    """What to score is given (a checkpoint file that exists: checked before torch loads), then the evaluation
    env is built once, so geometry errors (a target inside an obstacle) fail before any work."""
    if cfg.checkpoint and not Path(cfg.checkpoint).is_file():
        raise ConfigError(f"checkpoint: file {str(cfg.checkpoint)!r} does not exist")
    if not cfg.checkpoint and cfg.policy not in ("expert", "random"):
        raise ConfigError("rsac-eval needs policy=expert, policy=random or checkpoint=PATH")
    from rsac_rl.envs import FieldEnv

    FieldEnv(**env_kwargs(eval_env_config(cfg), num_envs=1))


def _run(cfg: DictConfig) -> None:
    """Score the policy of ``cfg`` and write ``eval.json`` (and plots) into the Hydra run dir."""
    import torch
    from hydra.core.hydra_config import HydraConfig

    from rsac_rl.envs import FieldEnv
    from rsac_rl.evaluation.env_record import eval_env_record
    from rsac_rl.evaluation.evaluate import evaluate, write_eval_json

    kw = env_kwargs(eval_env_config(cfg))
    probe = FieldEnv(**{**kw, "num_envs": 1})
    try:
        policy, name, train_env = _policy(cfg, probe)
    except (ConfigError, ValueError) as e:  # an unreadable or foreign checkpoint: nothing written yet
        fail(str(e))
    from rsac_rl.safety import safety_record, wear
    from rsac_rl.threads import set_threads

    policy = wear(policy, cfg.eval.shield, cfg.eval.recovery, cfg.eval.recovery_by)
    if cfg.threads:
        set_threads(cfg.threads)  # the process's decision: the envs' thread rule keeps it (rsac_rl.threads)
    torch.manual_seed(cfg.seed)  # sampled actions (eval.deterministic=false): the same seed, the same episodes
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    result = evaluate(
        policy,
        kw,
        targets=to_plain(cfg.eval.targets),
        episodes=cfg.eval.episodes,
        start=to_plain(cfg.eval.start),
        random_episodes=cfg.eval.random_episodes,
        seed=cfg.seed,
        deterministic=cfg.eval.deterministic,
        max_steps=cfg.eval.max_steps,
        keep_rollouts=cfg.eval.plots,
    )
    record = {"policy": name, **safety_record(cfg.eval), **eval_env_record(cfg, train_env)}
    write_eval_json(result, out_dir / "eval.json", **record)
    if cfg.eval.plots:
        from rsac_rl.evaluation.figures import plot_paths

        plot_paths(result["rollouts"], out_dir / "plots", probe)
    log.info("wrote %s", out_dir / "eval.json")


def main() -> None:
    """Console script ``rsac-eval`` (Hydra app over ``conf/``, see :func:`rsac_rl.cli.common.hydra_app`)."""
    hydra_app(_run, check=_check, job_name="evaluate", prog="rsac-eval", description=__doc__ or "")


if __name__ == "__main__":
    main()
