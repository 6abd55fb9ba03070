"""The agricultural field as a batched TorchRL environment (the paper's Section 4, made precise).

``FieldEnv(num_envs=N)`` steps ``N`` robots at once, each in its own copy of the field with its own
obstacles, target and episode state, all held as ``[N, ...]`` tensors. Nothing here knows about learners.

Dynamics of one step, for every robot:

1. In dynamic mode every obstacle proposes a move of ``obstacle_speed`` in a fresh random direction,
   clipped so it stays inside the field. A move whose swept area would cover the robot (at its position
   before the step) or the target is cancelled for that obstacle, so every collision is the robot's doing.
2. The robot's displacement is ``action * step_length`` clipped to norm ``step_length`` (continuous) or a
   full step along heading ``2*pi*k/num_headings`` (discrete). The end point is clipped to the field:
   a robot that tries to leave the field is held at the boundary, gets ``reward.out_of_field`` and the
   episode goes on (``out_of_field`` is set for the episode).
3. The travelled segment is tested against every obstacle inflated by ``robot_radius``, in each moving
   obstacle's frame (relative displacement), so no step tunnels through a corner. Touching an edge is
   allowed; entering an interior is a collision: the episode ends and the robot stays where the step
   started (that point is never inside an obstacle, even one that keeps moving).
4. If the segment comes within ``goal_radius`` of the target before any collision, the robot stops at the
   first point of the goal disk, the episode ends with success and ``reward.goal`` is added.
5. ``max_steps`` truncates the episode.

Reward (the paper's §3.3, magnitudes from ``reward``): ``progress * (d_prev - d) / step_length`` plus
``closer`` when the robot got closer to the target than at the previous step, otherwise ``farther``, plus
``step`` every step; ``collision`` replaces it on a collision; ``goal`` and ``out_of_field`` are added.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from rsac_rl.envs.geometry import entry_time, inflate, points_in_boxes, ray_cast, segment_goal_time
from rsac_rl.envs.layouts import Layout, RandomLayoutSpec, as_point, load_layout, random_layout

ACTION_MODES = ("continuous", "discrete")


@dataclass(frozen=True)
class RewardConfig:
    """Reward magnitudes (``env.reward.*``). See the module docstring for how they combine."""

    progress: float = 1.0
    closer: float = 0.0
    farther: float = -0.1
    step: float = 0.0
    collision: float = -10.0
    out_of_field: float = -1.0
    goal: float = 10.0

    @classmethod
    def from_any(cls, value: RewardConfig | Mapping[str, float] | None) -> RewardConfig:
        if value is None:
            return cls()
        if isinstance(value, RewardConfig):
            return value
        known = {f.name for f in fields(cls)}
        unknown = set(value) - known
        if unknown:
            raise ValueError(f"env.reward: unknown key(s) {sorted(unknown)}; allowed: {sorted(known)}")
        out = cls(**{k: float(v) for k, v in value.items()})
        for k, v in asdict(out).items():
            if not math.isfinite(v):
                raise ValueError(f"env.reward.{k} must be finite, got {v}")
        return out


def _positive(name: str, value: float) -> float:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ValueError(f"env.{name} must be a positive number, got {value!r}")
    return float(value)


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
            raise ValueError(f"env.num_envs must be an integer >= 1, got {num_envs!r}")
        if action not in ACTION_MODES:
            raise ValueError(f"env.action must be one of {ACTION_MODES}, got {action!r}")
        if not isinstance(max_steps, int) or max_steps < 1:
            raise ValueError(f"env.max_steps must be an integer >= 1, got {max_steps!r}")
        if not isinstance(num_headings, int) or num_headings < 2:
            raise ValueError(f"env.num_headings must be an integer >= 2, got {num_headings!r}")
        if not isinstance(lidar_rays, int) or lidar_rays < 0:
            raise ValueError(f"env.lidar_rays must be an integer >= 0, got {lidar_rays!r}")
        self.step_length = _positive("step_length", step_length)
        self.goal_radius = _positive("goal_radius", goal_radius)
        self.lidar_range = _positive("lidar_range", lidar_range)
        if not (math.isfinite(robot_radius) and robot_radius >= 0):
            raise ValueError(f"env.robot_radius must be >= 0, got {robot_radius!r}")
        if not (math.isfinite(obstacle_speed) and obstacle_speed >= 0):
            raise ValueError(f"env.obstacle_speed must be >= 0, got {obstacle_speed!r}")
        if not (math.isfinite(min_target_distance) and min_target_distance >= 0):
            raise ValueError(f"env.min_target_distance must be >= 0, got {min_target_distance!r}")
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
        if not 0.0 <= edge_target_prob <= 1.0:
            raise ValueError(f"env.edge_target_prob must be in [0, 1], got {edge_target_prob!r}")
        self.edge_target_prob = float(edge_target_prob)
        self.reward_cfg = RewardConfig.from_any(reward)
        self._start = as_point(start, "env.start")
        self._target = as_point(target, "env.target")

        self.random_layouts = isinstance(layout, str) and layout == "random"
        if self.random_layouts:
            spec_kw = dict(random_layout or {}) if not isinstance(random_layout, RandomLayoutSpec) else {}
            keep = tuple(p for p in (self._start, self._target) if p is not None)
            base = random_layout if isinstance(random_layout, RandomLayoutSpec) else RandomLayoutSpec(**spec_kw)
            self.layout_spec = RandomLayoutSpec(**{**asdict(base), "keep_free": keep})
            lo, hi = (int(v) for v in layout_seeds)
            if not 0 <= lo < hi:
                raise ValueError(f"env.layout_seeds must be [low, high) with 0 <= low < high, got {layout_seeds}")
            self.layout_seeds = (lo, hi)
            self.width, self.height = self.layout_spec.width, self.layout_spec.height
            self.layout: Layout | None = None
            num_obstacles = self.layout_spec.num_obstacles
        else:
            self.layout = load_layout(layout)
            self.width, self.height = self.layout.width, self.layout.height
            self.layout_seeds = (-1, -1)
            num_obstacles = self.layout.num_obstacles
        self._check_fixed_point(self._start, "env.start")
        self._check_fixed_point(self._target, "env.target")
        if self._start is not None and self._target is not None:
            if math.dist(self._start, self._target) <= self.goal_radius:
                raise ValueError("env.target lies within goal_radius of env.start: nothing to do")

        N, K, R = num_envs, num_obstacles, lidar_rays
        self.num_obstacles = K
        self.obs_dim = 5 + 2 * R
        dev = self.device
        self.rng = torch.Generator(device=dev)
        self.rng.manual_seed(0 if seed is None else int(seed))
        ang = torch.arange(R, dtype=torch.float64) * (2 * math.pi / max(R, 1))
        self._ray_dirs = _clean_unit(ang).to(dev)
        hang = torch.arange(num_headings, dtype=torch.float64) * (2 * math.pi / num_headings)
        self._headings = _clean_unit(hang).to(dev)
        self._field = torch.tensor([self.width, self.height], device=dev)
        self._scale = max(self.width, self.height)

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
        self._make_specs()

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

    def _sample_free_points(self, boxes: torch.Tensor, avoid: torch.Tensor | None) -> torch.Tensor:
        """One collision-free point per row of ``boxes`` ``[M, K, 4]`` (at least ``min_target_distance``
        from ``avoid`` ``[M, 2]`` when given), by vectorised rejection sampling."""
        M = boxes.shape[0]
        out = torch.zeros(M, 2, device=self.device)
        todo = torch.ones(M, dtype=torch.bool, device=self.device)
        grown = inflate(boxes, self.robot_radius + 1.0)
        for _ in range(100):
            idx = todo.nonzero().squeeze(-1)
            if idx.numel() == 0:
                return out
            C = 32
            cand = torch.rand(idx.numel(), C, 2, generator=self.rng, device=self.device) * self._field
            if avoid is not None and self.edge_target_prob > 0:  # targets: some on the boundary
                u = torch.rand(idx.numel(), C, 3, generator=self.rng, device=self.device)
                snap = u[..., 0] < self.edge_target_prob
                axis = (u[..., 1] < 0.5).long()  # which coordinate goes to the wall
                wall = torch.where(u[..., 2] < 0.5, 0.0, self._field[axis])
                snapped = cand.scatter(-1, axis.unsqueeze(-1), wall.unsqueeze(-1))
                cand = torch.where(snap.unsqueeze(-1), snapped, cand)
            ok = ~points_in_boxes(cand, grown[idx].unsqueeze(1)).any(-1)  # [m, C]
            if avoid is not None:
                ok &= (cand - avoid[idx].unsqueeze(1)).norm(dim=-1) >= max(
                    self.min_target_distance, 2 * self.goal_radius
                )
            has = ok.any(-1)
            first = ok.float().argmax(-1)
            chosen = cand[torch.arange(idx.numel()), first]
            out[idx[has]] = chosen[has]
            todo[idx[has]] = False
        raise RuntimeError("could not sample a collision-free start/target point in 100 rounds")

    def _observation(self, lidar: torch.Tensor, prev_lidar: torch.Tensor) -> torch.Tensor:
        rel = (self._tgt - self._pos) / self._scale
        parts = [
            self._pos / self._field * 2 - 1,
            rel,
            rel.norm(dim=-1, keepdim=True),
            lidar / self.lidar_range,
            ((lidar - prev_lidar) / (2 * self.step_length)).clamp(-1, 1),
        ]
        return torch.cat(parts, dim=-1)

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
                start = self._sample_free_points(boxes, None)
            else:
                start = torch.tensor(self._start, device=self.device).expand(M, 2)
            if self._target is None:
                tgt = self._sample_free_points(boxes, start)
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
        obs = self._observation(self._lidar, self._lidar)
        false = torch.zeros(N, 1, dtype=torch.bool, device=self.device)
        out = self._output(obs)
        out.update(done=false, terminated=false.clone(), truncated=false.clone())
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _displacement(self, action: torch.Tensor) -> torch.Tensor:
        if self.action_mode == "continuous":
            a = action.to(torch.float32).reshape(self.num_envs, 2)
            if not torch.isfinite(a).all():
                raise ValueError("action contains NaN or inf")
            d = a * self.step_length
            n = d.norm(dim=-1, keepdim=True)
            return d * (self.step_length / n.clamp(min=self.step_length))
        a = action.reshape(self.num_envs)
        if a.is_floating_point():
            if not torch.isfinite(a).all():
                raise ValueError("action contains NaN or inf")
            a = a.long()
        if ((a < 0) | (a >= self.num_headings)).any():
            raise ValueError(f"action must be a heading index in [0, {self.num_headings}), got {a.tolist()}")
        return self._headings[a] * self.step_length

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        rc = self.reward_cfg
        disp = self._displacement(tensordict.get("action"))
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
        closer = dist < self._dist
        reward = rc.progress * (self._dist - dist) / self.step_length + rc.step
        reward = reward + torch.where(closer, rc.closer, rc.farther)
        out_now = left & ~success & ~collision
        reward = reward + torch.where(out_now, rc.out_of_field, 0.0) + torch.where(success, rc.goal, 0.0)
        reward = torch.where(collision, torch.full_like(reward, rc.collision), reward)
        self._dist = dist
        self._success = self._success | success
        self._collision = self._collision | collision
        self._oof = self._oof | out_now
        terminated = success | collision
        truncated = (self._steps >= self.max_steps) & ~terminated
        prev_lidar = self._lidar
        self._lidar = lidar
        out = self._output(self._observation(lidar, prev_lidar))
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


@dataclass(frozen=True)
class _Geometry:
    """The constants of :func:`physics_step` (hashable, so a compiled step specialises on them)."""

    width: float
    height: float
    step_length: float
    goal_radius: float
    robot_radius: float
    obstacle_speed: float
    lidar_range: float


def physics_step(
    p0: torch.Tensor,
    disp: torch.Tensor,
    xywh: torch.Tensor,
    target: torch.Tensor,
    theta: torch.Tensor | None,
    ray_dirs: torch.Tensor,
    field: torch.Tensor,
    g: _Geometry,
) -> tuple[torch.Tensor, ...]:
    """One step of motion, swept collision, goal test and lidar for ``N`` robots (pure tensor math).

    Args:
        p0: ``[N, 2]`` positions; disp: ``[N, 2]`` wanted displacements (norm <= step_length);
        xywh: ``[N, K, 4]`` obstacles; target: ``[N, 2]``; theta: ``[N, K]`` uniform [0, 1) draws for the
        obstacles' move directions (None: static); ray_dirs: ``[R, 2]``; field: ``[2]`` (width, height).

    Returns:
        new_pos ``[N, 2]``, new_xywh ``[N, K, 4]``, step_len ``[N]``, success ``[N]``, collision ``[N]``,
        left (tried to leave the field) ``[N]``, dist (to target) ``[N]``, lidar ``[N, R]``.
    """
    p1 = torch.minimum(torch.clamp(p0 + disp, min=0.0), field)
    left = (p1 != p0 + disp).any(-1)
    d = p1 - p0
    K = xywh.shape[-2]
    boxes = inflate(xywh, g.robot_radius)
    if theta is not None and K:
        ang = theta * (2 * math.pi)
        v = torch.stack([ang.cos(), ang.sin()], -1) * g.obstacle_speed
        xy = xywh[..., :2]
        new_xy = torch.minimum((xy + v).clamp(min=0.0), field - xywh[..., 2:])
        v = new_xy - xy
        # cancel moves whose swept area covers the robot or the target: in the obstacle's frame the
        # point moves by -v, so this is the same swept test the robot's own step gets
        grown = inflate(xywh, g.robot_radius + 1e-3)
        hit_robot = entry_time(p0.unsqueeze(1), -v, grown).isfinite()
        hit_target = entry_time(target.unsqueeze(1), -v, grown).isfinite()
        v = torch.where((hit_robot | hit_target).unsqueeze(-1), torch.zeros_like(v), v)
        t_hit = entry_time(p0.unsqueeze(1), d.unsqueeze(1) - v, boxes).amin(-1)
        xywh = torch.cat([xy + v, xywh[..., 2:]], -1)
        boxes = inflate(xywh, g.robot_radius)
    elif K:
        t_hit = entry_time(p0.unsqueeze(1), d.unsqueeze(1), boxes).amin(-1)
    else:
        t_hit = torch.full(p0.shape[:-1], float("inf"), dtype=p0.dtype, device=p0.device)
    t_goal = segment_goal_time(p0, d, target, g.goal_radius)
    success = t_goal.isfinite() & (t_goal <= t_hit)
    collision = t_hit.isfinite() & ~success
    t = torch.where(success, t_goal, torch.where(collision, torch.zeros_like(t_hit), torch.ones_like(t_hit)))
    new_pos = p0 + d * t.unsqueeze(-1)
    step_len = (new_pos - p0).norm(dim=-1)
    dist = (target - new_pos).norm(dim=-1)
    if ray_dirs.shape[0]:
        lidar = ray_cast(new_pos, ray_dirs, boxes, g.width, g.height, g.lidar_range)
    else:
        lidar = new_pos.new_zeros(new_pos.shape[0], 0)
    return new_pos, xywh, step_len, success, collision, left, dist, lidar


def _clean_unit(angles: torch.Tensor) -> torch.Tensor:
    """``[cos, sin]`` of ``angles`` (float64 in), with round-off below 1e-12 set to exactly 0, as float32."""
    u = torch.stack([angles.cos(), angles.sin()], -1)
    u = torch.where(u.abs() < 1e-12, torch.zeros_like(u), u)
    return u.to(torch.float32)
