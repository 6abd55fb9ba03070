"""The shield's candidates for a steering robot (``env.robot.kinematics`` unicycle | ackermann): arcs.

A candidate is an action; the env turns it into the executed speed and turn with its limits
(:func:`rsac_rl.envs.kinematics.commands`, from the robot's ``velocity``) and drives the exact arc as ``m``
chords (:func:`rsac_rl.envs.kinematics.arc_points`); a step whose arc leaves the field is cancelled
(:func:`rsac_rl.envs.arc_physics.arc_physics`). :class:`ArcFan` replays that, chord by chord, and tests every chord in
the obstacles' frame: rectangles grown by ``robot_radius`` (which holds the chord tolerance) + the distance
the obstacle can have moved by the chord's end; on a polygon field the env's pieces and disks whose planes
move out at the obstacles' speed (:func:`rsac_rl.safety.polygon_moves.chords_blocked`).

**Plans.** With an acceleration limit (``accel > 0``) a robot cannot stop at once, so a candidate is the
*plan* "this action, then brake": the braking action (:meth:`ArcFan.brake_actions`: full deceleration
towards ``v = 0``, the turn command kept) repeated until the speed is 0, over ``H = 1 + ceil(speed_max /
accel)`` steps, the obstacles grown by ``obstacle_speed`` per step of the horizon. Once stopped the robot
stands, and a standing robot is never hit (the env cancels every obstacle move that would sweep over it).
Without a limit ``H = 1`` (the stop action brakes at once). Steps whose speed is below ``1e-6`` stand.

**Guarantee.** If the robot starts at rest and wears the shield every step, it never collides, provided
(i) the pose the shield is given is within ``pose_err`` (position) and ``heading_err`` (heading) of the true
one, (ii) ``noise.latency_steps = 0`` and ``noise.action_std = 0`` (the executed action is the shield's),
(iii) the env never hits a standing robot (it cancels every obstacle move that would sweep over it: on a
polygon field the obstacle's bounding box grown by sqrt(2) radii, the reach of its bevelled pieces;
tests/test_steering_shield.py). Proof: the
executed action is either a plan that passed the test, or the braking action (when no candidate passes);
by induction the braking action is the next step of the last plan that passed (plans end in braking, and
braking is a function of the true ``velocity``, which the env reports exactly), and that plan was tested
against the obstacles grown by all their possible motion until the robot stands. A tested plan misses in
truth: from a true pose ``(p, h)`` and an estimate ``(p + e, h + eta)`` the arcs differ by a rotation about
the start, so after an arc length ``L`` the points differ by at most ``|e| + 2 sin(|eta| / 2) L <= pose_err
+ heading_err L``; a step the env cancels at the boundary leaves the robot standing (safe), and the plan is
tested as if the arc went on, so either outcome is covered. Candidates are tested with the obstacles
grown by that bound per chord, plus a 1e-3 margin (float round-off never decides).

Shape contract: positions ``[N, 2]``, headings ``[N]``, velocities ``[N, 2]`` (speed, turn command),
actions ``[N, 2]`` in ``[-1, 1]``, obstacles ``[N, K, 4]``; candidates ``[N, C, 2]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch

from rsac_rl.envs.geometry import entry_time
from rsac_rl.envs.kinematics import Kinematics, arc_points, commands, stop_action
from rsac_rl.safety.polygon_moves import PolyParts, chords_blocked, obstacle_offsets, poly_parts

__all__ = ["ArcFan", "Chords"]

#: Speeds below this stand still (the stop action's speed is 0 up to float round-off).
STAND = 1e-6
#: Rows of candidates simulated per chunk (memory: rows x chords x obstacles).
_ROWS = 4096


@dataclass
class Chords:
    """The chords of ``R`` plans of ``H`` steps of ``m`` chords (``S = H m``): starts ``[R, S, 2]``,
    displacements ``[R, S, 2]`` (as the env makes them), ``live`` ``[R, S]`` (moving, not standing),
    ``err`` ``[R, S]`` (the pose-error bound at the chord's end) and ``time`` ``[S]`` (the chord's start, in
    steps from now)."""

    start: torch.Tensor
    disp: torch.Tensor
    live: torch.Tensor
    err: torch.Tensor
    time: torch.Tensor


class ArcFan:
    """The arc candidates and plan test of a steering robot in ``env`` (a :class:`~rsac_rl.envs.FieldEnv`
    with ``env.robot.kin``).

    Args:
        env: the env; speeds, turns: the candidate grid over the speeds and turn commands reachable in one
        step; horizon: test the braking plan after each candidate (False: the first step only, which is not
        safe with an acceleration limit; for tests); margin: extra growth of every obstacle;
        pose_err, heading_err: the bounds of the pose error (None: the env's noise bounds,
        :func:`rsac_rl.envs.noise.pose_bound` and ``3 heading_std``).
    """

    def __init__(
        self,
        env: Any,
        speeds: int = 7,
        turns: int = 9,
        horizon: bool = True,
        margin: float = 1e-3,
        pose_err: float | None = None,
        heading_err: float | None = None,
    ) -> None:
        from rsac_rl.envs.noise import pose_bound

        kin: Kinematics | None = env.robot.kin
        if kin is None:
            raise ValueError("ArcFan needs a steering robot (env.robot.kinematics unicycle or ackermann)")
        spec = env.robot.noise
        self.kin, self.device = kin, torch.device(env.device)
        self.speed = float(env.obstacle_speed) if env.dynamic else 0.0
        self.radius = float(env.robot_radius) + margin
        self.pose_err = pose_bound(spec) if pose_err is None else float(pose_err)
        self.heading_err = (3.0 * spec.heading_std if spec is not None else 0.0) if heading_err is None else heading_err
        self.steps = 1 + math.ceil(kin.speed_max / kin.accel - 1e-9) if (horizon and kin.accel > 0) else 1
        self.grid = (max(2, speeds), max(2, turns))
        self.field = torch.tensor([float(env.width), float(env.height)], device=self.device)
        self.poly: PolyParts | None = poly_parts(env)
        self.stop = stop_action(kin)[0]

    # ------------------------------------------------------------------ candidates
    def brake_actions(self, velocity: torch.Tensor) -> torch.Tensor:
        """The braking actions ``[N, 2]``: command speed 0 (the limit makes it full deceleration) and keep
        the turn command of ``velocity`` ``[N, 2]``."""
        a1 = (velocity[:, 1] / self.kin.turn_max).clamp(-1.0, 1.0)
        return torch.stack([torch.full_like(a1, self.stop), a1], -1)

    def to_action(self, cmd: torch.Tensor) -> torch.Tensor:
        """The action ``[..., 2]`` that commands the executed ``(v, u)`` ``cmd`` ``[..., 2]`` (no limits)."""
        k = self.kin
        a0 = 2.0 * (cmd[..., 0] - k.v_min) / (k.v_max - k.v_min) - 1.0
        return torch.stack([a0, cmd[..., 1] / k.turn_max], -1).clamp(-1.0, 1.0)

    def candidates(self, velocity: torch.Tensor) -> torch.Tensor:
        """Candidate actions ``[N, C, 2]``: a grid over the commands reachable from ``velocity`` ``[N, 2]``
        in one step (``speeds x turns``, the corners included), then the braking action."""
        k, (nv, nu) = self.kin, self.grid
        lo_v = torch.full_like(velocity[:, 0], k.v_min)
        hi_v = torch.full_like(lo_v, k.v_max)
        if k.accel > 0:
            lo_v, hi_v = lo_v.maximum(velocity[:, 0] - k.accel), hi_v.minimum(velocity[:, 0] + k.accel)
        lo_u, hi_u = torch.full_like(lo_v, -k.turn_max), torch.full_like(lo_v, k.turn_max)
        if k.turn_rate > 0:
            lo_u, hi_u = lo_u.maximum(velocity[:, 1] - k.turn_rate), hi_u.minimum(velocity[:, 1] + k.turn_rate)
        sv = torch.linspace(0.0, 1.0, nv, device=velocity.device)
        su = torch.linspace(0.0, 1.0, nu, device=velocity.device)
        v = lo_v[:, None] + sv * (hi_v - lo_v)[:, None]  # [N, nv]
        u = lo_u[:, None] + su * (hi_u - lo_u)[:, None]  # [N, nu]
        cmd = torch.stack(torch.broadcast_tensors(v[:, :, None], u[:, None, :]), -1).flatten(1, 2)  # [N, nv nu, 2]
        return torch.cat([self.to_action(cmd), self.brake_actions(velocity)[:, None]], 1)

    # ------------------------------------------------------------------ plans
    def chords(self, pos: torch.Tensor, heading: torch.Tensor, velocity: torch.Tensor, action: torch.Tensor) -> Chords:
        """The chords of the plans "``action`` ``[R, 2]``, then brake" from poses ``pos`` ``[R, 2]``,
        ``heading`` ``[R]`` and ``velocity`` ``[R, 2]``: the nominal arcs. The env cancels a step whose arc
        leaves the field (:func:`~rsac_rl.envs.arc_physics.arc_physics`: the robot stays and stops, which is
        safe), so testing the arc as if it went on covers both outcomes, whichever the true pose gives."""
        k, m = self.kin, self.kin.substeps
        fr = torch.arange(0, m + 1, dtype=torch.float32, device=pos.device) / m
        p, h, prev, act = pos.to(torch.float32), heading.to(torch.float32), velocity.to(torch.float32), action
        length = torch.zeros_like(p[:, 0])
        starts, disps, lives, errs = [], [], [], []
        for s in range(self.steps):
            if s:
                act = self.brake_actions(prev)
            prev, turn = commands(act, prev, k)
            v = prev[:, 0]
            pts, _ = arc_points(p, h, v, turn, fr)
            live = v.abs() > STAND
            for j in range(m):
                length = length + v.abs() / m
                starts.append(pts[j])
                disps.append(pts[j + 1] - pts[j])
                lives.append(live)
                errs.append(self.pose_err + self.heading_err * length)
            p, h = pts[m], torch.remainder(h + turn + math.pi, 2 * math.pi) - math.pi
        time = torch.arange(self.steps * m, dtype=torch.float32, device=pos.device) / m
        return Chords(torch.stack(starts, 1), torch.stack(disps, 1), torch.stack(lives, 1), torch.stack(errs, 1), time)

    def _hits(self, c: Chords, obstacles: torch.Tensor) -> torch.Tensor:
        """``[R, S]`` whether each chord can enter an obstacle ``[R, K, 4]`` (module docstring)."""
        grow = self.radius + c.err  # [R, S]
        if self.poly is None:
            g = grow + self.speed * (c.time + 1.0 / self.kin.substeps)  # grown to the chord's end
            lo = obstacles[:, None, :, :2] - g[..., None, None]  # [R, S, K, 2]
            size = obstacles[:, None, :, 2:] + 2 * g[..., None, None]
            t_in = entry_time(c.start[:, :, None], c.disp[:, :, None], torch.cat([lo, size], -1))
            return torch.isfinite(t_in).any(-1)
        t, pg = self.poly.tables, self.poly.geometry
        off = obstacle_offsets(obstacles, t)
        hit = chords_blocked(c.start, c.disp, off, t, pg, grow + self.speed * c.time, self.speed / self.kin.substeps)
        if self.pose_err > 0 or self.heading_err > 0:  # the band along the boundary (module docstring)
            ox, oy, dx, dy = (x[..., None, None] for x in (*c.start.unbind(-1), *c.disp.unbind(-1)))
            band = (pg.wall_growth + c.err)[..., None, None]
            nx, ny, cc = t.out_planes.unbind(0)
            num = (cc + band) - (nx * ox + ny * oy)
            den = nx * dx + ny * dy
            den = torch.where(den.abs() > 1e-9, den, 0.0)
            tt = num / den
            enter = torch.where(den < 0, tt, -math.inf).amax(-1).clamp(min=0.0)
            leave = torch.where(den < 0, math.inf, tt).amin(-1).clamp(max=1.0)
            hit |= (enter < leave).any(-1)
        return hit

    def unsafe(
        self, pos: torch.Tensor, heading: torch.Tensor, velocity: torch.Tensor, actions: torch.Tensor,
        obstacles: torch.Tensor,
    ) -> torch.Tensor:  # fmt: skip
        """``[N, C]`` whether each plan of the candidate ``actions`` ``[N, C, 2]`` can collide."""
        n, cn = actions.shape[:2]
        rows = (*(x.repeat_interleave(cn, 0) for x in (pos, heading, velocity)), actions.reshape(n * cn, 2))
        rows += (obstacles.repeat_interleave(cn, 0),)
        out = []
        for i in range(0, n * cn, _ROWS):
            p, h, v, a, o = (x[i : i + _ROWS] for x in rows)
            c = self.chords(p, h, v, a)
            out.append((self._hits(c, o) & c.live).any(-1))
        return torch.cat(out).reshape(n, cn) if out else actions.new_zeros(n, cn, dtype=torch.bool)

    def decide(
        self, action: torch.Tensor, pos: torch.Tensor, heading: torch.Tensor, velocity: torch.Tensor,
        obstacles: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:  # fmt: skip
        """The shielded actions ``[N, 2]``, ``intervened`` ``[N]`` (the proposal was replaced) and
        ``unresolved`` ``[N]`` (no candidate passed: braking, safe by the induction of the module docstring)."""
        unsafe = self.unsafe(pos, heading, velocity, action[:, None].to(torch.float32), obstacles)[:, 0]
        unresolved = torch.zeros_like(unsafe)
        if not unsafe.any():
            return action, unsafe, unresolved
        idx = unsafe.nonzero().squeeze(-1)
        p, h, vel, obst = pos[idx], heading[idx], velocity[idx], obstacles[idx]
        cand = self.candidates(vel)  # [n, C, 2]
        bad = self.unsafe(p, h, vel, cand, obst)
        executed, _ = commands(action[idx], vel, self.kin)
        want = self.to_action(executed)  # what the env would do with the proposal, as an action
        dist = (cand - want[:, None]).norm(dim=-1).masked_fill(bad, math.inf)
        best = dist.argmin(-1)
        none = bad.all(-1)
        best = torch.where(none, cand.shape[1] - 1, best)  # the braking action
        action = action.clone()
        action[idx] = cand[torch.arange(len(idx), device=cand.device), best].to(action.dtype)
        unresolved[idx] = none
        return action, unsafe, unresolved
