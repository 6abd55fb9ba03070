"""Composing ``conf/config.yaml`` outside the Hydra app, as ``rsac-train`` would (benchmarks, reports, docs).

One helper for every script that needs the config of a command line without running it::

    from rsac_rl.compose import compose_config, composer
    cfg = compose_config(["+experiment=nstep", "algo.n_step=1", "seed=0"])
    with composer() as compose:  # one Hydra initialisation for many configs
        cfgs = [compose([f"seed={s}"]) for s in range(5)]

The schemas are registered first (:func:`rsac_rl.configs.register_configs`); the configs come back as Hydra
composes them (unresolved: interpolations such as ``arm: ${algo.name}`` resolve when read).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager

from omegaconf import DictConfig

from rsac_rl.configs import conf_dir, register_configs

__all__ = ["compose_config", "composer"]

#: The Hydra version base ``rsac-train`` runs with.
VERSION_BASE = "1.3"


@contextmanager
def composer(hydra: bool = False) -> Iterator[Callable[[Sequence[str]], DictConfig]]:
    """A function ``overrides -> config`` inside one Hydra initialisation over ``conf/`` (Hydra's global state
    is put back as it was on exit; inside a running Hydra app, where Hydra is initialised, this raises).

    Args:
        hydra: also return the ``hydra`` node (launcher, sweeper, runtime choices), as
            ``compose(..., return_hydra_config=True)`` does.
    """
    from hydra import compose, initialize_config_dir

    register_configs()

    def one(overrides: Sequence[str]) -> DictConfig:
        return compose("config", overrides=list(overrides), return_hydra_config=hydra)

    with initialize_config_dir(config_dir=str(conf_dir()), version_base=VERSION_BASE):
        yield one


def compose_config(overrides: Sequence[str] = (), hydra: bool = False) -> DictConfig:
    """``conf/config.yaml`` composed with ``overrides`` (``["algo=dqn", "seed=3"]``); see :func:`composer`."""
    with composer(hydra=hydra) as compose:
        return compose(overrides)
