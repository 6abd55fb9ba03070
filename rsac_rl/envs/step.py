"""The whole step of :class:`~rsac_rl.envs.field_env.FieldEnv` as one pure function of (state, action).

:func:`env_step` chains :func:`~rsac_rl.envs.physics.displacement`, the physics (obstacle motion, swept
collisions, goal test, lidar; :func:`~rsac_rl.envs.physics.physics_step`), the reward
(:func:`~rsac_rl.envs.reward.step_reward`), the episode flags and the observation. It reads no env
attribute, draws no random number (the obstacles' direction draws come in as ``theta``) and never writes a
tensor in place, so ``torch.compile(env_step, fullgraph=True)`` takes it in one graph, and the gymnasium
envs call it directly on tensors. Input validation (:func:`~rsac_rl.envs.physics.check_action`) stays
outside it.

State (``N`` robots, ``K`` obstacles, ``R`` lidar rays): a ``dict`` with the keys :data:`STATE_KEYS`:
``position``, ``target`` ``[N, 2]``; ``obstacles`` ``[N, K, 4]``; ``layout_seed``, ``steps`` ``[N, 1]``
int64; ``path_length`` ``[N, 1]`` float32; ``success``, ``collision``, ``out_of_field`` ``[N, 1]`` bool
(for the episode so far); ``dist`` ``[N]`` (distance to the target) and ``lidar`` ``[N, R]`` (the last
readings). The first nine are also outputs of the env, with the same shapes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import torch

from rsac_rl.envs.geometry import RayTable
from rsac_rl.envs.kinematics import Kinematics
from rsac_rl.envs.noise import NoiseSpec
from rsac_rl.envs.physics import _Geometry, displacement, observation, physics_step
from rsac_rl.envs.polygon_dense import DenseTables
from rsac_rl.envs.polygon_geometry import PolyGeometry, PolyTables
from rsac_rl.envs.polygon_physics import poly_physics_step
from rsac_rl.envs.reward import RewardConfig, step_reward

__all__ = [
    "COMPILE_OPTIONS",
    "OUTPUT_KEYS",
    "STATE_KEYS",
    "StepConfig",
    "StepTables",
    "env_step",
    "public_keys",
    "state_keys",
]

#: Inductor options for the compiled ``env_step`` (AOTInductor or ``torch.compile``). Its tiling heuristics
#: leave loops that read the obstacles' ``[N, K, 4]`` rows (stride 4) scalar; without them they are vectorised
#: (4,096 robots: ~1.4x steps/s).
COMPILE_OPTIONS = {"cpp.enable_tiling_heuristics": False}

#: The state tensors; all but the last two are outputs of the env too.
STATE_KEYS = (
    "position",
    "target",
    "obstacles",
    "layout_seed",
    "path_length",
    "steps",
    "success",
    "collision",
    "out_of_field",
    "dist",
    "lidar",
)
#: What a step adds to the public state: ``observation`` ``[N, 5 + 2R]``, ``reward`` ``[N, 1]`` float32,
#: ``done``, ``terminated``, ``truncated`` ``[N, 1]`` bool.
OUTPUT_KEYS = ("observation", "reward", "done", "terminated", "truncated")


@dataclass(frozen=True)
class StepConfig:
    """The constants of :func:`env_step` (hashable: a compiled step specialises on them).

    Attributes: ``geometry`` (field size, radii, speeds), ``reward`` (magnitudes), ``max_steps``
    (truncation), ``discrete`` (heading-index actions), ``moving`` (obstacles move: ``theta`` given),
    ``poly`` (a polygon field: :mod:`rsac_rl.envs.polygon_physics` steps it; None: the rectangle step),
    ``kin`` (a steering robot, :mod:`rsac_rl.envs.kinematics`; None: holonomic) and ``noise``
    (:mod:`rsac_rl.envs.noise`; None: none); with either, :mod:`rsac_rl.envs.robot_step` steps it.
    """

    geometry: _Geometry
    reward: RewardConfig
    max_steps: int
    discrete: bool
    moving: bool
    poly: PolyGeometry | None = None
    kin: Kinematics | None = None
    noise: NoiseSpec | None = None


def state_keys(cfg: StepConfig) -> tuple[str, ...]:
    """The state's keys for ``cfg``: :data:`STATE_KEYS`, then ``heading``, ``velocity`` (steering robots)
    and ``noise_scale``, ``action_queue``, ``seen_lidar`` (noise on)."""
    keys = STATE_KEYS
    if cfg.kin is not None:
        keys += ("heading", "velocity")
    if cfg.noise is not None:
        keys += ("noise_scale", "action_queue", "seen_lidar")
    return keys


def public_keys(cfg: StepConfig) -> tuple[str, ...]:
    """The state keys the env outputs: the first nine of :data:`STATE_KEYS`, and ``heading``, ``velocity``
    for a steering robot."""
    return STATE_KEYS[:-2] + (("heading", "velocity") if cfg.kin is not None else ())


def physics(p0, disp, xywh, target, theta, tables, cfg, g):  # noqa: ANN001, ANN201
    """The rectangle or polygon physics of one move (:func:`~rsac_rl.envs.physics.physics_step`'s returns)."""
    if cfg.poly is not None and tables.poly is not None:
        return poly_physics_step(p0, disp, xywh, target, theta, tables.poly, g, cfg.poly, tables.dense)
    return physics_step(p0, disp, xywh, target, theta, tables.rays, tables.field, g)


class StepTables(NamedTuple):
    """Constant tensors of :func:`env_step`: the lidar's rays, ``field`` ``[2]`` (width, height) and the
    discrete actions' unit vectors ``headings`` ``[H, 2]``; ``poly``: a polygon field's pieces, edges and
    circles (None for rectangle fields); ``dense``: a polygon field's tables for the compiled CPU step
    (:mod:`rsac_rl.envs.polygon_dense`; set by :func:`rsac_rl.envs.aot.batched_step`, None: the dense forms
    of :mod:`rsac_rl.envs.polygon_physics`)."""

    rays: RayTable
    field: torch.Tensor
    headings: torch.Tensor
    poly: PolyTables | None = None
    dense: DenseTables | None = None


def env_step(
    state: dict[str, torch.Tensor],
    action: torch.Tensor,
    theta: torch.Tensor | None,
    tables: StepTables,
    cfg: StepConfig,
    noise: torch.Tensor | None = None,
) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
    """One step of ``N`` robots (motion, swept collisions, reward, flags, lidar, obstacle motion).

    Args:
        state: the state before the step (module docstring; never modified).
        action: ``[N, 2]`` float in ``[-1, 1]`` (continuous) or ``[N]`` heading indices, already validated.
        theta: ``[N, K]`` uniform ``[0, 1)`` draws of the obstacles' move directions (None: static field).
        tables, cfg: the env's constants.
        noise: ``[N, 2R + 5]`` standard normal draws (:mod:`rsac_rl.envs.noise`; None: no noise).

    Returns:
        The state after the step (new tensors) and the step's outputs :data:`OUTPUT_KEYS`.
    """
    if cfg.kin is not None or cfg.noise is not None:
        return _robot_step(state, action, theta, tables, cfg, noise)
    g = cfg.geometry
    p0 = state["position"]
    headings = tables.headings if cfg.discrete else None
    disp = displacement(action, p0.shape[0], g.step_length, headings)
    theta = theta if cfg.moving else None
    phys = physics(p0, disp, state["obstacles"], state["target"], theta, tables, cfg, g)
    new, flags = _episode(state, phys, cfg)
    obs = observation(new["position"], state["target"], new["lidar"], state["lidar"], tables.field, g)
    return new, {"observation": obs, **flags}


def _episode(
    state: dict[str, torch.Tensor], phys: tuple[torch.Tensor, ...], cfg: StepConfig
) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
    """The state after a step's physics ``phys`` (:func:`physics`'s returns) and its reward and done flags."""
    new_pos, new_xywh, step_len, success, collision, left, dist, lidar = phys
    reward, out_now = step_reward(cfg.reward, state["dist"], dist, success, collision, left, cfg.geometry.step_length)
    terminated = (success | collision).unsqueeze(-1)
    steps = state["steps"] + 1
    truncated = (steps >= cfg.max_steps) & ~terminated
    new = dict(state) | {
        "position": new_pos,
        "obstacles": new_xywh,
        "path_length": state["path_length"] + step_len.unsqueeze(-1),
        "steps": steps,
        "success": state["success"] | success.unsqueeze(-1),
        "collision": state["collision"] | collision.unsqueeze(-1),
        "out_of_field": state["out_of_field"] | out_now.unsqueeze(-1),
        "dist": dist,
        "lidar": lidar,
    }
    flags = {"reward": reward.unsqueeze(-1), "done": terminated | truncated}
    return new, flags | {"terminated": terminated, "truncated": truncated}


def _robot_step(
    state: dict[str, torch.Tensor],
    action: torch.Tensor,
    theta: torch.Tensor | None,
    tables: StepTables,
    cfg: StepConfig,
    noise: torch.Tensor | None,
) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
    """:func:`env_step` of a steering or noisy robot (:mod:`rsac_rl.envs.robot_step`)."""
    from rsac_rl.envs.robot_step import robot_actuation, robot_lidar, robot_motion, robot_observation

    g = cfg.geometry
    theta = theta if cfg.moving else None
    executed, queue = robot_actuation(state, action, noise, cfg)
    if cfg.kin is None:
        disp = displacement(executed, executed.shape[0], g.step_length, None)
        phys = physics(state["position"], disp, state["obstacles"], state["target"], theta, tables, cfg, g)
        new, flags = _episode(state, phys, cfg)
    else:
        pos, xywh, length, success, collision, left, dist, heading, vel = robot_motion(
            state, executed, theta, tables, cfg
        )
        lidar = robot_lidar(pos, heading, xywh, tables, cfg)
        new, flags = _episode(state, (pos, xywh, length, success, collision, left, dist, lidar), cfg)
        new["heading"], new["velocity"] = heading[:, None], vel
    prev_seen = state["seen_lidar"] if cfg.noise is not None else state["lidar"]
    obs, seen = robot_observation(new, prev_seen, noise, tables, cfg)
    if cfg.noise is not None:
        new["seen_lidar"], new["action_queue"] = seen, queue
    return new, {"observation": obs, **flags}
