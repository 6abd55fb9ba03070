"""``rsac-train``: train one config (Hydra app over ``conf/``; ``-m`` for multirun sweeps).

The work is :class:`rsac_rl.training.Trainer`; this main checks the config and the inputs (env geometry,
evaluation env, expert dataset) before any run artefact exists, then runs the Trainer and logs the result.
"""

from __future__ import annotations

import logging
from pathlib import Path

from omegaconf import DictConfig

from rsac_rl.cli.common import hydra_app
from rsac_rl.configs import ConfigError, env_kwargs, eval_env_config
from rsac_rl.evaluation.env_record import layout_seed_overlap

log = logging.getLogger(__name__)

__all__ = ["check_inputs", "main"]


def check_inputs(cfg: DictConfig) -> None:
    """Build the training and evaluation envs once (geometry, layout files) and read the expert dataset's
    header: a bad input fails here with one :class:`ConfigError` / ``ValueError``. The evaluation env must
    give the policy the same observation size and action mode; a warning when random fields overlap."""
    from rsac_rl.data.expert_dataset import load_dataset
    from rsac_rl.envs import FieldEnv

    train_env = FieldEnv(**env_kwargs(cfg.env, num_envs=1))
    ev = eval_env_config(cfg)
    probe = FieldEnv(**env_kwargs(ev, num_envs=1))
    if (probe.obs_dim, probe.action_mode) != (train_env.obs_dim, train_env.action_mode):
        raise ConfigError(
            f"eval.env gives observations of size {probe.obs_dim} / {probe.action_mode!r} actions, the policy "
            f"is trained on {train_env.obs_dim} / {train_env.action_mode!r} (keep lidar_rays and action)"
        )
    overlap = layout_seed_overlap(cfg.env, ev)
    if overlap is not None and cfg.eval.env:
        log.warning("evaluation fields %s overlap the training fields: not a held-out evaluation", list(overlap))
    if cfg.expert.dataset:
        load_dataset(cfg.expert.dataset, obs_dim=train_env.obs_dim, action=train_env.action_mode)


def _train(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    from rsac_rl.training.reuse import reuse_or_train
    from rsac_rl.training.trainer import Trainer

    run_dir = Path(HydraConfig.get().runtime.output_dir)
    out = reuse_or_train(cfg, run_dir, lambda: Trainer(cfg, run_dir).run())  # the Trainer only if not reused
    for key, row in out["targets"].items():
        log.info(
            "eval %s: success %.2f, path %.1f, optimal %.1f, ratio %s, spl %s",
            key,
            row["success_rate"],
            row["mean_path_length"] or float("nan"),
            row["optimal_path_length"] or float("nan"),
            row["optimality_ratio"],
            row["spl"],
        )
    log.info("train_wall_s %.1f, env_frames %d -> %s", out["train_wall_s"], out["env_frames"], run_dir)


def main() -> None:
    """Console script ``rsac-train``."""
    hydra_app(_train, check=check_inputs, job_name="train")


if __name__ == "__main__":
    main()
