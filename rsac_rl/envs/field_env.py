"""The agricultural field as a batched TorchRL environment (the paper's Section 4, made precise).

``FieldEnv(num_envs=N)`` steps ``N`` robots at once, each in its own copy of the field with its own
obstacles, target and episode state, all held as ``[N, ...]`` tensors. Nothing here knows about learners.

The whole step is one pure function of (state, action), :func:`rsac_rl.envs.step.env_step` (compiled in
one graph with ``compile=True``); its rules are in :mod:`rsac_rl.envs.physics`, the reward in
:mod:`rsac_rl.envs.reward` and the sampling of random starts, targets and fields in
:mod:`rsac_rl.envs.sampling`. This module holds the env around them: specs, input validation, the state
dict and cheap output TensorDicts; resets by mask and TorchRL's ``maybe_reset`` / ``step_and_maybe_reset``
are :class:`~rsac_rl.envs.resets.MaskedResets`'s (a mixin).
"""

from __future__ import annotations

import functools
import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from rsac_rl import torchrl_compat as compat
from rsac_rl.config_checks import check_section
from rsac_rl.configs import EnvConfig
from rsac_rl.envs.aot import batched_step
from rsac_rl.envs.episodes import EpisodePool, draw_episodes
from rsac_rl.envs.geometry import inflate, points_in_boxes, ray_table
from rsac_rl.envs.layouts import Layout, RandomLayoutSpec, as_point, draws_generated_fields, load_layout
from rsac_rl.envs.map_view import MapSpec, MapView, env_map_view
from rsac_rl.envs.physics import _clean_unit, _Geometry, check_action, check_num_envs
from rsac_rl.envs.polygon_env import check_poly_point, check_step_free, polygon_parts
from rsac_rl.envs.resets import MaskedResets
from rsac_rl.envs.reward import RewardConfig
from rsac_rl.envs.robot_state import RobotState
from rsac_rl.envs.sampling import LayoutCache
from rsac_rl.envs.specs import field_specs
from rsac_rl.envs.step import COMPILE_OPTIONS, StepConfig, StepTables, env_step, public_keys
from rsac_rl.threads import configure_torch_threads

log = logging.getLogger(__name__)
ACTION_MODES = ("continuous", "discrete")
#: New episodes are drawn at least this many at a time (:class:`~rsac_rl.envs.episodes.EpisodePool`).
_POOL_MIN = 64


class _FieldEnvMeta(type(EnvBase)):  # type: ignore[misc]
    """TorchRL's env metaclass takes a ``compile=`` keyword for itself (it compiles the whole
    ``step_and_maybe_reset``, graph breaks included); ``FieldEnv``'s ``compile`` compiles its pure step
    instead, so it is taken out before TorchRL sees it (a dict still goes to TorchRL)."""

    def __call__(cls, *args: Any, **kwargs: Any) -> Any:
        if cls is FieldEnv and not args and draws_generated_fields(kwargs.get("layout"), kwargs.get("random_layout")):
            from rsac_rl.envs.field_slots import GeneratedFieldEnv

            cls = GeneratedFieldEnv
        compile = kwargs.pop("compile", False)
        if isinstance(compile, dict):
            kwargs["compile"] = compile
            compile = False
        env = super().__call__(*args, **kwargs)
        env._use_compiled_step(bool(compile))
        return env


class FieldEnv(MaskedResets, EnvBase, metaclass=_FieldEnvMeta):
    """``N`` robots in fields with obstacles, static or moving: rectangles (the paper) or real fields.

    Args:
        num_envs: number of robots ``N`` (each with its own field copy).
        layout: ``"paper"``, ``"random"`` (a seeded field per episode, drawn from ``layout_seeds``), a
            :class:`~rsac_rl.envs.layouts.Layout`, a :class:`~rsac_rl.fields.Field` or the path of a YAML
            layout or GeoJSON field (polygon fields: :mod:`rsac_rl.envs.polygon_physics`).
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
        compile: run the step's tensor math compiled (an AOTInductor package, built once per shape in ~20-30 s
            and kept on disk; ``torch.compile`` if that fails): faster for thousands of robots.
        threads: torch intra-op threads (process-global); None: :mod:`rsac_rl.threads`'s rule, once per process
            (``RSAC_THREADS``, else a setting of the user's, else 1: more fall off a cliff beside a busy core).
        robot: ``env.robot`` (:class:`~rsac_rl.configs.RobotConfig`): ``kinematics`` ``holonomic`` (default),
            ``unicycle`` or ``ackermann`` (:mod:`rsac_rl.envs.kinematics`; continuous actions only).
        noise: ``env.noise`` (:class:`~rsac_rl.configs.NoiseConfig`, :mod:`rsac_rl.envs.noise`); off by default.

    TensorDict contract (``N = num_envs``, ``K`` obstacles, ``R = lidar_rays``):
        inputs: ``action`` ``[N, 2]`` float (continuous) or ``[N]`` int64 (discrete).
        outputs (at reset, and under ``"next"`` after a step):
        ``observation`` ``[N, 5 + 2R]`` float32: position scaled to ``[-1, 1]``, vector to the target and
        its length (divided by the field's longer side), lidar ranges divided by ``lidar_range``, and
        their change since the previous step divided by ``2 * step_length`` (what moving obstacles need;
        zero in static fields); a steering robot's ``[N, 9 + 2R]`` instead
        (:func:`~rsac_rl.envs.robot_step.ego_observation`), with ``heading`` ``[N, 1]`` (radians from +x)
        and ``velocity`` ``[N, 2]`` (speed, turn rate or steering angle) among the outputs; ``position``
        ``[N, 2]``, ``target`` ``[N, 2]``, ``obstacles``
        ``[N, K, 4]`` (x, y, w, h; a polygon field's: bounding boxes) in field units; ``path_length``
        ``[N, 1]``, ``steps`` ``[N, 1]`` int64; ``success``, ``collision``, ``out_of_field`` ``[N, 1]`` bool
        (for the episode so far); ``layout_seed`` ``[N, 1]`` int64 (-1 for a fixed layout); ``reward``
        ``[N, 1]``; ``done``, ``terminated``, ``truncated`` ``[N, 1]`` bool.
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
        threads: int | None = None,
        robot: Mapping[str, Any] | None = None,
        noise: Mapping[str, Any] | None = None,
        map_observation: MapSpec | Mapping[str, Any] | None = None,
    ) -> None:
        configure_torch_threads(threads)
        check_num_envs(num_envs)
        scalars = dict(action=action, max_steps=max_steps, num_headings=num_headings, lidar_rays=lidar_rays)
        scalars |= dict(step_length=step_length, goal_radius=goal_radius, lidar_range=lidar_range)
        scalars |= dict(robot_radius=robot_radius, obstacle_speed=obstacle_speed, edge_target_prob=edge_target_prob)
        check_section(EnvConfig, {**scalars, "min_target_distance": min_target_distance}, "env")  # the ranges
        self.step_length, self.goal_radius, self.lidar_range = map(float, (step_length, goal_radius, lidar_range))
        self.robot = RobotState.build(robot, noise, self.step_length, action, lidar_rays)
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.num_envs = num_envs
        self.dynamic = bool(dynamic)
        self.obstacle_speed = float(obstacle_speed)
        self.max_steps = max_steps
        self.body_radius = float(robot_radius)  # the robot's own; a steering robot is simulated tolerance larger
        self.robot_radius = self.body_radius + self.robot.tolerance
        self.action_mode = action
        self.num_headings = num_headings
        self.lidar_rays = lidar_rays
        self.min_target_distance = float(min_target_distance)
        self.edge_target_prob = float(edge_target_prob)
        self.reward_cfg = RewardConfig.from_any(reward)
        self._start = as_point(start, "env.start")
        self._target = as_point(target, "env.target")

        self._init_layout(layout, random_layout, layout_seeds)
        self.map_spec = MapSpec.from_any(map_observation)
        for pt, name in ((self._start, "env.start"), (self._target, "env.target")):
            self._check_fixed_point(pt, name)
        if self._start is not None and self._target is not None:
            if math.dist(self._start, self._target) <= self.goal_radius:
                raise ValueError("env.target lies within goal_radius of env.start: nothing to do")
        self._init_state(seed, compile)
        check_step_free(self, ((self._start, "env.start"), (self._target, "env.target")))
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
        self.obs_dim = self.robot.obs_dim(R) + self.map_spec.dim
        self.map_view: MapView | None = env_map_view(self)
        dev = self.device
        self.rng = torch.Generator(device=dev)
        self.rng.manual_seed(0 if seed is None else int(seed))
        ang = torch.arange(R, dtype=torch.float64) * (2 * math.pi / max(R, 1))
        self._ray_dirs = _clean_unit(ang).to(dev)
        hang = torch.arange(self.num_headings, dtype=torch.float64) * (2 * math.pi / self.num_headings)
        self._headings = _clean_unit(hang).to(dev)
        self._field = torch.tensor([self.width, self.height], device=dev)
        poly, poly_geom = polygon_parts(self)  # (None, None): the rectangle step (the paper map, rectangle layouts)
        self._tables = StepTables(ray_table(self._ray_dirs, self.width, self.height), self._field, self._headings, poly)
        sizes = (float(self.width), float(self.height), self.step_length, self.goal_radius, self.robot_radius)
        geom = self._geom = _Geometry(*sizes, self.obstacle_speed, self.lidar_range)
        discrete = self.action_mode == "discrete"
        moving = self.dynamic and K > 0
        self._cfg = StepConfig(
            geom, self.reward_cfg, int(self.max_steps), discrete, moving, poly_geom, *self.robot.specs
        )
        self._check_headings = self.num_headings if discrete else None
        self._layout_cache = None if self.layout is not None else LayoutCache(self.layout_spec, self.layout_seeds)
        self._pool = EpisodePool(functools.partial(draw_episodes, self), max(_POOL_MIN, 2 * N))
        # the state (rsac_rl.envs.step): tensors are replaced, never written in place once emitted
        zeros = dict(device=dev)
        flag = dict(dtype=torch.bool, device=dev)
        obstacles = torch.zeros(N, K, 4, **zeros)
        if self.layout is not None:
            obstacles[:] = self.layout.obstacle_tensor().to(dev)
        self._s: dict[str, torch.Tensor] = {
            "position": torch.zeros(N, 2, **zeros),
            "target": torch.zeros(N, 2, **zeros),
            "obstacles": obstacles,
            "layout_seed": torch.full((N, 1), -1, dtype=torch.long, device=dev),
            "path_length": torch.zeros(N, 1, **zeros),
            "steps": torch.zeros(N, 1, dtype=torch.long, device=dev),
            "success": torch.zeros(N, 1, **flag),
            "collision": torch.zeros(N, 1, **flag),
            "out_of_field": torch.zeros(N, 1, **flag),
            "dist": torch.zeros(N, **zeros),
            "lidar": torch.zeros(N, R, **zeros),
        } | self.robot.initial_state(N, R, dev)
        self._public = public_keys(self._cfg)
        # steering / noisy robots: the last observation (less the map view)
        self._obs = torch.zeros(N, self.obs_dim - self.map_spec.dim, device=dev)
        self._td_batch = torch.Size([N])
        self._use_compiled_step(compile)

    def _use_compiled_step(self, compile: bool) -> None:
        """Step with the compiled ``env_step`` (one graph, :meth:`_compiled_step`) or eagerly."""
        # the compiled step fuses ~150 tensor ops into a few loops, at the price of a one-off compilation of
        # ~20-30 s (then loaded from disk); worth it for large batches
        self.compiled = compile
        self._step_fn = env_step
        if compile:
            self._step_fn = self._compiled_step()

    def _compiled_step(self) -> Any:
        """The step compiled ahead of time by AOTInductor (:func:`rsac_rl.envs.aot.batched_step`: the same
        numbers as ``torch.compile``, without dynamo's ~0.3 ms per call), or ``torch.compile``'d if that fails
        (e.g. no C++ compiler for AOTInductor's package)."""
        n, k = self.num_envs, self.num_obstacles
        action = torch.zeros(n, 2) if self.action_mode == "continuous" else torch.zeros(n, dtype=torch.long)
        theta = torch.zeros(n, k, device=self.device) if self._cfg.moving else None
        noise = self.robot.draw_noise(n, self.lidar_rays, self.rng, self.device, example=True)
        try:
            return batched_step(self._s, action.to(self.device), theta, self._tables, self._cfg, noise)
        except Exception as e:  # noqa: BLE001
            log.warning("AOTInductor compilation failed (%s: %s); using torch.compile", type(e).__name__, e)
            return torch.compile(env_step, fullgraph=True, dynamic=False, options=COMPILE_OPTIONS)

    # state views kept for tests and notebooks: [N, 2] positions, [N, R] lidar, [N] layout seeds
    _pos = property(lambda self: self._s["position"])
    _lidar = property(lambda self: self._s["lidar"])

    @property
    def _layout_seed(self) -> torch.Tensor:
        return self._s["layout_seed"].squeeze(-1)

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        n, k, steer = self.num_envs, self.num_obstacles, self.robot.kin is not None
        specs = field_specs(n, k, self.obs_dim, self.action_mode, self.num_headings, steering=steer)
        self.observation_spec, self.action_spec, self.reward_spec, self.done_spec = specs

    # ------------------------------------------------------------------ helpers
    def _check_fixed_point(self, pt: tuple[float, float] | None, name: str) -> None:
        if pt is None or check_poly_point(self, pt, name):  # a polygon field checks its own (FieldError)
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

    def _with_map(self, obs: torch.Tensor) -> torch.Tensor:
        """``obs`` with the map view appended (``env.map_observation``; unchanged without)."""
        return obs if self.map_view is None else self.map_view(obs)

    def _advance(self, action: torch.Tensor, checked: bool = False) -> dict[str, torch.Tensor]:
        """Validate ``action`` (unless the caller has: ``checked``), step every robot and return the public
        state and the step's outputs."""
        if not checked:
            check_action(action, self.num_envs, self._check_headings)
        theta = None
        if self._cfg.moving:
            theta = torch.rand(self.num_envs, self.num_obstacles, generator=self.rng, device=self.device)
        if self.robot.active:
            noise = self.robot.draw_noise(self.num_envs, self.lidar_rays, self.rng, self.device)
            new, out = self._step_fn(self._s, action, theta, self._tables, self._cfg, noise)
            self._obs = out["observation"]
        else:
            new, out = self._step_fn(self._s, action, theta, self._tables, self._cfg)
        self._s = new
        for k in self._public:
            out[k] = new[k]
        out["observation"] = self._with_map(out["observation"])
        return out

    # ------------------------------------------------------------------ EnvBase API
    def _reset(self, tensordict: TensorDictBase | None, **kwargs: Any) -> TensorDictBase:
        mask = tensordict.get("_reset", None) if tensordict is not None else None
        if mask is None:
            idx = torch.arange(self.num_envs, device=self.device)
        else:
            idx = mask.reshape(self.num_envs).nonzero().squeeze(-1)
        if idx.numel():
            self._reset_rows(idx)
        return compat.new_tensordict_unchecked(self._reset_outputs(), self._td_batch, self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = self._advance(tensordict.get("action"))
        return compat.new_tensordict_unchecked(out, self._td_batch, self.device)

    def _set_seed(self, seed: int | None) -> None:
        self.rng.manual_seed(0 if seed is None else int(seed))
        self._pool.clear()

    def rollout_state(self) -> dict[str, Any]:
        """Where every robot is mid-episode (state tensors, generator, drawn episodes): what a resumed run
        needs to continue bit for bit (:mod:`rsac_rl.training.rollout_state`)."""
        return {"env": {k: v.clone() for k, v in self._s.items()}, "env_rng": self.rng.get_state(),
                "pool": self._pool.state(), "observation": self._obs.clone()}  # fmt: skip

    def load_rollout_state(self, saved: Mapping[str, Any]) -> None:
        """Put back what :meth:`rollout_state` returned."""
        self._s = {k: v.clone() for k, v in saved["env"].items()}
        self.rng.set_state(saved["env_rng"])
        self._pool.load_state(saved["pool"])
        if "observation" in saved:
            self._obs = saved["observation"].clone()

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
            "kinematics": self.robot.kind,
            "dynamic": self.dynamic,
            "layout": None if self.layout is None else self.layout.name,
        }
