"""The expert policy: steer every robot along its current exact shortest path (the paper's §3.2 expert).

The expert is no learner. It reads the same TensorDict a learned policy reads (``position``, ``target``,
``obstacles``) and writes ``action`` in the env's action format, re-planning from the current position
at every step (so moving obstacles are handled).

Expert quality is a config axis (``expert.kind``, :func:`make_expert`): ``exact`` (this planner),
``noisy`` (its heading perturbed in the labels too: an imperfect teacher), ``headings`` (its action snapped
to ``expert.headings`` directions, full steps) and ``bug`` (a reactive bug-style expert,
:mod:`rsac_rl.planning.reactive`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from rsac_rl.envs.geometry import entry_time, inflate, points_in_boxes
from rsac_rl.planning.visgraph import plan_batch

if TYPE_CHECKING:
    from rsac_rl.envs.field_env import FieldEnv

#: Every ``expert.kind`` (:func:`make_expert`).
EXPERT_KINDS = ("exact", "noisy", "headings", "bug")
#: The kinds with a steering-robot version (:class:`~rsac_rl.planning.steering_expert.SteeringExpert`).
STEERING_KINDS = ("exact", "noisy")


def unit_headings(n: int) -> torch.Tensor:
    """``[n, 2]`` float32 unit vectors at ``2*pi*k/n`` (round-off below 1e-12 set to exactly 0)."""
    ang = torch.arange(n, dtype=torch.float64) * (2 * math.pi / n)
    u = torch.stack([ang.cos(), ang.sin()], -1)
    return torch.where(u.abs() < 1e-12, torch.zeros_like(u), u).float()


def rotate(v: torch.Tensor, theta: torch.Tensor) -> torch.Tensor:
    """Rotate ``v`` ``[B, 2]`` counter-clockwise by ``theta`` ``[B]`` radians."""
    c, s = theta.cos().unsqueeze(-1), theta.sin().unsqueeze(-1)
    return torch.cat([c * v[:, :1] - s * v[:, 1:], s * v[:, :1] + c * v[:, 1:]], -1)


def dart(clean: torch.Tensor, noise: float, rng: torch.Generator, num_headings: int | None) -> torch.Tensor:
    """DART's executed action from the clean one (no draw at all when ``noise`` is 0).

    Continuous (``clean`` ``[B, 2]``, ``num_headings`` None): rotated by N(0, ``noise``) radians; discrete
    (``clean`` ``[B]`` heading indices): a uniformly random heading with probability ``noise``.
    """
    if noise <= 0:
        return clean
    B = clean.shape[0]
    if num_headings is None:
        return rotate(clean, torch.randn(B, generator=rng) * noise)
    flip = torch.rand(B, generator=rng) < noise
    rand = torch.randint(0, num_headings, (B,), generator=rng)
    return torch.where(flip, rand, clean)


def env_geometry(env: FieldEnv) -> dict[str, Any]:
    """The keyword arguments every expert's constructor takes from the env it acts in: field size, step
    length, goal and robot radii, action mode, headings and (dynamic fields only) the obstacle speed."""
    return dict(
        width=env.width,
        height=env.height,
        step_length=env.step_length,
        goal_radius=env.goal_radius,
        robot_radius=env.robot_radius,
        action=env.action_mode,
        num_headings=env.num_headings,
        obstacle_speed=env.obstacle_speed if env.dynamic else 0.0,
    )


def step_blocked(pos: torch.Tensor, step: torch.Tensor, boxes: torch.Tensor, size: torch.Tensor) -> torch.Tensor:
    """``[B]`` bool: the step ``[B, 2]`` from ``pos`` ``[B, 2]`` enters a box ``[B, K, 4]`` or ends outside
    the field ``[0, size]``."""
    hit = entry_time(pos.unsqueeze(1), step.unsqueeze(1), boxes).isfinite().any(-1)
    end = pos + step
    return hit | ((end < 0) | (end > size)).any(-1)


def check_expert_args(
    action: str, clearance: float, noise: float, label_noise: float, snap_headings: int | None
) -> None:
    """The argument checks every exact-planner expert shares (:class:`ExpertPolicy` and the polygon fields'
    :class:`~rsac_rl.planning.polygon_expert.PolygonExpert`).

    Raises:
        ValueError: an unknown action mode, a negative clearance or noise, or ``snap_headings`` with discrete
            actions or fewer than 2 headings.
    """
    if action not in ("continuous", "discrete"):
        raise ValueError(f"action must be 'continuous' or 'discrete', got {action!r}")
    if clearance < 0 or noise < 0 or label_noise < 0:
        raise ValueError(f"clearance, noise and label_noise must be >= 0, got {clearance}, {noise}, {label_noise}")
    if snap_headings is not None and (action != "continuous" or snap_headings < 2):
        raise ValueError(f"snap_headings needs a continuous expert and >= 2 headings, got {snap_headings}")


class ExpertPolicy(TensorDictModuleBase):
    """Exact-planner expert for :class:`~rsac_rl.envs.FieldEnv`.

    Args:
        width, height, step_length, goal_radius, robot_radius: the env's geometry (``FieldEnv.describe()``).
        action: ``"continuous"`` (action = offset to the next waypoint / step_length, norm <= 1) or
            ``"discrete"`` (the collision-free heading closest to the continuous expert's direction).
        num_headings: discrete headings at ``2*pi*k/K``.
        clearance: plan with obstacles grown by this much more than ``robot_radius`` (optimal paths touch
            corners; a cloned policy should not learn to clip them). Falls back to zero clearance when the
            robot is already closer than ``clearance`` to an obstacle.
        noise: DART noise (Laskey et al. 2017). Continuous: the executed heading is rotated by
            N(0, noise) radians; discrete: with probability ``noise`` a random heading is executed. The
            clean action is always written to ``expert_action``, so demonstrations show recoveries.
        seed: seed of the noise generator.
        obstacle_speed: in a dynamic field obstacles move this far per step; the expert keeps that much
            more distance (falling back to less when it is already closer).
        label_noise: ``expert.kind=noisy``: the planned heading is rotated by N(0, label_noise) radians in
            the label *and* the executed action (an imperfect teacher; DART noise comes on top). A rotated
            step that would enter an obstacle or leave the field keeps the planned heading.
        snap_headings: ``expert.kind=headings`` (continuous only): the action is a full step along the
            collision-free one of ``snap_headings`` headings (``2*pi*k/n``) closest to the planned direction.
        fallback_clearances: clearances tried between ``clearance`` and zero when the robot is already too
            close for ``clearance`` (a steering robot that lands a float32 hair inside a grown corner keeps
            most of its margin instead of heading for the zero-clearance corner).

    TensorDict contract: reads ``position`` ``[B, 2]``, ``target`` ``[B, 2]``, ``obstacles`` ``[B, K, 4]``;
    writes ``action`` (``[B, 2]`` float or ``[B]`` int64), ``expert_action`` (same, noise-free) and
    ``expert_cost_to_go`` ``[B]`` (planned length to the goal disk; inf where no path exists).
    """

    def __init__(
        self,
        width: float,
        height: float,
        step_length: float = 5.0,
        goal_radius: float = 5.0,
        robot_radius: float = 0.0,
        action: str = "continuous",
        num_headings: int = 8,
        clearance: float = 0.0,
        noise: float = 0.0,
        seed: int = 0,
        obstacle_speed: float = 0.0,
        label_noise: float = 0.0,
        snap_headings: int | None = None,
        fallback_clearances: tuple[float, ...] = (),
    ) -> None:
        super().__init__()
        check_expert_args(action, clearance, noise, label_noise, snap_headings)
        self.width, self.height = float(width), float(height)
        self.step_length = float(step_length)
        self.goal_radius = float(goal_radius)
        self.robot_radius = float(robot_radius)
        self.action_mode = action
        self.clearance = float(clearance)
        self.noise = float(noise)
        self.obstacle_speed = float(obstacle_speed)
        self.label_noise = float(label_noise)
        self.headings = unit_headings(num_headings)
        self.snap = None if snap_headings is None else unit_headings(int(snap_headings))
        self.fallback_clearances = tuple(float(c) for c in fallback_clearances)
        self.size = torch.tensor([self.width, self.height])
        self.rng = torch.Generator().manual_seed(int(seed))
        self.in_keys = ["position", "target", "obstacles"]
        self.out_keys = ["action", "expert_action", "expert_cost_to_go"]

    @classmethod
    def for_env(cls, env: FieldEnv, **kwargs: Any) -> TensorDictModuleBase:
        """An expert matching ``env``'s geometry and action mode (``kwargs``: clearance, noise, seed,
        label_noise, snap_headings): this class on rectangle worlds, a
        :class:`~rsac_rl.planning.polygon_expert.PolygonExpert` on a polygon field."""
        from rsac_rl.safety.polygon_moves import poly_parts

        label = kwargs.pop("label", "waypoint")
        if getattr(env, "generated_fields", False):  # a generated real field per slot: each row's own expert
            from rsac_rl.planning.slot_expert import SlotExpert

            return SlotExpert.for_env(env, label=label, **kwargs)  # type: ignore[arg-type]
        if poly_parts(env) is not None:
            from rsac_rl.planning.polygon_expert import PolygonExpert

            return PolygonExpert.for_env(env, label=label, **kwargs)
        if label != "waypoint":
            raise ValueError(f"expert.label={label!r} needs a polygon field (the rectangle expert steps to waypoints)")
        return cls(**env_geometry(env), **kwargs)

    def plan(self, pos: torch.Tensor, tgt: torch.Tensor, obstacles: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Next waypoint ``[B, 2]`` and cost-to-go ``[B]``.

        Plans with ``clearance + obstacle_speed`` first; robots for which that finds no path (they are
        already closer to an obstacle) re-plan with less margin (``fallback_clearances``, then
        ``obstacle_speed``), down to zero.
        """
        kw = dict(width=self.width, height=self.height, radius=self.robot_radius, goal_radius=self.goal_radius)
        ladder = {self.clearance, 0.0, *self.fallback_clearances}
        margins = sorted({c + self.obstacle_speed for c in ladder} | {0.0}, reverse=True)
        B = pos.shape[0]
        wp, cost = tgt.clone(), torch.full((B,), float("inf"))
        todo = torch.arange(B)
        for m in margins:
            plan = plan_batch(pos[todo], tgt[todo], obstacles[todo], clearance=m, **kw)
            ok = plan.ok
            wp[todo[ok]] = plan.next_waypoint[ok].float()
            cost[todo[ok]] = plan.length[ok].float()
            todo = todo[~ok]
            if todo.numel() == 0:
                break
        # no path at all: wp stays the target (head straight for it; the env reports what happens)
        return wp, cost

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        """Read ``position``, ``target`` ``[..., 2]`` and ``obstacles`` ``[..., K, 4]``; write ``action`` (with
        DART noise) and ``expert_action`` (the clean label), ``[..., 2]`` float (continuous) or ``[...]`` int64
        (discrete), and ``expert_cost_to_go`` ``[...]``."""
        pos, tgt, obs = td.get("position"), td.get("target"), td.get("obstacles")
        lead = pos.shape[:-1]
        pos, tgt = pos.reshape(-1, 2), tgt.reshape(-1, 2)
        obs = obs.reshape(pos.shape[0], -1, 4)
        wp, cost = self.plan(pos, tgt, obs)
        self.last_waypoint = wp  # [B, 2]: the next path vertex (read by the steering expert)
        offset = wp - pos
        if self.label_noise > 0:
            offset = self._perturb(pos, offset, obs)
        # the last leg: stop once inside the goal disk (its near edge is goal_radius before the target)
        clean = offset / self.step_length
        clean = clean / clean.norm(dim=-1, keepdim=True).clamp(min=1.0)
        if self.snap is not None:
            clean = self.snap[self._best_heading(pos, offset, obs, self.snap)]  # a full step along a heading
        if self.obstacle_speed > 0:
            clean = self._hold_if_unsafe(pos, clean * self.step_length, obs) / self.step_length
        if self.action_mode == "continuous":
            act = dart(clean, self.noise, self.rng, None)
            td.set("action", act.reshape(*lead, 2))
            td.set("expert_action", clean.reshape(*lead, 2))
        else:
            k = self._best_heading(pos, offset, obs, self.headings)
            act = dart(k, self.noise, self.rng, self.headings.shape[0])
            td.set("action", act.reshape(lead))
            td.set("expert_action", k.reshape(lead))
        td.set("expert_cost_to_go", cost.reshape(lead))
        return td

    def _perturb(self, pos: torch.Tensor, offset: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """``expert.kind=noisy``: ``offset`` ``[B, 2]`` rotated by N(0, label_noise), except where the rotated
        step would enter an obstacle or leave the field (those keep the planned offset)."""
        turned = rotate(offset, torch.randn(pos.shape[0], generator=self.rng) * self.label_noise)
        step = turned / (turned.norm(dim=-1, keepdim=True) / self.step_length).clamp(min=1.0)
        bad = step_blocked(pos, step, inflate(obs, self.robot_radius), self.size)
        return torch.where(bad.unsqueeze(-1), offset, turned)

    def _hold_if_unsafe(self, pos: torch.Tensor, step: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """Moving obstacles: make the step safe against where obstacles could be by its end.

        A step that enters an obstacle grown by the obstacle speed is replaced: by standing still when the
        robot is outside every grown obstacle (safe: the env never moves an obstacle over a robot), else by
        a full step straight away from the obstacles it is too close to (they follow at most ``speed`` <
        ``step_length``), or by standing still if that escape step would hit something itself.
        """
        grown = inflate(obs, self.robot_radius + self.obstacle_speed)
        unsafe = entry_time(pos.unsqueeze(1), step.unsqueeze(1), grown).isfinite().any(-1)
        close = points_in_boxes(pos, grown)  # [B, K]
        near = close.any(-1)
        lo, hi = obs[..., :2] - self.robot_radius, obs[..., :2] + obs[..., 2:] + self.robot_radius
        nearest = torch.minimum(torch.maximum(pos.unsqueeze(1), lo), hi)  # closest point of each box
        away = ((pos.unsqueeze(1) - nearest) * close.unsqueeze(-1)).sum(1)
        away = away / away.norm(dim=-1, keepdim=True).clamp(min=1e-6) * self.step_length
        blocked = entry_time(pos.unsqueeze(1), away.unsqueeze(1), inflate(obs, self.robot_radius)).isfinite().any(-1)
        end = pos + away
        blocked |= ((end < 0) | (end > torch.tensor([self.width, self.height]))).any(-1)
        escape = torch.where(blocked.unsqueeze(-1), torch.zeros_like(step), away)
        step = torch.where((unsafe & near).unsqueeze(-1), escape, step)
        return torch.where((unsafe & ~near).unsqueeze(-1), torch.zeros_like(step), step)

    def _best_heading(
        self, pos: torch.Tensor, offset: torch.Tensor, obs: torch.Tensor, headings: torch.Tensor
    ) -> torch.Tensor:
        """The collision-free one of ``headings`` ``[H, 2]`` best aligned with ``offset`` ``[B, 2]``; ``[B]`` int64."""
        steps = headings * self.step_length  # [H, 2]
        boxes = inflate(obs, self.robot_radius).unsqueeze(1)  # [B, 1, K, 4]
        p = pos[:, None, None, :]
        hit = entry_time(p, steps[None, :, None, :], boxes).isfinite().any(-1)  # [B, H]
        end = pos.unsqueeze(1) + steps
        outside = ((end < 0) | (end > torch.tensor([self.width, self.height]))).any(-1)
        score = (headings.unsqueeze(0) * offset.unsqueeze(1)).sum(-1) / offset.norm(dim=-1, keepdim=True).clamp(
            min=1e-9
        )
        score = torch.where(hit | outside, torch.full_like(score, -10.0), score)
        return score.argmax(-1)


def make_expert(
    kind: str,
    env: FieldEnv,
    clearance: float = 0.0,
    noise: float = 0.0,
    seed: int = 0,
    kind_noise: float = 0.0,
    headings: int = 8,
    label: str = "waypoint",
    fallback_clearances: Sequence[float] = (),
) -> TensorDictModuleBase:
    """The expert of ``expert.kind`` for ``env`` (the one factory of the evaluator and the demonstrations).

    Args:
        kind: ``exact`` (the planner), ``noisy`` (planner heading + N(0, ``kind_noise``) in labels and
            actions), ``headings`` (planner snapped to ``headings`` directions, continuous envs) or ``bug``
            (:class:`~rsac_rl.planning.reactive.BugExpert`).
        env: the env it acts in (geometry, action mode, moving obstacles).
        clearance: the planner's extra distance from obstacles (``bug``: the distance it follows edges at).
        noise: DART noise on the executed action (labels stay the kind's own clean action).
        seed: seed of the expert's noise generator.
        label: ``waypoint`` or ``along_path`` (polygon fields: full steps along the path, see
            :class:`~rsac_rl.planning.polygon_expert.PolygonExpert`).
        fallback_clearances: clearances tried between ``clearance`` and zero where a path has no room for it.

    A steering env (``env.robot.kinematics`` unicycle or ackermann) gets the
    :class:`~rsac_rl.planning.steering_expert.SteeringExpert` tracking the kind's holonomic path (``exact``
    and ``noisy`` only; DART ``noise`` then perturbs its turn command).

    Raises:
        ValueError: an unknown ``kind``, a kind with no steering version on a steering env, or ``headings``
            on a discrete env (whose expert already acts on
            ``env.num_headings`` headings).
    """
    if getattr(getattr(env, "robot", None), "kin", None) is not None:  # a steering robot: pure pursuit
        from rsac_rl.planning.steering_expert import SteeringExpert

        if kind not in STEERING_KINDS:
            raise ValueError(
                f"expert.kind={kind!r} has no steering version (env.robot.kinematics={env.robot.kind}): "
                f"one of {', '.join(STEERING_KINDS)}"
            )
        if label != "waypoint" or fallback_clearances:
            raise ValueError(
                f"expert.label={label!r}, expert.fallback_clearances={list(fallback_clearances)}: a steering robot's "
                "expert tracks waypoints with its own margin ladder (label=waypoint, fallback_clearances=[])"
            )
        extra = {"label_noise": kind_noise} if kind == "noisy" else {}
        return SteeringExpert.for_env(env, clearance=clearance, noise=noise, seed=seed, **extra)
    lab: dict[str, Any] = {} if label == "waypoint" else {"label": label}
    if fallback_clearances:
        lab["fallback_clearances"] = tuple(float(c) for c in fallback_clearances)
    if kind == "exact":
        return ExpertPolicy.for_env(env, clearance=clearance, noise=noise, seed=seed, **lab)
    if kind == "noisy":
        return ExpertPolicy.for_env(env, clearance=clearance, noise=noise, seed=seed, label_noise=kind_noise, **lab)
    if kind == "headings":
        if env.action_mode != "continuous":
            raise ValueError(
                "expert.kind=headings snaps a continuous expert; a discrete env's exact expert already acts on "
                f"env.num_headings={env.num_headings} headings"
            )
        return ExpertPolicy.for_env(env, clearance=clearance, noise=noise, seed=seed, snap_headings=headings, **lab)
    if kind == "bug":
        from rsac_rl.planning.reactive import BugExpert
        from rsac_rl.safety.polygon_moves import poly_parts

        if poly_parts(env) is not None or getattr(env, "generated_fields", False):
            raise ValueError("expert.kind=bug follows rectangle edges; a polygon field needs exact, noisy or headings")
        if label != "waypoint" or fallback_clearances:
            raise ValueError(
                f"expert.label={label!r}, expert.fallback_clearances={list(fallback_clearances)}: the bug expert "
                "follows edges at expert.clearance (label=waypoint, fallback_clearances=[])"
            )

        return BugExpert.for_env(env, clearance=clearance, noise=noise, seed=seed)
    raise ValueError(f"expert.kind={kind!r} is invalid: one of {', '.join(EXPERT_KINDS)}")


class EnvBoundExpert:
    """The expert of ``kind`` (:func:`make_expert`) re-made for whatever env it is bound to (``bind_env``),
    for evaluators that build one env per target. Keyword arguments are :func:`make_expert`'s (clearance,
    noise, seed, kind_noise, headings)."""

    def __init__(self, kind: str = "exact", **kwargs: Any) -> None:
        if kind not in EXPERT_KINDS:
            raise ValueError(f"expert.kind={kind!r} is invalid: one of {', '.join(EXPERT_KINDS)}")
        self.kind = kind
        self.kwargs = kwargs
        self.expert: TensorDictModuleBase | None = None

    def bind_env(self, env: FieldEnv) -> None:
        """Make the expert for ``env``'s geometry and action mode."""
        self.expert = make_expert(self.kind, env, **self.kwargs)

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        if self.expert is None:
            raise RuntimeError("EnvBoundExpert: call bind_env(env) first")
        return self.expert(td)
