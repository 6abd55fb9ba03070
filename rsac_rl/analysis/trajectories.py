"""Exploring trajectories (the API of ``notebooks/explore_trajectories.ipynb``): what a policy does in the
field, step by step.

This module loads the *subject* (a run's policy and its field, :func:`load_subject`) and builds the envs to
record it in (:func:`make_env`); it re-exports the rest of the notebook's API from where it lives:

- recording and episode results: :mod:`rsac_rl.evaluation.rollout` (:func:`record_episodes` ``[N, T]``,
  :func:`to_rollout` ``[N]``, the loop the evaluator uses too);
- outcomes, filters, episode tables, observation slices: :mod:`rsac_rl.analysis.episodes`;
- figures: :mod:`rsac_rl.analysis.trajectory_figures`; Markdown tables: :mod:`rsac_rl.analysis.tables`.

Example::

    from rsac_rl.analysis.trajectories import load_subject, make_env, record_episodes, to_rollout, filter_episodes
    subject = load_subject(None)                      # the committed demo run (tests/data/demo_run)
    env = make_env(subject.env_kwargs, robots=4, start="random", seed=0)
    rec = record_episodes(env, subject.policy, steps=300)          # [4, T]
    crashed = filter_episodes(to_rollout(rec), "collision")        # the episodes that ended in a collision
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tensordict import TensorDict

from rsac_rl.analysis.episodes import (
    OUTCOME_COLORS,
    OUTCOMES,
    action_headings,
    episode_table,
    filter_episodes,
    lidar_of,
    observation_parts,
    optimal_path,
    outcome_counts,
    outcome_line,
    outcomes,
    target_distance,
)
from rsac_rl.analysis.runs import Run, load_run
from rsac_rl.analysis.tables import markdown_table
from rsac_rl.analysis.trajectory_figures import (
    plot_compare_optimum,
    plot_episodes,
    plot_obstacle_frames,
    plot_step_signals,
)
from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.rollout import episode, episode_lengths, record_episodes, to_rollout, trajectory

__all__ = [
    "DEMO_RUN",
    "OUTCOMES",
    "OUTCOME_COLORS",
    "Subject",
    "action_headings",
    "default_env_kwargs",
    "episode",
    "episode_lengths",
    "episode_table",
    "filter_episodes",
    "lidar_of",
    "load_subject",
    "make_env",
    "markdown_table",
    "observation_parts",
    "optimal_path",
    "outcome_counts",
    "outcome_line",
    "outcomes",
    "plot_compare_optimum",
    "plot_episodes",
    "plot_obstacle_frames",
    "plot_step_signals",
    "record_episodes",
    "target_distance",
    "to_rollout",
    "trajectory",
]

#: The small real run the notebook shows by default (a checkout's ``tests/data/demo_run``: a few
#: seconds of ``rsac-train``, see its README.md); not part of a built wheel.
DEMO_RUN = Path(__file__).resolve().parents[2] / "tests" / "data" / "demo_run"


def default_env_kwargs(**overrides: Any) -> dict[str, Any]:
    """:class:`FieldEnv` keyword arguments of ``conf/env/static.yaml`` (the paper's field), with ``overrides``."""
    from omegaconf import OmegaConf

    from rsac_rl.configs import conf_dir, env_kwargs

    return env_kwargs(OmegaConf.load(Path(conf_dir()) / "env" / "static.yaml"), **overrides)


def make_env(env_kwargs: Mapping[str, Any], robots: int = 4, seed: int = 0, **overrides: Any) -> FieldEnv:
    """``FieldEnv(**env_kwargs)`` with ``robots`` robots, env seed ``seed`` and ``overrides`` (e.g.
    ``dynamic=True``, ``start="random"``, ``max_steps=400``). Two calls with the same arguments give the same
    episodes, so policies can be compared on them."""
    return FieldEnv(**{**dict(env_kwargs), **overrides, "num_envs": int(robots), "seed": int(seed)})


@dataclass
class Subject:
    """What the exploration notebook looks at: a policy and the env it acts in.

    Attributes:
        name: where the policy came from (a checkpoint path, or ``DEMO_RUN``'s).
        policy: reads ``observation``, writes ``action`` (and its distribution's parameters).
        meta: the checkpoint's ``policy_meta`` (``obs_dim``, ``action``, ``num_headings``, ``model``, ...).
        env_kwargs: :class:`FieldEnv` keyword arguments of the run (or the paper field).
        run: the loaded run dir, or None.
    """

    name: str
    policy: Any
    meta: dict[str, Any]
    env_kwargs: dict[str, Any]
    run: Run | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def evaluated(self) -> dict[str, TensorDict]:
        """The run's evaluated episodes (``rollouts.pt``: ``{target_key: TensorDict [N]}``), ``{}`` without."""
        return dict(self.run.rollouts or {}) if self.run is not None else {}

    def describe(self) -> str:
        """A few Markdown lines: source, action mode, network, field and run."""
        m = self.meta.get("model", {})
        kw = self.env_kwargs
        lines = [
            f"**policy**: {self.name}",
            f"- action: {self.meta.get('action')} (obs_dim {self.meta.get('obs_dim')}), algo "
            f"{self.meta.get('algo', 'rsac')}, net hidden={m.get('hidden')} depth={m.get('depth')} "
            f"residual={m.get('residual')}",
            f"- field: layout={kw.get('layout', 'paper')}, start={kw.get('start')}, target={kw.get('target')}, "
            f"dynamic={kw.get('dynamic', False)}",
        ]
        if self.run is not None:
            lines.append(f"- run: `{self.run.path}` (seed {self.run.seed}, overrides {self.run.overrides})")
        lines += [f"- {n}" for n in self.notes]
        return "\n".join(lines)


def load_subject(run_dir: str | Path | None = None, checkpoint: str = "last.pt") -> Subject:
    """The policy and env to explore.

    Args:
        run_dir: an ``rsac-train`` run dir (``.hydra/config.yaml``, ``checkpoints/<checkpoint>``, optionally
            ``rollouts.pt``): its actor (:func:`rsac_rl.evaluation.checkpoint.load_policy`) in its field.
            None: :data:`DEMO_RUN`, the committed demo run (real but far too short to learn the task).
        checkpoint: file name under ``run_dir/checkpoints`` (``last.pt`` or ``best.pt``) or a path.

    Raises:
        FileNotFoundError: ``run_dir`` has no ``eval.json`` or no such checkpoint (or, for None, the
            demo run is not there: an installed wheel has no ``tests/``).
        ValueError: the checkpoint does not fit the run's env (observation size or action mode).
    """
    from rsac_rl.configs import env_kwargs
    from rsac_rl.evaluation.checkpoint import load_policy

    run = load_run(DEMO_RUN if run_dir is None else run_dir)
    ck = Path(checkpoint)
    if not ck.is_absolute() and not ck.is_file():
        ck = run.path / "checkpoints" / checkpoint
    if not ck.is_file():
        raise FileNotFoundError(f"no checkpoint {ck}")
    kw = env_kwargs(run.config["env"]) if run.has_config and "env" in run.config else default_env_kwargs()
    policy, meta = load_policy(ck)
    probe = FieldEnv(**{**kw, "num_envs": 1})
    if meta["obs_dim"] != probe.obs_dim or meta["action"] != probe.action_mode:
        raise ValueError(
            f"{ck}: the policy expects obs_dim {meta['obs_dim']} / {meta['action']!r}, the run's env gives "
            f"{probe.obs_dim} / {probe.action_mode!r}"
        )
    notes = ["demo run: a few seconds of rsac-train, far too short to learn the task"] if run_dir is None else []
    return Subject(str(ck), policy, meta, kw, run, notes)
