"""``rsac-train``: train one config (Hydra app over ``conf/``; ``-m`` for multirun sweeps).

The work is :class:`rsac_rl.training.Trainer`; this main checks the config and the inputs (a run dir whose
``state.pt`` belongs to another config, env geometry, evaluation env, expert dataset) before any work, then
runs the Trainer and logs the result. A failed check: one line, exit 2, the run dir as it was.
"""

from __future__ import annotations

import logging
from pathlib import Path

from omegaconf import DictConfig

from rsac_rl.cli.common import hydra_app
from rsac_rl.configs import ConfigError, env_kwargs, eval_env_config
from rsac_rl.evaluation.env_record import layout_seed_overlap

log = logging.getLogger(__name__)

__all__ = ["check_inputs", "check_resume", "main"]


def check_resume(cfg: DictConfig, run_dir: Path) -> None:
    """Raise :class:`ConfigError` when ``run_dir`` holds a ``checkpoints/state.pt`` (that ``resume`` would
    continue) of another config: one line naming the keys that differ, saved vs now, and the two ways on.
    Keys of :data:`~rsac_rl.training.state.RESUME_FREE_KEYS` may differ (they steer or tag the run, or act
    after training); any other, the budget ``collector.total_frames`` included, may not (a key that only one
    config has, from older or newer code, is not compared: :func:`~rsac_rl.training.state.resume_mismatch`).
    Nothing to check with ``resume=false`` (it starts over) or in a run dir holding a copy (``reused.json``:
    it starts over unless it is a finished copy of this very config, :mod:`rsac_rl.training.reuse`)."""
    from omegaconf import OmegaConf

    from rsac_rl.training.reuse import REUSED_FILE
    from rsac_rl.training.state import RESUME_FREE_KEYS, resume_mismatch, saved_config

    if not cfg.get("resume", True) or (run_dir / REUSED_FILE).is_file():
        return
    saved = saved_config(run_dir)
    if saved is None:
        return
    now = OmegaConf.to_container(cfg, resolve=True)
    assert isinstance(now, dict)
    differ = resume_mismatch(saved, now)
    if not differ:
        return
    shown = ", ".join(f"{k} (saved {v0!r}, now {v1!r})" for k, v0, v1 in differ[:6])
    more = f" and {len(differ) - 6} more" if len(differ) > 6 else ""
    free = ", ".join(k + (".*" if k in ("eval", "logger") else "") for k in RESUME_FREE_KEYS)
    raise ConfigError(
        f"run dir {str(run_dir)!r} holds checkpoints/state.pt of another config: {shown}{more}; to go on, "
        f"start over there with resume=false or pick another hydra.run.dir (on resume only {free} may differ)"
    )


def check_inputs(cfg: DictConfig) -> None:
    """The run dir's ``state.pt`` fits this config (:func:`check_resume`); then build the training and
    evaluation envs once (geometry, layout files) and read the expert dataset's header: a bad input fails
    here with one :class:`ConfigError` / ``ValueError``. The evaluation env must give the policy the same
    observation size and action mode; a warning when random fields overlap."""
    from hydra.core.hydra_config import HydraConfig

    from rsac_rl.data.expert_dataset import load_dataset
    from rsac_rl.envs import FieldEnv

    check_resume(cfg, Path(HydraConfig.get().runtime.output_dir))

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
    hydra_app(_train, check=check_inputs, job_name="train", prog="rsac-train", description=__doc__ or "")


if __name__ == "__main__":
    main()
