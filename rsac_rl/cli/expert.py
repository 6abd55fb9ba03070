"""``rsac-expert``: collect an expert dataset and save it in the Hydra run dir (see the README).

``rsac-expert expert.frames=100000 expert.num_envs=256 env.target=random`` rolls the expert out for
``expert.num_envs`` robots at once (:func:`~rsac_rl.data.expert_dataset.collect_expert_data`) and writes
``<run dir>/expert_dataset``. A bad config or env geometry logs one line and exits with status 2.
"""

from __future__ import annotations

import logging
from pathlib import Path

from omegaconf import DictConfig

from rsac_rl.cli.common import hydra_app
from rsac_rl.configs import env_kwargs, expert_options

log = logging.getLogger(__name__)

__all__ = ["check_inputs", "main"]


def check_inputs(cfg: DictConfig) -> None:
    """Build the env once, so geometry errors (a start inside an obstacle, a bad layout file) raise
    ``ValueError`` before any work."""
    from rsac_rl.envs import FieldEnv

    FieldEnv(**env_kwargs(cfg.env, num_envs=1))


def _collect(cfg: DictConfig) -> None:
    """Collect ``expert.frames`` transitions and save them as ``<run dir>/expert_dataset``."""
    from hydra.core.hydra_config import HydraConfig

    from rsac_rl.data.expert_dataset import collect_expert_data, dataset_meta, save_dataset
    from rsac_rl.threads import set_threads

    if cfg.threads:
        set_threads(cfg.threads)  # the process's decision: the envs' thread rule keeps it (rsac_rl.threads)
    kw = env_kwargs(cfg.env)
    out = Path(HydraConfig.get().runtime.output_dir) / "expert_dataset"
    data = collect_expert_data(
        kw,
        cfg.expert.frames,
        cfg.expert.num_envs,
        cfg.expert.clearance,
        cfg.expert.noise,
        cfg.expert.random_starts,
        cfg.seed,
        kind=cfg.expert.kind,
        **expert_options(cfg.expert),
    )
    e = cfg.expert
    meta = dataset_meta(
        data, kw, clearance=e.clearance, noise=e.noise, kind=e.kind, kind_noise=e.kind_noise, seed=cfg.seed
    )
    save_dataset(data, out, meta)
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    mb, frames = size / 1e6, meta["frames"]
    log.info("wrote %d transitions to %s (%.1f MB, %.1f MB per 1e5)", frames, out, mb, mb * 1e5 / frames)


def main() -> None:
    """Console script ``rsac-expert`` (Hydra app over ``conf/``)."""
    hydra_app(_collect, check=check_inputs, job_name="expert_dataset", prog="rsac-expert", description=__doc__ or "")


if __name__ == "__main__":
    main()
