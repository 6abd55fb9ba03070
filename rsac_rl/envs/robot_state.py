"""What :class:`~rsac_rl.envs.field_env.FieldEnv` holds for a steering or noisy robot: the kinematics and
noise specs (``env.robot``, ``env.noise``), the extra state at reset and the noise draws of a step."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import torch

from rsac_rl.envs.kinematics import Kinematics, make_kinematics, stop_action
from rsac_rl.envs.noise import NoiseSpec, draw_count, draw_scale, make_noise, sense
from rsac_rl.envs.physics import observation

if TYPE_CHECKING:
    from rsac_rl.envs.field_env import FieldEnv

__all__ = ["RobotState"]


@dataclass(frozen=True)
class RobotState:
    """The robot model of an env: ``kin`` (None: holonomic), ``noise`` (None: none) and ``start_heading``
    (``"random"``: uniform per episode, ``"target"``: facing it, or radians)."""

    kin: Kinematics | None
    noise: NoiseSpec | None
    start_heading: str | float

    @classmethod
    def build(
        cls,
        robot: Mapping[str, Any] | None,
        noise: Mapping[str, Any] | None,
        step_length: float,
        action: str,
        lidar_rays: int,
    ) -> RobotState:
        """Check and build from the ``env.robot`` and ``env.noise`` mappings (ValueError naming the key)."""
        robot = dict(robot or {})
        kin = make_kinematics(robot, step_length)
        spec = make_noise(noise)
        start = robot.get("start_heading", "random")
        if isinstance(start, str) and start not in ("random", "target"):
            try:
                start = float(start)
            except ValueError:
                raise ValueError(f"env.robot.start_heading must be random, target or radians, got {start!r}") from None
        if action == "discrete" and (kin is not None or (spec is not None and (spec.latency_steps or spec.action_std))):
            raise ValueError(
                "env.robot.kinematics other than holonomic, env.noise.latency_steps and env.noise.action_std "
                "need env.action=continuous"
            )
        return cls(kin, spec, start if isinstance(start, str) else float(start))

    @property
    def active(self) -> bool:
        """Whether the env steps with :mod:`rsac_rl.envs.robot_step` (steering or noise)."""
        return self.kin is not None or self.noise is not None

    @property
    def kind(self) -> str:
        return "holonomic" if self.kin is None else self.kin.kind

    @property
    def tolerance(self) -> float:
        """How much larger than its radius the robot is simulated (the arcs' chord bound)."""
        return 0.0 if self.kin is None else self.kin.tolerance

    @property
    def specs(self) -> tuple[Kinematics | None, NoiseSpec | None]:
        return self.kin, self.noise

    def obs_dim(self, rays: int) -> int:
        """The observation's width: ``5 + 2R`` (holonomic), ``9 + 2R`` (steering)."""
        return (5 if self.kin is None else 9) + 2 * rays

    @property
    def target_at(self) -> int:
        """Where the observation's 2-vector to the target starts: 2 (holonomic: world frame), 4 (steering:
        the robot's frame, ahead and to the left)."""
        return 2 if self.kin is None else 4

    def initial_state(self, n: int, rays: int, device: torch.device | str) -> dict[str, torch.Tensor]:
        """The extra state tensors of ``n`` robots (:func:`rsac_rl.envs.step.state_keys`)."""
        s: dict[str, torch.Tensor] = {}
        if self.kin is not None:
            s["heading"] = torch.zeros(n, 1, device=device)
            s["velocity"] = torch.zeros(n, 2, device=device)
        if self.noise is not None:
            s["noise_scale"] = torch.ones(n, 6, device=device)
            stop = torch.tensor(stop_action(self.kin), device=device)
            s["action_queue"] = stop.expand(n, self.noise.latency_steps, 2).clone()
            s["seen_lidar"] = torch.zeros(n, rays, device=device)
        return s

    def draw_noise(
        self, n: int, rays: int, rng: torch.Generator, device: torch.device | str, example: bool = False
    ) -> torch.Tensor | None:
        """A step's standard normals ``[n, 2R + 5]`` (None without noise; ``example``: zeros, no draw)."""
        if self.noise is None:
            return None
        if example:
            return torch.zeros(n, draw_count(rays), device=device)
        return torch.randn(n, draw_count(rays), generator=rng, device=device)

    def _headings(self, env: FieldEnv, pos: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        m = pos.shape[0]
        if self.start_heading == "random":
            return (torch.rand(m, generator=env.rng, device=env.device) * 2 - 1) * math.pi
        if self.start_heading == "target":
            d = target - pos
            return torch.atan2(d[:, 1], d[:, 0])
        return torch.full((m,), float(self.start_heading), device=env.device)

    def reset_rows(self, env: FieldEnv, s: dict[str, torch.Tensor], idx: torch.Tensor) -> torch.Tensor:
        """Set the extra state of the robots ``idx`` starting new episodes in ``s`` (in place, copying the
        tensors first) and return their first observations."""
        from rsac_rl.envs.robot_step import ego_observation, robot_lidar

        for k in ("heading", "velocity", "noise_scale", "action_queue", "seen_lidar", "lidar"):
            if k in s:
                s[k] = s[k].clone()
        pos, target, m = s["position"][idx], s["target"][idx], idx.numel()
        heading = None
        if self.kin is not None:
            heading = self._headings(env, pos, target)
            s["heading"][idx] = heading[:, None]
            s["velocity"][idx] = 0.0
            s["lidar"][idx] = robot_lidar(pos, heading, s["obstacles"][idx], env._tables, env._cfg)
        lidar, seen_pos, seen_heading = s["lidar"][idx], pos, heading
        if self.noise is not None:
            scale = draw_scale(self.noise, m, env.rng, env.device)
            s["noise_scale"][idx] = scale
            s["action_queue"][idx] = torch.tensor(stop_action(self.kin), device=env.device)
            z = torch.randn(m, draw_count(env.lidar_rays), generator=env.rng, device=env.device)
            lidar, seen_pos, seen_heading = sense(lidar, pos, heading, z, scale, self.noise, env.lidar_range)
            s["seen_lidar"][idx] = lidar
        if self.kin is None:
            return observation(seen_pos, target, lidar, lidar, env._field, env._geom)
        assert seen_heading is not None
        vel = s["velocity"][idx]
        return ego_observation(seen_pos, seen_heading, target, vel, lidar, lidar, env._field, env._geom, self.kin)
