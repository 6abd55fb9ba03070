"""The agricultural field as a batched TorchRL environment (the paper's Section 4, made precise).

``FieldEnv(num_envs=N)`` steps ``N`` robots at once, each in its own copy of the field with its own
obstacles, target and episode state, all held as ``[N, ...]`` tensors. Nothing here knows about learners.

The pure tensor step (motion, swept collisions, goal test, lidar, obstacle motion) and its rules are in
:mod:`rsac_rl.envs.physics`, the reward in :mod:`rsac_rl.envs.reward` and the sampling of random starts and
targets in :mod:`rsac_rl.envs.sampling`; this module holds the env around them: specs, resets by mask,
episode state and the step's wiring.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from rsac_rl.configs import EnvConfig, check_section
from rsac_rl.envs.geometry import inflate, points_in_boxes, ray_cast
from rsac_rl.envs.layouts import Layout, RandomLayoutSpec, as_point, load_layout, random_layout
from rsac_rl.envs.physics import _clean_unit, _Geometry, displacement, observation, physics_step
from rsac_rl.envs.reward import RewardConfig, step_reward
from rsac_rl.envs.sampling import sample_free_points

ACTION_MODES = ("continuous", "discrete")


class FieldEnv(EnvBase):
    """``N`` robots in rectangular fields with rectangular obstacles, static or moving.

    Args:
        num_envs: number of robots ``N`` (each with its own field copy).
        layout: ``"paper"``, ``"random"`` (a seeded field per episode, drawn from ``layout_seeds``), a
            :class:`~rsac_rl.envs.layouts.Layout` or the path of a YAML layout file.
        start, target: ``[x, y]`` or ``"random"`` (sampled collision-free at every reset).
        dynamic: obstacles move every step.
        obstacle_speed: distance an obstacle moves per step in dynamic mode.
        max_steps: episodes are truncated after this many steps.
        step_length: the longest step a robot makes.
        goal_radius: the target is reached within this distance.
        robot_radius: obstacles are inflated by this (a round robot); walls are not.
        action: ``"continuous"`` (``[-1, 1]^2``) or ``"discrete"`` (``num_headings`` headings).
        num_headings: discrete headings at angles ``2*pi*k/K`` counter-clockwise from +x.
        lidar_rays, lidar_range: range readings (rays at ``2*pi*k/R``) against obstacles and walls.
        reward: :class:`RewardConfig` or a mapping of its fields.
        random_layout: :class:`RandomLayoutSpec` fields for ``layout="random"``.
        layout_seeds: ``[low, high)`` range of field seeds drawn by ``layout="random"``.
        min_target_distance: a random target is at least this far from the start.
        edge_target_prob: share of random targets placed on the field's boundary (edges and corners, such as
            (600, 600)), which uniform sampling almost never produces.
        seed: seed of the env's own generator (the global torch RNG is never touched).
        compile: run the step's tensor math through ``torch.compile`` (faster for thousands of robots).

    TensorDict contract (``N = num_envs``, ``K`` obstacles, ``R = lidar_rays``):
        inputs: ``action`` ``[N, 2]`` float (continuous) or ``[N]`` int64 (discrete).
        outputs (at reset, and under ``"next"`` after a step):
        ``observation`` ``[N, 5 + 2R]`` float32: position scaled to ``[-1, 1]``, vector to the target and
        its length (divided by the field's longer side), lidar ranges divided by ``lidar_range``, and
        their change since the previous step divided by ``2 * step_length`` (what moving obstacles need;
        zero in static fields); ``position`` ``[N, 2]``, ``target`` ``[N, 2]``, ``obstacles``
        ``[N, K, 4]`` (x, y, w, h) in field units; ``path_length`` ``[N, 1]``, ``steps`` ``[N, 1]``
        int64; ``success``, ``collision``, ``out_of_field`` ``[N, 1]`` bool (for the episode so far);
        ``layout_seed`` ``[N, 1]`` int64 (-1 for a fixed layout); ``reward`` ``[N, 1]``; ``done``,
        ``terminated``, ``truncated`` ``[N, 1]`` bool.
    """

    def __init__(
        self,
        num_envs: int = 1,
        layout: str | Layout | None = "paper",
        start: Sequence[float] | str | None = (0.0, 0.0),
        target: Sequence[float] | str | None = (500.0, 500.0),
        dynamic: bool = False,
        obstacle_speed: float = 2.0,
        max_steps: int = 1000,
        step_length: float = 5.0,
        goal_radius: float = 5.0,
        robot_radius: float = 0.0,
        action: str = "continuous",
        num_headings: int = 8,
        lidar_rays: int = 16,
        lidar_range: float = 100.0,
        reward: RewardConfig | Mapping[str, float] | None = None,
        random_layout: RandomLayoutSpec | Mapping[str, Any] | None = None,
        layout_seeds: Sequence[int] = (0, 10_000),
        min_target_distance: float = 50.0,
        edge_target_prob: float = 0.0,
        seed: int | None = 0,
        compile: bool = False,
        device: str | torch.device = "cpu",
    ) -> None:
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        scalars = dict(action=action, max_steps=max_steps, num_headings=num_headings, lidar_rays=lidar_rays)
        scalars |= dict(step_length=step_length, goal_radius=goal_radius, lidar_range=lidar_range)
        scalars |= dict(robot_radius=robot_radius, obstacle_speed=obstacle_speed, edge_target_prob=edge_target_prob)
        check_section(EnvConfig, {**scalars, "min_target_distance": min_target_distance}, "env")  # the ranges
        self.step_length, self.goal_radius, self.lidar_range = (
            float(step_length),
            float(goal_radius),
            float(lidar_range),
        )
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.num_envs = num_envs
        self.dynamic = bool(dynamic)
        self.obstacle_speed = float(obstacle_speed)
        self.max_steps = max_steps
        self.robot_radius = float(robot_radius)
        self.action_mode = action
        self.num_headings = num_headings
        self.lidar_rays = lidar_rays
        self.min_target_distance = float(min_target_distance)
        self.edge_target_prob = float(edge_target_prob)
        self.reward_cfg = RewardConfig.from_any(reward)
        self._start = as_point(start, "env.start")
        self._target = as_point(target, "env.target")

        self._init_layout(layout, random_layout, layout_seeds)
        self._check_fixed_point(self._start, "env.start")
        self._check_fixed_point(self._target, "env.target")
        if self._start is not None and self._target is not None:
            if math.dist(self._start, self._target) <= self.goal_radius:
                raise ValueError("env.target lies within goal_radius of env.start: nothing to do")
        self._init_state(seed, compile)
        self._make_specs()

    def _init_layout(
        self,
        layout: str | Layout | None,
        random_layout: RandomLayoutSpec | Mapping[str, Any] | None,
        layout_seeds: Sequence[int],
    ) -> None:
        """The fixed layout, or the spec and seed range of ``layout="random"`` fields; the field size."""
        self.random_layouts = isinstance(layout, str) and layout == "random"
        if self.random_layouts:
            self.layout_spec = self._random_spec(random_layout)
            lo, hi = (int(v) for v in layout_seeds)
            if not 0 <= lo < hi:
                raise ValueError(f"env.layout_seeds must be [low, high) with 0 <= low < high, got {layout_seeds}")
            self.layout_seeds = (lo, hi)
            self.width, self.height = self.layout_spec.width, self.layout_spec.height
            self.layout: Layout | None = None
        else:
            self.layout = load_layout(layout)
            self.width, self.height = self.layout.width, self.layout.height
            self.layout_seeds = (-1, -1)

    def _random_spec(self, random_layout: RandomLayoutSpec | Mapping[str, Any] | None) -> RandomLayoutSpec:
        """The spec of ``layout="random"`` fields, keeping a fixed start and target free."""
        spec_kw = dict(random_layout or {}) if not isinstance(random_layout, RandomLayoutSpec) else {}
        keep = tuple(p for p in (self._start, self._target) if p is not None)
        base = random_layout if isinstance(random_layout, RandomLayoutSpec) else RandomLayoutSpec(**spec_kw)
        return RandomLayoutSpec(**{**asdict(base), "keep_free": keep})

    def _init_state(self, seed: int | None, compile: bool) -> None:
        """The generator, constant tensors, per-robot episode state ``[N, ...]`` and the (compiled) step."""
        K = self.layout_spec.num_obstacles if self.layout is None else self.layout.num_obstacles
        N, R = self.num_envs, self.lidar_rays
        self.num_obstacles = K
        self.obs_dim = 5 + 2 * R
        dev = self.device
        self.rng = torch.Generator(device=dev)
        self.rng.manual_seed(0 if seed is None else int(seed))
        ang = torch.arange(R, dtype=torch.float64) * (2 * math.pi / max(R, 1))
        self._ray_dirs = _clean_unit(ang).to(dev)
        hang = torch.arange(self.num_headings, dtype=torch.float64) * (2 * math.pi / self.num_headings)
        self._headings = _clean_unit(hang).to(dev)
        self._field = torch.tensor([self.width, self.height], device=dev)

        # per-robot episode state
        self._pos = torch.zeros(N, 2, device=dev)
        self._tgt = torch.zeros(N, 2, device=dev)
        self._obs_xywh = torch.zeros(N, K, 4, device=dev)
        self._layout_seed = torch.full((N,), -1, dtype=torch.long, device=dev)
        self._dist = torch.zeros(N, device=dev)
        self._path = torch.zeros(N, device=dev)
        self._steps = torch.zeros(N, dtype=torch.long, device=dev)
        self._success = torch.zeros(N, dtype=torch.bool, device=dev)
        self._collision = torch.zeros(N, dtype=torch.bool, device=dev)
        self._oof = torch.zeros(N, dtype=torch.bool, device=dev)
        self._lidar = torch.zeros(N, R, device=dev)
        if self.layout is not None:
            self._obs_xywh[:] = self.layout.obstacle_tensor().to(dev)
        self._geom = _Geometry(
            float(self.width),
            float(self.height),
            self.step_length,
            self.goal_radius,
            self.robot_radius,
            self.obstacle_speed,
            self.lidar_range,
        )
        # torch.compile fuses the step's ~100 tensor ops into a few loops (about 6x faster at 4,096 robots on
        # a 2-core CPU) at the price of a one-off compilation of ~20-30 s; worth it for large batches only
        self._physics = torch.compile(physics_step, dynamic=False) if compile else physics_step

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        N, K = self.num_envs, self.num_obstacles
        flag = dict(n=2, dtype=torch.bool)
        self.observation_spec = Composite(
            observation=Unbounded(shape=(N, self.obs_dim), dtype=torch.float32),
            position=Unbounded(shape=(N, 2), dtype=torch.float32),
            target=Unbounded(shape=(N, 2), dtype=torch.float32),
            obstacles=Unbounded(shape=(N, K, 4), dtype=torch.float32),
            path_length=Unbounded(shape=(N, 1), dtype=torch.float32),
            steps=Unbounded(shape=(N, 1), dtype=torch.int64),
            layout_seed=Unbounded(shape=(N, 1), dtype=torch.int64),
            success=Categorical(shape=(N, 1), **flag),
            collision=Categorical(shape=(N, 1), **flag),
            out_of_field=Categorical(shape=(N, 1), **flag),
            shape=(N,),
        )
        if self.action_mode == "continuous":
            self.action_spec = Bounded(low=-1.0, high=1.0, shape=(N, 2), dtype=torch.float32)
        else:
            self.action_spec = Categorical(n=self.num_headings, shape=(N,), dtype=torch.int64)
        self.reward_spec = Unbounded(shape=(N, 1), dtype=torch.float32)
        self.done_spec = Composite(
            done=Categorical(shape=(N, 1), **flag),
            terminated=Categorical(shape=(N, 1), **flag),
            truncated=Categorical(shape=(N, 1), **flag),
            shape=(N,),
        )

    # ------------------------------------------------------------------ helpers
    def _check_fixed_point(self, pt: tuple[float, float] | None, name: str) -> None:
        if pt is None:
            return
        x, y = pt
        if not (0 <= x <= self.width and 0 <= y <= self.height):
            raise ValueError(f"{name}={list(pt)} lies outside the {self.width:g} x {self.height:g} field")
        if self.layout is not None and self.layout.num_obstacles:
            boxes = inflate(self.layout.obstacle_tensor(torch.float64), self.robot_radius)
            inside = points_in_boxes(torch.tensor(pt, dtype=torch.float64), boxes)
            if inside.any():
                k = int(inside.nonzero()[0])
                raise ValueError(f"{name}={list(pt)} lies inside obstacle {k} {list(self.layout.obstacles[k])}")

    def _free_points(self, boxes: torch.Tensor, avoid: torch.Tensor | None) -> torch.Tensor:
        """Random free starts (``avoid`` None) or targets ``[M, 2]`` for the fields ``boxes`` ``[M, K, 4]``."""
        return sample_free_points(
            boxes,
            avoid,
            self._field,
            self.rng,
            self.robot_radius,
            max(self.min_target_distance, 2 * self.goal_radius),
            self.edge_target_prob,
        )

    def _lidar_at(self, idx: torch.Tensor) -> torch.Tensor:
        if self.lidar_rays == 0:
            return self._lidar[idx]
        boxes = inflate(self._obs_xywh[idx], self.robot_radius)
        return ray_cast(self._pos[idx], self._ray_dirs, boxes, self.width, self.height, self.lidar_range)

    def _output(self, obs: torch.Tensor) -> dict[str, torch.Tensor]:
        # state tensors are replaced, never written in place after being emitted (see _reset), so the
        # outputs can share them without copies
        return {
            "observation": obs,
            "position": self._pos,
            "target": self._tgt,
            "obstacles": self._obs_xywh,
            "path_length": self._path.unsqueeze(-1),
            "steps": self._steps.unsqueeze(-1),
            "layout_seed": self._layout_seed.unsqueeze(-1),
            "success": self._success.unsqueeze(-1),
            "collision": self._collision.unsqueeze(-1),
            "out_of_field": self._oof.unsqueeze(-1),
        }

    # ------------------------------------------------------------------ EnvBase API
    def _reset(self, tensordict: TensorDictBase | None, **kwargs: Any) -> TensorDictBase:
        N = self.num_envs
        mask = tensordict.get("_reset", None) if tensordict is not None else None
        mask = torch.ones(N, dtype=torch.bool, device=self.device) if mask is None else mask.reshape(N)
        idx = mask.nonzero().squeeze(-1)
        M = idx.numel()
        if M:
            # copy-on-write: earlier outputs share these tensors, so never modify them in place
            for name in ("_pos", "_tgt", "_obs_xywh", "_layout_seed", "_dist", "_path", "_steps"):
                setattr(self, name, getattr(self, name).clone())
            for name in ("_success", "_collision", "_oof"):
                setattr(self, name, getattr(self, name).clone())
            if self.random_layouts:
                lo, hi = self.layout_seeds
                seeds = torch.randint(lo, hi, (M,), generator=self.rng, device=self.device)
                self._layout_seed[idx] = seeds
                rows = [random_layout(int(s), self.layout_spec).obstacle_tensor() for s in seeds.tolist()]
                self._obs_xywh[idx] = torch.stack(rows).to(self.device).reshape(M, self.num_obstacles, 4)
            elif self.dynamic:
                self._obs_xywh[idx] = self.layout.obstacle_tensor().to(self.device)  # type: ignore[union-attr]
            boxes = self._obs_xywh[idx]
            if self._start is None:
                start = self._free_points(boxes, None)
            else:
                start = torch.tensor(self._start, device=self.device).expand(M, 2)
            if self._target is None:
                tgt = self._free_points(boxes, start)
            else:
                tgt = torch.tensor(self._target, device=self.device).expand(M, 2)
            self._pos[idx] = start
            self._tgt[idx] = tgt
            self._dist[idx] = (tgt - start).norm(dim=-1)
            self._path[idx] = 0.0
            self._steps[idx] = 0
            self._success[idx] = False
            self._collision[idx] = False
            self._oof[idx] = False
            self._lidar = self._lidar.clone()
            self._lidar[idx] = self._lidar_at(idx)
        obs = observation(self._pos, self._tgt, self._lidar, self._lidar, self._field, self._geom)
        false = torch.zeros(N, 1, dtype=torch.bool, device=self.device)
        out = self._output(obs)
        out.update(done=false, terminated=false.clone(), truncated=false.clone())
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        headings = None if self.action_mode == "continuous" else self._headings
        disp = displacement(tensordict.get("action"), self.num_envs, self.step_length, headings)
        theta = None
        if self.dynamic and self.num_obstacles:
            theta = torch.rand(self.num_envs, self.num_obstacles, generator=self.rng, device=self.device)
        new_pos, new_xywh, step_len, success, collision, left, dist, lidar = self._physics(
            self._pos, disp, self._obs_xywh, self._tgt, theta, self._ray_dirs, self._field, self._geom
        )
        self._pos = new_pos
        self._obs_xywh = new_xywh
        self._path = self._path + step_len
        self._steps = self._steps + 1
        reward, out_now = step_reward(self.reward_cfg, self._dist, dist, success, collision, left, self.step_length)
        self._dist = dist
        self._success = self._success | success
        self._collision = self._collision | collision
        self._oof = self._oof | out_now
        terminated = success | collision
        truncated = (self._steps >= self.max_steps) & ~terminated
        prev_lidar = self._lidar
        self._lidar = lidar
        out = self._output(observation(self._pos, self._tgt, lidar, prev_lidar, self._field, self._geom))
        out.update(
            reward=reward.unsqueeze(-1),
            done=(terminated | truncated).unsqueeze(-1),
            terminated=terminated.unsqueeze(-1),
            truncated=truncated.unsqueeze(-1),
        )
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _set_seed(self, seed: int | None) -> None:
        self.rng.manual_seed(0 if seed is None else int(seed))

    # ------------------------------------------------------------------ conveniences
    def heading_vectors(self) -> torch.Tensor:
        """Unit vectors ``[num_headings, 2]`` of the discrete actions."""
        return self._headings.clone()

    def describe(self) -> dict[str, Any]:
        """Static description (for planners, evaluators and reports): field size, radii, fixed layout."""
        return {
            "width": self.width,
            "height": self.height,
            "step_length": self.step_length,
            "goal_radius": self.goal_radius,
            "robot_radius": self.robot_radius,
            "dynamic": self.dynamic,
            "layout": None if self.layout is None else self.layout.name,
        }
