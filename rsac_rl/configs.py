"""Typed configs: the schema of every config group as dataclasses in Hydra's ConfigStore, each field's
allowed range, and the helpers that turn config groups into keyword arguments.

The YAML files under ``conf/`` hold the values and their one-line comments; the dataclasses here hold the
keys, their types and their allowed ranges. Each YAML group file names its schema in its defaults list
(``conf/env/static.yaml``: ``- /schema/env@_here_``; the schemas live in a group of their own, ``schema``,
so no schema is an option of ``env``, ``model`` or ``algo``), so Hydra rejects an unknown or mistyped key when
it composes the config, and :func:`rsac_rl.config_checks.validate` checks every range (metadata
``lo``/``hi``/``choices`` of each field) and the few rules that tie two keys together. ``EnvConfig``'s fields are
:class:`~rsac_rl.envs.FieldEnv`'s keyword arguments (all but ``num_envs``, ``seed`` and ``device``, which the
consumer sets).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import MISSING, DictConfig, ListConfig, OmegaConf

#: Every ``algo.name``; the DQN family trains a greedy Q-network instead of a SAC actor.
SAC_ALGOS = ("rsac", "sac")
DQN_ALGOS = ("dqn", "d3qn")
ALGOS = SAC_ALGOS + DQN_ALGOS
STATELESS_EXPERTS = ("exact", "noisy", "headings")  # expert.kind values acting on the state alone (bc_online)
PROGRESS_REWARDS = ("euclidean", "geodesic")  # algo.progress_reward: the online rows' progress term (bc_online)
RECOVERY_BY = ("sample", "expert")  # eval.recovery_by: what a stuck robot acts on (rsac_rl.safety.wear)
LOGGER_BACKENDS = ("csv", "tensorboard", "wandb", "mlflow", "")

#: Keys renamed by the Trainer redesign: old key -> new key (None: removed, the message says what to use).
RENAMED_KEYS: dict[str, str | None] = {
    "algo.alpha": "algo.per_alpha",
    "algo.beta": "algo.per_beta",
    "expert.episodes": "expert.num_envs",
    "env.num_envs": None,
}
REMOVED_HINT = {"env.num_envs": "robots come from collector.num_envs (training) and eval.episodes (evaluation)"}


class ConfigError(ValueError):
    """A config value is invalid; the message names the key, the value and what is allowed."""


def num(
    default: Any = MISSING,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_incl: bool = False,
    hi_incl: bool = True,
) -> Any:
    """A dataclass field with a numeric range: ``(lo, hi]`` by default (``lo_incl``/``hi_incl`` close or
    open the ends; ``None`` = unbounded). ``None`` values pass (``Optional`` fields)."""
    return field(default=default, metadata={"lo": lo, "hi": hi, "lo_incl": lo_incl, "hi_incl": hi_incl})


def choice(default: Any = MISSING, *choices: Any) -> Any:
    """A dataclass field whose value must be one of ``choices``."""
    return field(default=default, metadata={"choices": choices})


# ------------------------------------------------------------------------------------------------ schema
@dataclass
class EnvRewardConfig:
    """``env.reward``: the reward magnitudes of the paper's Section 3.3 (see ``envs.RewardConfig``)."""

    progress: float = MISSING
    closer: float = MISSING
    farther: float = MISSING
    step: float = MISSING
    collision: float = MISSING
    out_of_field: float = MISSING
    goal: float = MISSING


@dataclass
class RandomLayoutConfig:
    """``env.random_layout``: how ``layout=random`` draws a field (``envs.RandomLayoutSpec``)."""

    num_obstacles: int = num(lo=0)
    min_size: float = num(lo=0)
    max_size: float = num(lo=0)
    #: ``envs.generators.GENERATORS`` then ``fields.generators.FIELD_GENERATORS`` (kept literal so the schema
    #: imports no torch; a test checks they agree)
    generator: str = choice(
        "rects", "rects", "touching", "overlapping", "compound", "polygons", "orchard", "farmyard", "fields"
    )
    field_slots: int = num(16, lo=0)  # real-field generators: fields stepped at once (robots split evenly)
    slot_lifetime: int = num(0, lo=0, lo_incl=True)  # steps before a slot's field is replaced (0: max_steps)


@dataclass
class RobotConfig:
    """``env.robot``: the robot's kinematics (:mod:`rsac_rl.envs.kinematics`); speeds and turns per step."""

    kinematics: str = choice("holonomic", "holonomic", "unicycle", "ackermann")
    v_min: float = 0.0  # slowest (most negative: reverse) forward speed; <= 0
    v_max: float | None = None  # fastest forward speed (None: step_length)
    w_max: float = math.pi / 4  # unicycle: largest turn rate (radians per step)
    accel: float = 0.0  # largest speed change per step (0: none)
    w_accel: float = 0.0  # unicycle: largest turn-rate change per step (0: none)
    min_turn_radius: float | None = None  # ackermann: smallest turning radius (None: 4 step lengths)
    max_steer: float = 0.6  # ackermann: largest steering angle (radians)
    steer_rate: float = 0.0  # ackermann: largest steering change per step (0: none)
    arc_tolerance: float | None = None  # arcs tested on chords within this (None: 1 % of step_length)
    start_heading: Any = "random"  # random | target (facing it) | an angle in radians


@dataclass
class NoiseConfig:
    """``env.noise``: sensor and actuation noise and latency (:mod:`rsac_rl.envs.noise`); all off by default."""

    lidar_std: float = num(0.0, lo=0, lo_incl=True)  # lidar range noise (field units, per reading)
    lidar_dropout: float = num(0.0, lo=0, hi=1, lo_incl=True, hi_incl=False)  # probability a ray returns nothing
    pose_std: float = num(0.0, lo=0, lo_incl=True)  # observed position error per axis (field units)
    heading_std: float = num(0.0, lo=0, lo_incl=True)  # observed heading error (radians)
    action_std: float = num(0.0, lo=0, lo_incl=True)  # executed action error (action units)
    latency_steps: int = num(0, lo=0, lo_incl=True)  # the action executes this many steps late
    randomize: bool = False  # each episode draws each level uniformly in [0, level] (domain randomisation)


@dataclass
class MapObservationConfig:
    """``env.map_observation``: the field's static map in the observation (:mod:`rsac_rl.envs.map_view`)."""

    kind: str = choice("none", "none", "raster", "rays")  # none | raster (C x C occupancies) | rays (map ranges)
    cells: int = num(16, lo=1)  # raster: the view is C x C points (C * C more observation values)
    cell_size: float | None = None  # the raster's cells (None: raster 2 step lengths, rays half a step)
    samples: int = num(3, lo=1)  # raster sub-points per cell side (occupancy = the fraction not free)
    rays: int = num(32, lo=1)  # rays: ranges to the robot-grown map along this many rays (more values)
    reach: float | None = None  # rays: how far they look (None: twice lidar_range)
    trace_steps: int = num(12, lo=1)  # rays: sphere-tracing steps (more: rays pass gates and run along walls)


@dataclass
class EnvConfig:
    """``env``: the keyword arguments of :class:`~rsac_rl.envs.FieldEnv` (less num_envs, seed, device)."""

    layout: str = MISSING
    start: Any = MISSING
    target: Any = MISSING
    dynamic: bool = MISSING
    obstacle_speed: float = num(lo=0, lo_incl=True)
    max_steps: int = num(lo=0)
    step_length: float = num(lo=0)
    goal_radius: float = num(lo=0)
    robot_radius: float = num(lo=0, lo_incl=True)
    action: str = choice(MISSING, "continuous", "discrete")
    num_headings: int = num(lo=1)
    lidar_rays: int = num(lo=0, lo_incl=True)
    lidar_range: float = num(lo=0)
    min_target_distance: float = num(lo=0, lo_incl=True)
    edge_target_prob: float = num(lo=0, hi=1, lo_incl=True)
    layout_seeds: list[int] = MISSING
    random_layout: RandomLayoutConfig = MISSING
    reward: EnvRewardConfig = MISSING
    compile: bool = MISSING
    robot: RobotConfig = field(default_factory=RobotConfig)
    noise: NoiseConfig = field(default_factory=NoiseConfig)
    map_observation: MapObservationConfig = field(default_factory=MapObservationConfig)


@dataclass
class ModelConfig:
    """``model``: the residual-like (or plain) MLP of actor and critics."""

    residual: bool = MISSING
    hidden: int = num(lo=0)
    depth: int = num(lo=0)
    target_bearing: bool = MISSING


@dataclass
class AlgoConfig:
    """``algo`` keys every algorithm has (SAC family and DQN family)."""

    name: str = choice(MISSING, *ALGOS)
    n_step: int = num(lo=0)
    gamma: float = num(lo=0, hi=1)
    batch_size: int = num(lo=0)
    buffer_size: int = num(lo=0)
    lr: float = num(lo=0)
    prioritized: bool = MISSING
    per_alpha: float = num(lo=0, hi=1, lo_incl=True)
    per_beta: float = num(lo=0, hi=1, lo_incl=True)
    expert_pretrain: bool = MISSING
    pretrain_steps: int = num(lo=0, lo_incl=True)
    expert_ratio: float = num(lo=0, hi=1, lo_incl=True)
    utd_ratio: float = num(lo=0)
    target_update: float = num(lo=0, hi=1)
    grad_clip: float | None = num(lo=0)
    fused: bool = MISSING
    compile: bool = MISSING
    prefetch: int | None = num(lo=0)
    parallel_update: bool = False  # continuous SAC: each update's critic half in a second thread (others: one)
    shield: bool = False  # collection policy (random warm-up frames too) wears the safety shield


@dataclass
class SACConfig(AlgoConfig):
    """``algo`` for ``rsac`` / ``sac`` (continuous SAC, or discrete SAC with ``env.action=discrete``)."""

    pretrain_batch_size: int | None = num(lo=0)
    pretrain_lr: float | None = num(lo=0)
    pretrain_cosine: bool = MISSING
    pretrain_parallel: bool = True  # critics' MC pre-training in a second thread while the actor's BC runs
    bc_weight: float = num(lo=0, lo_incl=True)
    bc_online: bool = MISSING
    progress_reward: str = choice("euclidean", *PROGRESS_REWARDS)  # online rows' progress term (bc_online)
    alpha_init: float = num(lo=0)
    target_entropy: Any = MISSING
    target_entropy_weight: float = num(lo=0, hi=1)


@dataclass
class DQNConfig(AlgoConfig):
    """``algo`` for ``dqn`` / ``d3qn`` (greedy Q-network on discrete headings)."""

    double: bool = MISSING
    dueling: bool = MISSING
    hard_update_interval: int | None = num(lo=1, lo_incl=True)
    loss_function: str = choice(MISSING, "l2", "l1", "smooth_l1")
    eps_init: float = num(lo=0, hi=1, lo_incl=True)
    eps_end: float = num(lo=0, hi=1, lo_incl=True)
    eps_annealing_frames: int = num(lo=1, lo_incl=True)
    margin: float = num(lo=0, lo_incl=True)


@dataclass
class CollectorConfig:
    """``collector``: how RL frames are collected."""

    num_envs: int = num(lo=0)
    frames_per_batch: int = num(lo=0)
    total_frames: int = num(lo=0, lo_incl=True)
    init_random_frames: int = num(lo=0, lo_incl=True)


@dataclass
class ExpertConfig:
    """``expert``: the offline expert experience (demonstrations of the expert of ``kind``, see
    :func:`rsac_rl.planning.expert.make_expert`)."""

    kind: str = choice(MISSING, "exact", "noisy", "headings", "bug")
    kind_noise: float = num(lo=0, lo_incl=True)
    headings: int = num(lo=1)
    clearance: float = num(lo=0, lo_incl=True)
    noise: float = num(lo=0, lo_incl=True)
    num_envs: int = num(lo=0)
    frames: int = num(lo=0)
    random_starts: bool = MISSING
    dataset: str | None = MISSING
    dagger_rounds: int = num(lo=0, lo_incl=True)
    dagger_steps: int | None = num(lo=0)
    label: str = choice(MISSING, "waypoint", "along_path")
    fallback_clearances: list[float] = field(default_factory=list)
    slot_lifetime: int = num(0, lo=0, lo_incl=True)  # generated fields: steps a demo field lives (0: the env's)


@dataclass
class EvalConfig:
    """``eval``: the final evaluation (and ``rsac-eval``)."""

    episodes: int = num(lo=0)
    targets: Any = MISSING
    start: Any = MISSING
    random_episodes: int | None = num(lo=0)
    deterministic: bool = MISSING
    max_steps: int | None = num(lo=0)
    plots: bool = MISSING
    use_best: bool = MISSING
    shield: bool = MISSING
    recovery: bool = MISSING
    recovery_by: str = choice(MISSING, *RECOVERY_BY)
    pretrained: bool = MISSING
    env: dict[str, Any] = field(default_factory=dict)


@dataclass
class LoggerConfig:
    """``logger``: TorchRL logger backend and interval."""

    backend: str | None = choice(MISSING, *LOGGER_BACKENDS, None)
    log_interval: int = num(lo=0)


@dataclass
class Config:
    """The whole config of ``rsac-train`` / ``rsac-eval`` / ``rsac-expert`` (``conf/config.yaml``)."""

    env: EnvConfig = MISSING
    model: ModelConfig = MISSING
    algo: Any = MISSING  # SACConfig or DQNConfig, chosen by the algo group
    collector: CollectorConfig = MISSING
    expert: ExpertConfig = MISSING
    eval: EvalConfig = MISSING
    logger: LoggerConfig = MISSING
    policy: str | None = choice(MISSING, "expert", "random", None)
    checkpoint: str | None = MISSING
    seed: int = MISSING
    device: str = MISSING
    threads: int | None = num(lo=0)
    resume: bool = MISSING
    checkpoint_interval: int = num(lo=0)
    experiment: str | None = MISSING
    arm: str | None = MISSING
    reuse_runs: str | None = MISSING


SCHEMAS = {"base_config": Config}
#: The group schemas, stored in the config group :data:`SCHEMA_GROUP` (``schema/env``, ``schema/sac``...) that
#: the YAML group files name in their defaults lists (``- /schema/env@_here_``): no option of ``env``,
#: ``model`` or ``algo``, so ``rsac-train --help`` does not offer them and ``algo=sac`` is the only way to SAC.
SCHEMA_GROUP = "schema"
GROUP_SCHEMAS = {"env": EnvConfig, "model": ModelConfig, "sac": SACConfig, "dqn": DQNConfig}


def register_configs() -> None:
    """Store the schemas in Hydra's ConfigStore (``base_config`` at the top; ``schema/env``, ``schema/model``,
    ``schema/sac``, ``schema/dqn``), which ``conf/config.yaml`` and the YAML group files name in their
    defaults lists."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    for name, node in SCHEMAS.items():
        cs.store(name=name, node=node)
    for name, node in GROUP_SCHEMAS.items():
        cs.store(group=SCHEMA_GROUP, name=name, node=node)


register_configs()  # at import: every Hydra main and hydra.compose user of this package finds the schemas


def conf_dir() -> Path:
    """The Hydra config tree: ``rsac_rl/conf`` in a built wheel, else ``conf/`` of the checkout."""
    here = Path(__file__).resolve().parent
    for cand in (here / "conf", here.parent / "conf"):
        if (cand / "config.yaml").is_file():
            return cand
    raise FileNotFoundError(f"no conf/config.yaml next to {here} (broken install?)")


def to_plain(value: Any) -> Any:
    """OmegaConf containers to plain Python (lists, dicts); anything else unchanged."""
    if isinstance(value, DictConfig | ListConfig):
        return OmegaConf.to_container(value, resolve=True)
    return value


#: The env config keys (= FieldEnv keyword arguments less num_envs, seed, device).
ENV_KEYS = tuple(f.name for f in dataclasses.fields(EnvConfig))


def env_kwargs(env_cfg: Mapping[str, Any], **overrides: Any) -> dict[str, Any]:
    """Keyword arguments of :class:`~rsac_rl.envs.FieldEnv` from the ``env`` config group (a relative
    layout file is resolved against the working directory)."""
    kw = {k: to_plain(env_cfg[k]) for k in ENV_KEYS if k in env_cfg}
    layout = kw.get("layout")
    if isinstance(layout, str) and layout not in ("paper", "random"):
        kw["layout"] = str(Path(layout).expanduser().resolve())
    kw.update(overrides)
    return kw


def demo_env_kwargs(env_cfg: Mapping[str, Any], expert_cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The env the demonstrations and DAgger rollouts run in: ``env`` with a generated field's slot replaced
    every ``expert.slot_lifetime`` steps when set (more fields in the same frames; the RL env keeps its own)."""
    kw = env_kwargs(env_cfg)
    lifetime = int(expert_cfg.get("slot_lifetime", 0) or 0)
    if lifetime:
        kw["random_layout"] = {**kw.get("random_layout", {}), "slot_lifetime": lifetime}
    return kw


def expert_options(expert_cfg: Mapping[str, Any]) -> dict[str, Any]:
    """The ``expert`` keys :func:`~rsac_rl.planning.expert.make_expert` takes by name: ``kind_noise``,
    ``headings``, ``label`` and ``fallback_clearances`` (the last two with their defaults for configs from
    before them: saved runs, hand-made expert configs)."""
    e = expert_cfg
    return {"kind_noise": e["kind_noise"], "headings": e["headings"], "label": e.get("label", "waypoint"),
            "fallback_clearances": tuple(to_plain(e.get("fallback_clearances", ())))}  # fmt: skip


def eval_env_config(cfg: DictConfig) -> DictConfig:
    """The env group the final evaluation uses: ``env`` with the ``eval.env`` overrides merged in (e.g.
    held-out ``layout_seeds``, another ``layout`` file, ``dynamic: true``); plain ``env`` when there are none."""
    over = cfg.eval.get("env") if "eval" in cfg else None
    if not over:
        return cfg.env
    return OmegaConf.merge(cfg.env, over)  # type: ignore[return-value]
