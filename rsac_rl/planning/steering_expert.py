"""The expert of a steering robot (``env.robot.kinematics`` unicycle or ackermann): a pure-pursuit tracker of
the holonomic expert's path.

:class:`SteeringExpert` wraps the env's holonomic expert (:class:`~rsac_rl.planning.expert.ExpertPolicy` on
rectangle worlds, :class:`~rsac_rl.planning.polygon_expert.PolygonExpert` on polygon fields, or the slot
expert of generated fields), calls it on the same TensorDict, and turns what it wants into the env's
steering action ``[B, 2]`` in ``[-1, 1]`` (the inverse of :func:`~rsac_rl.envs.kinematics.commands`'
affine speed map):

* the *carrot* ``P = position + expert_action * step_length``: the end of the holonomic expert's step, on a
  collision-free segment towards its next waypoint (at most a step away; moving obstacles: the expert's
  hold or escape step);
* the *waypoint* ``W``: the holonomic expert's next path vertex (``last_waypoint``; the carrot where the
  expert exposes none).

**Unicycle.** With heading error ``alpha`` to the carrot above ``turn_in_place`` the robot turns in place
(``v = 0``, ``w = clip(alpha)``); otherwise it drives the pure-pursuit arc through the carrot (curvature
``2 sin(alpha) / L``, i.e. ``w = 2 alpha``, arc length ``L alpha / sin(alpha)``), scaled down along the same
arc to the speed and turn limits: it slows near the goal (the carrot is never beyond it) and in turns. The
arc stays within ``L tan(alpha / 2) / 2`` of the holonomic step's chord, which the planner's extra clearance
(:func:`steering_clearance`) covers.

**Ackermann.** Pure pursuit on the lookahead point (the waypoint, or the point ``lookahead`` along the
segment to it), the curvature clipped to ``1 / min_turn_radius``; when the point is behind the robot or
inside its turning circle and the robot can reverse (``v_min < 0``), it backs up with the opposite steering
lock (its heading turns towards the point), else it drives straight until the point leaves the circle.

**Safety filter.** Every chosen arc is tested as the env tests it (the arc's ``kin.substeps`` chords, the
obstacles grown by ``env.robot_radius`` plus a hair, and by the obstacle speed where they move); an arc that
could enter an obstacle or leave the field is replaced by the safe candidate closest to it (unicycle: the
turn in place, always safe; ackermann: a fan of speeds and steering angles), or by standing still.

The expert is stateless (beyond its wrapped expert's checked path cache): any batch of states works (DAgger's
flattened batches, a takeover's subset). It reads ``heading`` ``[B, 1]`` and ``velocity`` ``[B, 2]`` besides
the holonomic expert's keys.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from rsac_rl.envs.geometry import entry_time, inflate
from rsac_rl.envs.kinematics import Kinematics, arc_points, commands, wrap_angle

if TYPE_CHECKING:
    from rsac_rl.envs.field_env import FieldEnv

__all__ = ["SteeringExpert", "steering_clearance"]

#: Extra growth of the safety filter beyond ``env.robot_radius`` (float32 chords never graze).
_HAIR = 1e-3
#: Ackermann fallback fan: speed fractions (of v_max; of -v_min for reversing) and steering fractions.
_FAN_SPEED = (1.0, 0.5, 0.25)
_FAN_STEER = (-1.0, -0.5, 0.0, 0.5, 1.0)
#: Rectangle worlds: the planner's clearances (fractions of the steering clearance) tried before zero.
_LADDER = (0.75, 0.5, 0.25)
#: Chords of each escape tail of the ackermann look-ahead (:meth:`SteeringExpert._trapped`).
_TAIL = 8


def steering_clearance(env: FieldEnv, sagitta: float | None = None) -> float:
    """The extra planning clearance of a steering robot's path: the arcs' largest distance from the planned
    chord (``sagitta``, default 5 % of a step) and two chord tolerances (field units)."""
    s = 0.05 * env.step_length if sagitta is None else float(sagitta)
    return s + 2 * env.robot.tolerance


def to_action(v: torch.Tensor, u: torch.Tensor, kin: Kinematics) -> torch.Tensor:
    """The action ``[B, 2]`` in ``[-1, 1]`` commanding speed ``v`` ``[B]`` and turn rate / steering ``u``."""
    a0 = 2 * (v - kin.v_min) / (kin.v_max - kin.v_min) - 1
    return torch.stack([a0, u / kin.turn_max], -1).clamp(-1.0, 1.0)


class SteeringExpert(TensorDictModuleBase):
    """Pure-pursuit expert of a steering robot (see the module docstring).

    Args:
        holonomic: the env's holonomic expert (built with the extra clearance, no DART noise).
        env: the env (its kinematics, size, radius, obstacle speed and polygon tables).
        noise: DART noise: N(0, ``noise``) added to the executed turn command (``action[:, 1]``); the label
            stays clean, and a noisy arc that could collide executes the clean one.
        seed: seed of the noise generator.
        turn_in_place: unicycle: the heading error (radians) above which it turns in place (default 0.2: a
            full step's arc then stays within ``step * tan(0.1) / 2`` = 5 % of a step of its chord).
        lookahead: ackermann: the pursuit distance along the segment to the waypoint (default: 2 turning radii).

    TensorDict contract: reads ``position`` ``[B, 2]``, ``target`` ``[B, 2]``, ``obstacles`` ``[B, K, 4]``,
    ``heading`` ``[B, 1]``, ``velocity`` ``[B, 2]`` (zeros where absent) and what ``holonomic`` reads; writes
    ``action`` ``[B, 2]`` (with DART noise), ``expert_action`` ``[B, 2]`` (clean) and ``expert_cost_to_go``
    ``[B]`` (the holonomic expert's: the planned length to the goal disk).
    """

    def __init__(
        self,
        holonomic: TensorDictModuleBase,
        env: FieldEnv,
        noise: float = 0.0,
        seed: int = 0,
        turn_in_place: float | None = None,
        lookahead: float | None = None,
    ) -> None:
        super().__init__()
        kin = env.robot.kin
        if kin is None:
            raise ValueError("SteeringExpert needs a steering env (env.robot.kinematics unicycle or ackermann)")
        if noise < 0:
            raise ValueError(f"noise must be >= 0, got {noise}")
        from rsac_rl.safety.polygon_moves import poly_parts

        self.holonomic, self.kin = holonomic, kin
        self.step_length, self.goal_radius = float(env.step_length), float(env.goal_radius)
        self.radius = float(env.robot_radius)
        self.size = torch.tensor([float(env.width), float(env.height)])
        self.speed = float(env.obstacle_speed) if env.dynamic else 0.0
        self.parts = None if getattr(env, "generated_fields", False) else poly_parts(env)
        self.generated = bool(getattr(env, "generated_fields", False))
        self.noise = float(noise)
        self.rng = torch.Generator().manual_seed(int(seed))
        self.turn_in_place = 0.2 if turn_in_place is None else float(turn_in_place)
        self.min_radius = kin.wheelbase / math.tan(kin.turn_max) if kin.kind == "ackermann" else 0.0
        self.lookahead = 2 * self.min_radius if lookahead is None else float(lookahead)
        self.in_keys = [*holonomic.in_keys, "heading", "velocity"]
        self.out_keys = ["action", "expert_action", "expert_cost_to_go"]

    # ------------------------------------------------------------------ the wanted points
    def _points(self, td: TensorDictBase, pos: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The carrot ``[B, 2]``, the waypoint ``[B, 2]`` and the cost-to-go ``[B]`` of the holonomic expert."""
        keys = [k for k in self.holonomic.in_keys if k in td.keys()]
        sub = td.select(*keys, *(("steps",) if "steps" in td.keys() else ())).reshape(-1).clone(False)
        self.holonomic(sub)
        clean = sub.get("expert_action").reshape(-1, 2).float().cpu()
        carrot = pos + clean * self.step_length
        wp = getattr(self.holonomic, "last_waypoint", None)
        if wp is None or wp.shape != carrot.shape:
            wp = carrot
        wp = torch.where((clean.norm(dim=-1, keepdim=True) < 1e-6), carrot, wp.float().cpu())  # a hold stays held
        return carrot, wp, sub.get("expert_cost_to_go").reshape(-1).float().cpu()

    # ------------------------------------------------------------------ the two trackers
    def _unicycle(self, pos: torch.Tensor, heading: torch.Tensor, carrot: torch.Tensor) -> torch.Tensor:
        """Speed and turn rate ``[B, 2]``: turn in place on a large heading error, else the pure-pursuit arc
        through the carrot, shortened to the limits."""
        kin = self.kin
        d = carrot - pos
        dist = d.norm(dim=-1)
        alpha = wrap_angle(torch.atan2(d[:, 1], d[:, 0]) - heading)
        sin = torch.where(alpha.abs() > 1e-6, torch.sin(alpha), 1.0)
        arc = dist * torch.where(alpha.abs() > 1e-6, alpha / sin, 1.0).abs().clamp(max=1e6)
        w = 2 * alpha
        scale = torch.ones_like(dist)
        scale = torch.minimum(scale, kin.turn_max / w.abs().clamp(min=1e-12))
        scale = torch.minimum(scale, kin.v_max / arc.clamp(min=1e-12))
        v, w = arc * scale, w * scale
        spin = (alpha.abs() > self.turn_in_place) & (dist > 1e-6)
        v = torch.where(spin, 0.0, v)
        w = torch.where(spin, alpha.clamp(-kin.turn_max, kin.turn_max), w)
        still = dist <= 1e-6
        return torch.stack([torch.where(still, 0.0, v), torch.where(still, 0.0, w)], -1)

    def _ackermann(
        self, pos: torch.Tensor, heading: torch.Tensor, carrot: torch.Tensor, wp: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Speed and steering angle ``[B, 2]`` and the lookahead point ``[B, 2]``: pure pursuit on the point
        with the curvature clipped to the turning radius; reverse with opposite lock when the point is behind
        or in the circle."""
        kin, r = self.kin, self.min_radius
        d = wp - pos
        far = d.norm(dim=-1, keepdim=True)
        point = torch.where(far > self.lookahead, pos + d / far.clamp(min=1e-9) * self.lookahead, wp)
        rel = point - pos
        c, s = heading.cos(), heading.sin()
        x, y = rel[:, 0] * c + rel[:, 1] * s, rel[:, 1] * c - rel[:, 0] * s
        ld2 = (x * x + y * y).clamp(min=1e-12)
        kappa = (2 * y / ld2).clamp(-1 / r, 1 / r)
        side = torch.where(y >= 0, 1.0, -1.0)
        inside = x * x + (y.abs() - r) ** 2 < r * r * (1 - 1e-6)
        behind = x < 0
        # speed: never past the carrot's distance (the goal), slower in tight turns
        reach = (carrot - pos).norm(dim=-1)
        v = torch.minimum(torch.full_like(x, kin.v_max), reach) * (1 - 0.5 * (kappa.abs() * r))
        v = torch.maximum(v, torch.minimum(reach, torch.full_like(x, 0.25 * kin.v_max)))
        steer = torch.atan(kappa * kin.wheelbase)
        trapped = (inside | behind) & (reach > 1e-6)
        if kin.v_min < 0:
            v = torch.where(trapped, torch.full_like(v, kin.v_min), v)
            steer = torch.where(trapped, -side * kin.turn_max, steer)
        else:  # cannot reverse: straight on until the point leaves the circle (behind: a full-lock loop)
            steer = torch.where(inside & ~behind, 0.0, torch.where(behind, side * kin.turn_max, steer))
        return torch.stack([torch.where(reach > 1e-6, v, 0.0), steer], -1), point

    # ------------------------------------------------------------------ the safety filter
    def _segments_blocked(
        self, starts: torch.Tensor, moves: torch.Tensor, obs: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``[B, S]`` bool twice: the segments ``starts + t moves`` ``[B, S, 2]`` could enter an obstacle (grown
        by the env's simulated radius, a hair and the obstacle speed); they end outside the field."""
        grow = self.radius + _HAIR
        end = starts + moves
        out = ((end < -1e-6) | (end > self.size + 1e-6)).any(-1)
        if self.parts is None:
            boxes = inflate(obs.float().cpu(), grow + self.speed).unsqueeze(1)  # [B, 1, K, 4]
            if boxes.shape[-2] == 0:
                return torch.zeros_like(out), out
            hit = entry_time(starts.unsqueeze(-2), moves.unsqueeze(-2), boxes).isfinite().any(-1)
            return hit, out
        from rsac_rl.safety.polygon_moves import moves_blocked, obstacle_offsets

        t, pg = self.parts.tables, self.parts.geometry
        b, s = starts.shape[:2]
        off = obstacle_offsets(obs.float(), t).to(t.planes.device) if self.speed > 0 else None
        if off is not None:
            off = off.repeat_interleave(s, 0)
        hit = moves_blocked(
            starts.reshape(b * s, 2).to(t.planes.device), moves.reshape(b * s, 1, 2).to(t.planes.device),
            off, t, pg, grow, self.speed,
        )  # fmt: skip
        return hit.reshape(b, s).cpu(), out

    def _blocked(self, pos: torch.Tensor, heading: torch.Tensor, prev: torch.Tensor, acts: torch.Tensor,
                 obs: torch.Tensor) -> tuple[torch.Tensor, ...]:  # fmt: skip
        """For candidate actions ``[B, C, 2]``, executed (limits applied) as the env's chords: ``[B, C]`` bool,
        the arc could collide; ``[B, C]`` bool, it would leave the field (a standing robot is never blocked);
        the arc's end positions ``[B, C, 2]`` and headings ``[B, C]``."""
        b, c = acts.shape[:2]
        flat = acts.reshape(b * c, 2)
        rep = lambda x: x.repeat_interleave(c, 0)  # noqa: E731
        vel, turn = commands(flat, rep(prev), self.kin)
        m = self.kin.substeps
        fr = torch.arange(0, m + 1, dtype=torch.float32) / m
        pts, _ = arc_points(rep(pos), rep(heading), vel[:, 0], turn, fr)  # [m + 1, B C, 2]
        starts = pts[:-1].permute(1, 0, 2).reshape(b, c * m, 2)
        moves = (pts[1:] - pts[:-1]).permute(1, 0, 2).reshape(b, c * m, 2)
        hit, out = (x.reshape(b, c, m).any(-1) for x in self._segments_blocked(starts, moves, obs))
        moving = (vel[:, 0].abs() > 1e-9).reshape(b, c)
        return hit & moving, out & moving, pts[-1].reshape(b, c, 2), (heading.repeat_interleave(c) + turn).reshape(b, c)

    def _trapped(self, end: torch.Tensor, end_h: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """``[B, C]`` bool: from the poses ``end`` ``[B, C, 2]``, ``end_h`` ``[B, C]`` no quarter turn at full lock
        (either side), straight run of that length or (reverse allowed) straight reverse is free: a car
        there could only stand still (a heuristic look-ahead, 8 chords per tail)."""
        b, c = end_h.shape
        r = self.min_radius
        dist = 0.5 * math.pi * r
        tails = [(dist, dist / r), (dist, 0.0), (dist, -dist / r)] + ([(-dist, 0.0)] if self.kin.v_min < 0 else [])
        fr = torch.arange(0, _TAIL + 1, dtype=torch.float32) / _TAIL
        p0, h0 = end.reshape(b * c, 2), end_h.reshape(b * c)
        free = torch.zeros(b, c, dtype=torch.bool)
        for v, turn in tails:
            pts, _ = arc_points(p0, h0, torch.full_like(h0, v), torch.full_like(h0, turn), fr)  # [T + 1, B C, 2]
            starts = pts[:-1].permute(1, 0, 2).reshape(b, c * _TAIL, 2)
            moves = (pts[1:] - pts[:-1]).permute(1, 0, 2).reshape(b, c * _TAIL, 2)
            hit, out = self._segments_blocked(starts, moves, obs)
            free |= ~(hit | out).reshape(b, c, _TAIL).any(-1)
        return ~free

    def _fan(self, want: torch.Tensor, heading: torch.Tensor, pos: torch.Tensor, carrot: torch.Tensor) -> torch.Tensor:
        """Fallback candidates ``[B, C, 2]`` (commands ``(v, u)``) for the wanted commands ``want`` ``[B, 2]``."""
        kin = self.kin
        if kin.kind == "unicycle":
            d = carrot - pos
            alpha = wrap_angle(torch.atan2(d[:, 1], d[:, 0]) - heading).clamp(-kin.turn_max, kin.turn_max)
            spin = torch.stack([torch.zeros_like(alpha), alpha], -1)
            return torch.stack([want, spin], 1)
        speeds = [f * kin.v_max for f in _FAN_SPEED] + ([f * kin.v_min for f in _FAN_SPEED] if kin.v_min < 0 else [])
        grid = torch.tensor([(v, f * kin.turn_max) for v in speeds for f in _FAN_STEER])
        return torch.cat([want[:, None], grid.expand(want.shape[0], -1, -1)], 1)

    def _safe(self, want: torch.Tensor, pos: torch.Tensor, heading: torch.Tensor, prev: torch.Tensor,
              aim: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:  # fmt: skip
        """The action ``[B, 2]``: the wanted commands' where their arc is safe and stays in the field, else
        :meth:`_fallback`'s (the fan is tested only for those rows)."""
        act = to_action(want[:, 0], want[:, 1], self.kin)
        hit, out, end, end_h = self._blocked(pos, heading, prev, act[:, None], obs)
        bad = (hit | out)[:, 0]
        if self.kin.kind == "ackermann":  # nor into a pocket with no way on
            bad |= self._trapped(end, end_h, obs)[:, 0]
        if bad.any():
            i = bad.nonzero().squeeze(-1)
            act = act.clone()
            act[i] = self._fallback(want[i], pos[i], heading[i], prev[i], aim[i], obs[i])
        return act

    def _fallback(self, want: torch.Tensor, pos: torch.Tensor, heading: torch.Tensor, prev: torch.Tensor,
                  aim: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:  # fmt: skip
        """The safe candidate ``[B, 2]`` (action) best for rows whose wanted arc is unsafe: unicycle, the one
        closest to it in action space (the turn in place is always safe); ackermann, the one that leaves the
        smallest heading error to the point (a multi-point turn), then the nearest to it; else standing still
        (steering kept). A move whose arc leaves the field is no candidate (the env cancels it: the robot
        would stand), so a car without reverse facing out of a corner stands still."""
        cand = self._fan(want, heading, pos, aim)
        acts = to_action(cand[..., 0].reshape(-1), cand[..., 1].reshape(-1), self.kin).reshape(cand.shape)
        hit, out, end, end_h = self._blocked(pos, heading, prev, acts, obs)
        if self.kin.kind == "unicycle":
            dist = (acts - acts[:, :1]).norm(dim=-1)
        else:
            d = aim[:, None] - end
            err = wrap_angle(torch.atan2(d[..., 1], d[..., 0]) - end_h).abs()
            dist = err + 0.02 * d.norm(dim=-1) / self.step_length + 50.0 * self._trapped(end, end_h, obs)
        dist = dist + 1e-3 * torch.arange(acts.shape[1])  # ties: the earlier
        bad = hit | out
        best = dist.masked_fill(bad, math.inf).argmin(-1)
        chosen = acts[torch.arange(acts.shape[0]), best]
        stop = to_action(torch.zeros(1), torch.zeros(1), self.kin)[0]
        stop = stop.expand_as(chosen).clone()
        stop[:, 1] = acts[:, 0, 1] if self.kin.kind == "ackermann" else 0.0
        return torch.where(bad.all(-1, keepdim=True), stop, chosen)

    # ------------------------------------------------------------------ acting
    def forward(self, td: TensorDictBase) -> TensorDictBase:
        """Read the state (see the class docstring); write ``action``, ``expert_action`` ``[..., 2]`` and
        ``expert_cost_to_go`` ``[...]``."""
        pos0 = td.get("position")
        lead, dev = pos0.shape[:-1], pos0.device
        pos = pos0.reshape(-1, 2).float().cpu()
        b = pos.shape[0]
        heading = td.get("heading", None)
        heading = torch.zeros(b) if heading is None else heading.reshape(-1).float().cpu()
        prev = td.get("velocity", None)
        prev = torch.zeros(b, 2) if prev is None else prev.reshape(-1, 2).float().cpu()
        obs = td.get("obstacles").reshape(b, -1, 4)
        carrot, wp, cost = self._points(td, pos)
        if self.kin.kind == "unicycle":
            want = self._unicycle(pos, heading, carrot)
        else:
            want, aim = self._ackermann(pos, heading, carrot, wp)
        clean = self._safe(want, pos, heading, prev, carrot if self.kin.kind == "unicycle" else aim, obs)
        act = clean
        if self.noise > 0:
            noisy = clean.clone()
            noisy[:, 1] = (noisy[:, 1] + torch.randn(b, generator=self.rng) * self.noise).clamp(-1, 1)
            hit, out, _, _ = self._blocked(pos, heading, prev, noisy[:, None], obs)
            bad = (hit | out)[:, 0]
            act = torch.where(bad[:, None], clean, noisy)
        td.set("action", act.reshape(*lead, 2).to(dev))
        td.set("expert_action", clean.reshape(*lead, 2).to(dev))
        td.set("expert_cost_to_go", cost.reshape(lead).to(dev))
        return td

    @classmethod
    def for_env(cls, env: FieldEnv, clearance: float = 0.0, noise: float = 0.0, seed: int = 0,
                **holo_kwargs: Any) -> SteeringExpert:  # fmt: skip
        """The steering expert of ``env``: its holonomic expert (``holo_kwargs``: label_noise) planned with
        ``clearance`` plus :func:`steering_clearance`, no DART noise (this expert adds its own)."""
        from rsac_rl.planning.expert import ExpertPolicy
        from rsac_rl.safety.polygon_moves import poly_parts

        c = clearance + steering_clearance(env)
        if poly_parts(env) is None and not getattr(env, "generated_fields", False):  # rectangles: a margin ladder
            holo_kwargs = {"fallback_clearances": tuple(f * c for f in _LADDER), **holo_kwargs}
        holo = ExpertPolicy.for_env(env, clearance=c, noise=0.0, seed=seed, **holo_kwargs)
        return cls(holo, env, noise=noise, seed=seed)
