"""A safety shield any policy can wear: before a step, the proposed move is tested with the env's swept
collision geometry against every obstacle grown by how far it can move in that step; an unsafe move is
replaced by the safe candidate closest to it (action replacement, Krasowski et al. 2023).

Why it is safe: an obstacle moves at most ``obstacle_speed`` per step (any direction), so in its frame the
robot's segment ``p + t (d - v)`` enters the box ``B`` only if ``p + t d`` enters ``B`` grown by
``obstacle_speed`` on every side — the test here, also grown by ``robot_radius``. ``d`` is the move the env
really makes: the proposal clipped to the field (a robot pushing against a wall slides along it, and that
slide, not the proposal, is what must miss the obstacles). Candidates are a fan of ``headings`` directions
at ``fractions`` of the step length and, for continuous actions, staying put, which is always safe
(the env cancels any obstacle move that would sweep over the robot).

Discrete actions have no "stay": when no heading passes the test (a robot already within
``obstacle_speed`` of an obstacle) the shield falls back to the closest heading that passes the test with
the obstacles grown by half their speed, then by none (as if they stood still: the env cancels their moves
onto the robot, so this often is safe); such a decision is counted in ``unresolved`` (it may collide), and
when even that fails the proposal is kept.

On a polygon field (:mod:`rsac_rl.safety.polygon_moves`) the test is the env's own polygon geometry:
each move against the obstacles' convex pieces and disks where they are now, grown by robot radius +
margin and by ``obstacle_speed * t`` more along the move
(:func:`~rsac_rl.safety.polygon_moves.moves_blocked`: the same guarantee, and a robot an obstacle came
close to can still step away from it); the move is not clipped (the env stops a move that would leave the
field on the same line, before the boundary), and the same fan, fallbacks and staying put apply.

Shape contract: the wrapped policy reads the env's TensorDict ``[N]`` and writes ``action`` (``[N, 2]`` in
``[-1, 1]`` or ``[N]`` heading indices); the shield also reads ``position`` ``[N, 2]`` and ``obstacles``
``[N, K, 4]``, rewrites ``action`` and writes ``shield_intervention`` ``[N, 1]`` bool (the proposal was
replaced) and ``shield_unresolved`` ``[N, 1]`` bool (no candidate passed the test; discrete only).

Steering robots (``env.robot.kin`` set; :mod:`rsac_rl.safety.arc_moves`): the candidates are arcs the
kinematics can drive in one step from the robot's ``velocity``, each followed by a braking plan when the
speed has an acceleration limit; an unsafe proposal becomes the closest safe candidate in action space, the
braking action when none passes (``shield_unresolved``: still safe, by induction). The shield also reads
``heading`` ``[N, 1]`` and ``velocity`` ``[N, 2]``.

Noise (``env.noise``): the shield sees the pose the robot sees: ``estimated_position`` ``[N, 2]`` (and
``estimated_heading`` ``[N, 1]``) when the TensorDict has them, else, with ``pose_std`` or
``heading_std``, the pose decoded from the ``observation`` (its first two entries: the position scaled to
``[-1, 1]``; a steering robot's next two: the heading's cosine and sine). Obstacles grow by the error's
bound (:func:`rsac_rl.envs.noise.pose_bound`, for an arc also ``3 heading_std`` per unit of arc length).
The guarantee of no collision (continuous actions) holds for pose errors within those bounds, with
``latency_steps = 0`` and ``action_std = 0`` (the shield's action is the one executed); the exact
statement for steering robots is in :mod:`rsac_rl.safety.arc_moves`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from rsac_rl.envs.geometry import entry_time, inflate
from rsac_rl.envs.noise import pose_bound
from rsac_rl.envs.physics import displacement
from rsac_rl.safety.arc_moves import ArcFan
from rsac_rl.safety.polygon_moves import moves_blocked, obstacle_offsets, poly_parts

__all__ = ["RandomWarmup", "SafetyShield", "in_episode"]

_MARGIN = 1e-3  # extra growth of every box: float32 round-off never decides a collision
_DECODE = 1e-6  # the pose decoded from a float32 observation is off by this (relative to the field's size)


class SafetyShield(TensorDictModuleBase):
    """Wraps ``policy``; :meth:`bind_env` (called by the evaluator per env, by the Trainer once for
    ``algo.shield``) sets the env's field, step length, robot radius, obstacle speed and action mode and
    resets the counters (``decisions``, ``interventions``, ``unresolved``, over robots still in their first
    episode)."""

    def __init__(
        self,
        policy: Any,
        headings: int = 32,
        fractions: tuple[float, ...] = (1.0, 0.6, 0.3),
        speeds: int = 7,
        turns: int = 9,
        brake_horizon: bool = True,
    ) -> None:
        """``headings`` x ``fractions``: the holonomic fan; ``speeds`` x ``turns``: a steering robot's grid of
        reachable commands; ``brake_horizon``: test the braking plan after each arc (False only to show it
        matters: with an acceleration limit the shield is then unsafe)."""
        super().__init__()
        self.policy = policy
        self.in_keys = [*getattr(policy, "in_keys", ["observation"]), "position", "obstacles"]
        self.out_keys = ["action", "shield_intervention", "shield_unresolved"]
        ang = torch.arange(headings, dtype=torch.float64) * (2 * math.pi / headings)
        fan = torch.stack([ang.cos(), ang.sin()], -1).float()
        self.register_buffer("_fan", torch.cat([fan * f for f in fractions]), persistent=False)  # [C, 2] / step
        self.env: Any = None
        self.arc_grid, self.brake_horizon = (speeds, turns), brake_horizon
        self._arc: ArcFan | None = None

    def bind_env(self, env: Any) -> None:
        """Take the env's geometry and action mode; reset the counters."""
        if getattr(env, "generated_fields", False):
            raise ValueError(
                "the shield needs one field per env: score a generated-fields policy on fixed fields "
                "(env.layout=FILE.geojson or KIND:SEED, e.g. orchard:1000003), or train it with algo.shield=false"
            )
        self.env = env
        speed = env.obstacle_speed if env.dynamic else 0.0
        self._estimate = _sees_noisy_pose(env)
        self._pose_err = pose_bound(getattr(env.robot, "noise", None)) if self._estimate else 0.0
        if self._estimate:
            self._pose_err += _DECODE * max(float(env.width), float(env.height))
        self.grow = env.robot_radius + speed + _MARGIN + self._pose_err
        self.discrete = env.action_mode == "discrete"
        self.headings = env.heading_vectors() if self.discrete else None
        # discrete fallbacks when no heading is safe (best effort: obstacles grown by half, then none of their speed)
        self._fallback = [env.robot_radius + f * speed + _MARGIN for f in (0.5, 0.0)] if self.discrete and speed else []
        self._field = torch.tensor([float(env.width), float(env.height)], device=env.device)
        self._fan = self._fan.to(env.device)
        self._poly = poly_parts(env)  # None: the rectangle geometry
        self._arc = None
        if getattr(getattr(env, "robot", None), "kin", None) is not None:
            spec = env.robot.noise
            heading_err = 3.0 * spec.heading_std + _DECODE if self._estimate and spec is not None else 0.0
            self._arc = ArcFan(env, *self.arc_grid, horizon=self.brake_horizon, margin=_MARGIN,
                               pose_err=self._pose_err, heading_err=heading_err)  # fmt: skip
        self.decisions = self.interventions = self.unresolved = 0
        if hasattr(self.policy, "bind_env"):
            self.policy.bind_env(env)

    def summary(self) -> dict[str, int]:
        """What the shield (and the policy it wraps, e.g. a :class:`StuckRecovery`) did since :meth:`bind_env`
        (for ``eval.json``)."""
        inner = self.policy.summary() if hasattr(self.policy, "summary") else {}
        return inner | {"shield_decisions": self.decisions, "shield_interventions": self.interventions,
                        "shield_unresolved": self.unresolved}  # fmt: skip

    def _clip(self, pos: torch.Tensor, moves: torch.Tensor) -> torch.Tensor:
        """The moves ``[N, M, 2]`` from ``pos`` ``[N, 2]`` as the env makes them: end points clipped to the field."""
        if self._poly is not None:  # the polygon env stops a leaving move on its own line
            return moves
        start = pos.unsqueeze(-2)
        return torch.minimum((start + moves).clamp(min=0.0), self._field) - start

    def _moves(self, action: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        """The displacements ``[N, 2]`` the env would apply (scaled and clipped, or headings; then the field)."""
        d = displacement(action, action.shape[0], self.env.step_length, self.headings)
        return self._clip(pos, d.unsqueeze(-2)).squeeze(-2)

    def _unsafe(self, pos: torch.Tensor, moves: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
        """``[N, M]`` whether each of ``M`` moves ``[N, M, 2]`` from ``pos`` ``[N, 2]`` can hit a grown box."""
        t = entry_time(pos[:, None, None, :], moves[:, :, None, :], boxes[:, None, :, :])  # [N, M, K]
        return torch.isfinite(t).any(-1)

    def _hits(self, pos: torch.Tensor, moves: torch.Tensor, obstacles: torch.Tensor, grow: float) -> torch.Tensor:
        """``[N, M]`` whether each of ``M`` moves ``[N, M, 2]`` from ``pos`` ``[N, 2]`` can hit an obstacle
        ``[N, K, 4]`` grown by ``grow`` (rectangles, or a polygon field's pieces and disks)."""
        if self._poly is None:
            return self._unsafe(pos, moves, inflate(obstacles, grow))
        t, pg = self._poly.tables, self._poly.geometry
        base = self.env.robot_radius + _MARGIN + self._pose_err  # the rest of grow is obstacle motion
        speed = max(grow - base, 0.0)
        return moves_blocked(pos, moves, obstacle_offsets(obstacles, t), t, pg, base, speed)

    def _pose(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The pose the shield plans from: position ``[N, 2]`` and heading ``[N]`` (None: holonomic), true or
        estimated (module docstring)."""
        steer = self._arc is not None
        if "estimated_position" in tensordict.keys():
            pos = tensordict.get("estimated_position")
            heading = tensordict.get("estimated_heading")[:, 0] if steer else None
            return pos, heading
        if self._estimate:
            obs = tensordict.get("observation")
            pos = (obs[:, :2] + 1.0) * 0.5 * self._field
            return pos, torch.atan2(obs[:, 3], obs[:, 2]) if steer else None
        return tensordict.get("position"), tensordict.get("heading")[:, 0] if steer else None

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        tensordict = self.policy(tensordict)
        action, obstacles = tensordict.get("action"), tensordict.get("obstacles")
        pos, heading = self._pose(tensordict)
        if self._arc is not None:
            assert heading is not None
            velocity = tensordict.get("velocity")
            action, unsafe, unresolved = self._arc.decide(action, pos, heading, velocity, obstacles)
            if unsafe.any():
                tensordict.set("action", action)
            tensordict.set("shield_intervention", unsafe.unsqueeze(-1))
            tensordict.set("shield_unresolved", unresolved.unsqueeze(-1))
            self._count(tensordict, unsafe, unresolved)
            return tensordict
        proposed = self._moves(action, pos)
        unsafe = self._hits(pos, proposed[:, None], obstacles, self.grow)[:, 0]
        unresolved = torch.zeros_like(unsafe)
        if unsafe.any():
            action = self._replace(action.clone(), proposed, pos, obstacles, unsafe, unresolved)
            tensordict.set("action", action)
        tensordict.set("shield_intervention", unsafe.unsqueeze(-1))
        tensordict.set("shield_unresolved", unresolved.unsqueeze(-1))
        self._count(tensordict, unsafe, unresolved)
        return tensordict

    def _closest_safe(
        self, pos: torch.Tensor, cand: torch.Tensor, want: torch.Tensor, obstacles: torch.Tensor, grow: float
    ) -> torch.Tensor:
        """Index ``[n]`` of the candidate move ``cand`` ``[n, C, 2]`` closest to ``want`` ``[n, 2]`` that misses
        ``obstacles`` ``[n, K, 4]`` grown by ``grow``; ``-1`` where none does."""
        bad = self._hits(pos, cand, obstacles, grow)
        dist = (cand - want[:, None]).norm(dim=-1).masked_fill(bad, float("inf"))
        best = dist.argmin(-1)
        return torch.where(bad.all(-1), -1, best)

    def _replace(
        self,
        action: torch.Tensor,
        proposed: torch.Tensor,
        pos: torch.Tensor,
        obstacles: torch.Tensor,
        rows: torch.Tensor,
        unresolved: torch.Tensor,
    ) -> torch.Tensor:
        """The unsafe rows' actions replaced by the safe candidate closest to the proposal (compared as the
        moves the env would make); sets ``unresolved`` ``[N]`` where no heading is safe (discrete)."""
        idx = rows.nonzero().squeeze(-1)
        p, obst, want = pos[idx], obstacles[idx], proposed[idx]
        raw = (self.headings if self.discrete else self._fan) * self.env.step_length  # [C, 2]
        cand = self._clip(p, raw.expand(len(idx), -1, -1))  # [n, C, 2]
        best = self._closest_safe(p, cand, want, obst, self.grow)
        if not self.discrete:  # no safe fan move: stay put (always safe)
            chosen = torch.where((best >= 0)[:, None], raw[best.clamp(min=0)], torch.zeros_like(want))
            action[idx] = (chosen / self.env.step_length).to(action.dtype)
            return action
        unresolved[idx] = best < 0
        for grow in self._fallback:  # best effort, from the most to the least cautious
            todo = (best < 0).nonzero().squeeze(-1)
            if not len(todo):
                break
            best[todo] = self._closest_safe(p[todo], cand[todo], want[todo], obst[todo], grow)
        ok = best >= 0
        action[idx[ok]] = best[ok].to(action.dtype)
        return action

    def _count(self, tensordict: TensorDictBase, unsafe: torch.Tensor, unresolved: torch.Tensor) -> None:
        """Count decisions, interventions and unresolved ones of robots still in their episode
        (:func:`in_episode`): the evaluator keeps stepping robots whose episode ended."""
        active = in_episode(tensordict, self.env.max_steps)
        self.decisions += int(active.sum())
        self.interventions += int((unsafe & active).sum())
        self.unresolved += int((unresolved & active).sum())


def _sees_noisy_pose(env: Any) -> bool:
    """Whether the robot of ``env`` observes its pose with noise (``pose_std`` or ``heading_std``)."""
    spec = getattr(getattr(env, "robot", None), "noise", None)
    return spec is not None and (spec.pose_std > 0 or (env.robot.kin is not None and spec.heading_std > 0))


def in_episode(tensordict: TensorDictBase, max_steps: int | None) -> torch.Tensor:
    """``[N]`` robots still in their episode: no ``success`` or ``collision`` yet and, when ``steps`` and
    ``max_steps`` are known, fewer than ``max_steps`` steps (missing keys count as still running)."""
    live = torch.ones(tensordict.batch_size[0], dtype=torch.bool, device=tensordict.get("position").device)
    for flag in ("success", "collision"):
        if flag in tensordict.keys():
            live &= ~tensordict.get(flag).reshape(-1)
    if "steps" in tensordict.keys() and max_steps is not None:
        live &= tensordict.get("steps").reshape(-1) < max_steps
    return live


class RandomWarmup(TensorDictModuleBase):
    """``policy``, or uniform random actions from ``action_spec`` while ``random_now()`` is true: the
    collector's ``init_random_frames`` as a policy, so that a :class:`SafetyShield` can wear the random
    phase too (the collector's own random frames bypass the policy).

    Shape contract: writes ``action`` ``action_spec.shape`` (``[N, 2]`` or ``[N]``) during the random phase,
    whatever ``policy`` writes after it.
    """

    def __init__(self, policy: Any, action_spec: Any, random_now: Callable[[], bool]) -> None:
        super().__init__()
        self.policy, self.action_spec, self.random_now = policy, action_spec, random_now
        self.in_keys = list(getattr(policy, "in_keys", ["observation"]))
        self.out_keys = list(getattr(policy, "out_keys", ["action"]))

    def bind_env(self, env: Any) -> None:
        """Pass :meth:`SafetyShield.bind_env` on to ``policy`` (if it binds)."""
        if hasattr(self.policy, "bind_env"):
            self.policy.bind_env(env)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self.random_now():
            tensordict.set("action", self.action_spec.rand())
            return tensordict
        return self.policy(tensordict)
