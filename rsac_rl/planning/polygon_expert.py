"""The expert on polygon fields: each robot follows its exact shortest path (:mod:`.polygon_planner`).

What :class:`~rsac_rl.planning.expert.ExpertPolicy` is on rectangle worlds (it re-plans every robot every
step), :class:`PolygonExpert` is on real fields, with the path kept between steps:

* **Static obstacles.** A robot's path is planned among the obstacles grown by ``robot_radius + clearance
  + PAD`` (1 cm: float32 positions never graze a grown corner or a circle's tangent), non-convex polygons
  by ``PAD_REL * robot_radius`` more (the env grows their convex pieces with bevelled corners, up to
  ``(sqrt(2) - 1) * robot_radius`` beyond the true Minkowski sum at a piece's acute corner; circles,
  rectangles and convex polygons are one piece each, inside the planner's mitred growth), when its episode
  starts (``steps == 0``), its target changes or no path is held; it steers to the next waypoint. A robot
  off its leg by more than ``PAD / 2`` (DART noise, a discrete heading, DAgger, the takeover) heads for the
  farthest remaining waypoint it sees in the same free space (never longer than through the skipped ones);
  one that sees none, or is more than ``step_length`` off, is planned again. As in the rectangle expert, no
  path at ``clearance`` (the robot is already closer) plans with less margin, down to zero.
* **Moving obstacles** (:mod:`.moving_follower`). A robot is planned among the obstacles where they are now
  (the field translated by the offsets its ``obstacles`` key gives), grown by ``obstacle_speed`` more, when
  its episode starts, it leaves its leg, one of its next ``_AHEAD`` legs enters an obstacle where it is now
  (grown by ``robot_radius + obstacle_speed``), or every ``replan_every`` steps (1: every step, the exact
  rule; one visibility graph per robot and step, see benchmarks/polygon_expert.py). A planned step that could
  enter an obstacle moving at up to ``obstacle_speed`` (the shield's test,
  :func:`~rsac_rl.safety.polygon_moves.moves_blocked`) is replaced by the safe fan move closest to it, or
  by standing still (the env never moves an obstacle over a robot).

The cached paths are checked, never trusted: a row whose target differs, or whose robot is off its path
and sees none of its remaining waypoints, is planned again, so any batch of states (a takeover's subset, a
flattened replay batch) gets collision-free labels; a reconnected label is at most ``2 * step_length``
longer than the optimum. Actions follow :class:`ExpertPolicy`'s conventions (continuous offset / step
length, norm <= 1; discrete: the collision-free heading best aligned with the path; DART noise, except that a
noisy step that could enter an obstacle executes the clean one).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from rsac_rl.fields import Field
from rsac_rl.fields.model import CIRCLE_SIDES
from rsac_rl.planning.expert import check_expert_args, dart, rotate, unit_headings
from rsac_rl.planning.field_variants import PAD, planning_field, seg_dist, translated_field
from rsac_rl.planning.moving_follower import MovingPathFollower
from rsac_rl.planning.path_labels import LABELS, AlongPathLabels
from rsac_rl.planning.polygon_planner import field_graph, shortest_path
from rsac_rl.safety.polygon_moves import PolyParts, moves_blocked, obstacle_offsets, poly_parts

if TYPE_CHECKING:
    from rsac_rl.envs.field_env import FieldEnv

__all__ = [
    "FAST_CIRCLE_SIDES",
    "LABELS",
    "PAD",
    "PAD_REL",
    "PolygonExpert",
    "planning_field",
    "translated_field",
]  # PAD and the two: field_variants

#: Extra growth per metre of robot radius: the env's bevelled pieces reach ``sqrt(2) - 1`` radii farther.
PAD_REL = 0.42
#: The sides of the planner's polygons about circles where graphs are many (a graph per re-plan among moving
#: obstacles; a graph per generated field, :mod:`.slot_expert`): an orchard's hundreds of trees build ~4x faster
#: than at the exact planner's 32, a path around a tree at most 1 / cos(pi / 16) = 1.02x the arc.
FAST_CIRCLE_SIDES = 16
#: Candidate moves of a moving-field step that is unsafe: 32 headings at these fractions of a step.
_FAN = (1.0, 0.5)


class PolygonExpert(AlongPathLabels, MovingPathFollower, TensorDictModuleBase):
    """Exact-planner expert for a polygon :class:`~rsac_rl.envs.FieldEnv` (see the module docstring).

    Args:
        parts: the env's polygon tables, facts and field (:func:`~rsac_rl.safety.polygon_moves.poly_parts`).
        step_length, goal_radius, robot_radius, action, num_headings: the env's.
        clearance, noise, seed, obstacle_speed, label_noise, snap_headings: as
            :class:`~rsac_rl.planning.expert.ExpertPolicy`'s.
        replan_every: moving obstacles: plan every robot again at least this often (steps).
        circle_sides: the planner's polygons about circles (fewer: faster graphs of tree-rich fields, paths
            at most ``1 / cos(pi / circle_sides)`` as long around each circle).
        fallback_clearances: clearances tried (largest first) between ``clearance`` and zero for a path that
            has no room for ``clearance`` (an orchard's tree rows: a path that keeps some margin instead of
            grazing every tree).
        label: ``waypoint`` (a step to the next path vertex, shorter within a step of it: labels that shrink
            to zero before every corner) or ``along_path`` (the chord to the point one step further along
            the path, past its vertices: full steps round corners, see :meth:`_along_path`). The path ends at
            the target, so near the goal both are a full step towards it.

    TensorDict contract: reads ``position`` ``[B, 2]``, ``target`` ``[B, 2]``, ``obstacles`` ``[B, K, 4]``
    (bounding boxes: the offsets of moving obstacles) and, when present, ``steps`` ``[B, 1]``; writes
    ``action`` (``[B, 2]`` float or ``[B]`` int64), ``expert_action`` (noise-free) and ``expert_cost_to_go``
    ``[B]`` (length of the followed path to the goal disk; inf where no path exists).
    """

    def __init__(
        self,
        parts: PolyParts,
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
        replan_every: int = 10,
        circle_sides: int = CIRCLE_SIDES,
        label: str = "waypoint",
        fallback_clearances: tuple[float, ...] = (),
    ) -> None:
        super().__init__()
        check_expert_args(action, clearance, noise, label_noise, snap_headings)
        if label not in LABELS:
            raise ValueError(f"expert.label={label!r} is invalid: one of {', '.join(LABELS)}")
        self.label = label
        self.parts = parts
        self.field = parts.field
        self.step_length, self.goal_radius = float(step_length), float(goal_radius)
        self.robot_radius, self.clearance = float(robot_radius), float(clearance)
        self.noise, self.label_noise = float(noise), float(label_noise)
        self.obstacle_speed = float(obstacle_speed)
        self.replan_every = max(1, int(replan_every))
        self.circle_sides = int(circle_sides)
        self.action_mode = action
        self.headings = unit_headings(num_headings)
        self.snap = None if snap_headings is None else unit_headings(int(snap_headings))
        self.rng = torch.Generator().manual_seed(int(seed))
        fan = unit_headings(32)
        self._fan = torch.cat([fan * f for f in _FAN])
        s = self.obstacle_speed
        ladder = {clearance, *(float(c) for c in fallback_clearances)}
        self.margins = sorted({*(c + s + PAD for c in ladder), s + PAD, PAD, 0.0}, reverse=True)
        self.plan_field = planning_field(parts.field, PAD_REL * self.robot_radius)
        self.in_keys = ["position", "target", "obstacles"]
        self.out_keys = ["action", "expert_action", "expert_cost_to_go"]
        self._reset_cache(0)

    @classmethod
    def for_env(cls, env: FieldEnv, **kwargs: Any) -> PolygonExpert:
        """The expert for polygon env ``env`` (``kwargs``: clearance, noise, seed, label_noise, snap_headings)."""
        parts = poly_parts(env)
        if parts is None:
            raise ValueError(f"{env.describe()['layout']!r} is no polygon field: use ExpertPolicy.for_env")
        speed = env.obstacle_speed if env._cfg.moving else 0.0
        if speed > 0:  # a new graph per robot and re-plan: coarser circles
            kwargs.setdefault("circle_sides", FAST_CIRCLE_SIDES)
        return cls(parts, env.step_length, env.goal_radius, env.robot_radius, env.action_mode, env.num_headings,
                   obstacle_speed=speed, **kwargs)  # fmt: skip

    # ------------------------------------------------------------------ the path cache (static fields)
    def _reset_cache(self, n: int) -> None:
        """Forget every row's path (a batch of ``n`` rows): paths, targets, next waypoint index and anchor."""
        self._n = n
        self._paths: list[np.ndarray | None] = [None] * n
        self._rest: list[np.ndarray | None] = [None] * n
        self._grow = np.zeros(n)
        self._k = np.zeros(n, dtype=np.int64)
        self._tgt = np.full((n, 2), np.nan)
        self._anchor = np.zeros((n, 2))
        self._wp = np.zeros((n, 2))
        self._age = np.zeros(n, dtype=np.int64)

    def _plan_row(self, i: int, p: np.ndarray, t: np.ndarray, field: Field) -> None:
        """Plan row ``i`` from ``p`` to ``t`` on ``field``, with the largest margin that has a path; a robot
        outside even the planner's zero-margin free space (the env's disks and pieces are a little smaller
        than the planner's circumscribed polygons and mitres) first steps to the nearest point of it."""
        self._paths[i] = None
        self._tgt[i] = t
        for m in self.margins:
            plan = shortest_path(field, p, t, radius=self.robot_radius + m, goal_radius=self.goal_radius,
                                 circle_sides=self.circle_sides)  # fmt: skip
            if not plan.ok and m == 0.0:
                free = field.grown(self.robot_radius, self.circle_sides)
                q = np.asarray(shapely.shortest_line(free, shapely.Point(p)).coords[0])
                plan = shortest_path(field, q, t, radius=self.robot_radius, goal_radius=self.goal_radius,
                                     circle_sides=self.circle_sides)  # fmt: skip
                if plan.ok:
                    extra = float(np.linalg.norm(q - p))
                    plan = plan._replace(length=plan.length + extra, path=np.concatenate([p[None], plan.path]))
            if plan.ok:
                path = plan.path.copy()
                path[0] = p
                legs = np.linalg.norm(np.diff(path, axis=0), axis=1)
                rest = np.zeros(len(path))
                rest[-2] = plan.length - legs[:-1].sum()  # the last leg ends at the goal disk
                rest[:-2] = np.cumsum(legs[:-1][::-1])[::-1] + rest[-2]
                self._paths[i], self._rest[i], self._grow[i] = path, rest, self.robot_radius + m
                self._set_k(i, 1, p)
                return

    def _set_k(self, i: int, k: int, anchor: np.ndarray) -> None:
        """Row ``i`` heads for waypoint ``k`` of its path, from ``anchor`` (its leg's start)."""
        path = self._paths[i]
        assert path is not None
        self._k[i] = k
        self._anchor[i] = anchor
        self._wp[i] = path[k]

    def _reconnect(self, rows: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Rows ``rows`` that drifted off their leg: head for the farthest remaining waypoint they see (same
        growth as their path); returns the rows that see none (to plan again)."""
        pairs: list[tuple[int, int]] = []
        for i in rows.tolist():
            path = self._paths[i]
            assert path is not None
            pairs += [(i, j) for j in range(int(self._k[i]), len(path))]
        if not pairs:
            return rows
        ri, rj = np.asarray(pairs).T
        seen = np.zeros(len(pairs), dtype=bool)
        for g in np.unique(self._grow[ri]):
            sel = self._grow[ri] == g
            test = field_graph(self.plan_field, float(g), self.circle_sides).test
            q = np.stack([self._paths[i][j] for i, j in zip(ri[sel], rj[sel], strict=True)])  # type: ignore[index]
            seen[sel] = shapely.covers(test, shapely.linestrings(np.stack([p[ri[sel]], q], 1)))
        lost = []
        for i in rows.tolist():
            js = rj[(ri == i) & seen]
            if len(js):
                self._set_k(i, int(js.max()), p[i])
            else:
                lost.append(i)
        return np.asarray(lost, dtype=np.int64)

    def _unplanned(self, p: np.ndarray, t: np.ndarray, new: np.ndarray) -> np.ndarray:
        """Rows ``[B]`` bool that need a first plan: no path held, a new episode or another target (the cache
        is sized to ``p`` ``[B, 2]`` first)."""
        if p.shape[0] != self._n:
            self._reset_cache(p.shape[0])
        held = np.asarray([x is not None for x in self._paths], dtype=bool)
        return ~held | new | (self._tgt != t).any(-1)

    def _follow(self, p: np.ndarray, t: np.ndarray, new: np.ndarray) -> None:
        """Bring every row's path and next waypoint up to date (static field; ``p``, ``t`` ``[B, 2]``)."""
        fresh = self._unplanned(p, t, new)
        tol = PAD / 2
        self._advance(p, ~fresh, tol)
        off_leg = seg_dist(p, self._anchor, self._wp)
        drift = ~fresh & (off_leg > tol)
        far = drift & (off_leg > self.step_length)
        lost = self._reconnect(np.flatnonzero(drift & ~far), p)
        for i in sorted({*np.flatnonzero(fresh | far).tolist(), *lost.tolist()}):
            self._plan_row(i, p[i], t[i], self.plan_field)

    def _cost(self, p: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Cost-to-go ``[B]`` along each row's path from ``p`` (inf where none)."""
        out = np.full(p.shape[0], math.inf)
        for i, rest in enumerate(self._rest):
            if rest is not None and self._paths[i] is not None:
                k = int(self._k[i])
                last = k == len(rest) - 1
                out[i] = max(np.linalg.norm(t[i] - p[i]) - self.goal_radius, 0.0) if last else (
                    np.linalg.norm(self._wp[i] - p[i]) + rest[k])  # fmt: skip
        return out

    # ------------------------------------------------------------------ acting
    def forward(self, td: TensorDictBase) -> TensorDictBase:
        """Read ``position``, ``target`` ``[..., 2]``, ``obstacles`` ``[..., K, 4]`` (and ``steps``); write
        ``action``, ``expert_action`` and ``expert_cost_to_go`` (see the class docstring)."""
        pos, tgt = td.get("position"), td.get("target")
        lead = pos.shape[:-1]
        pos, tgt = pos.reshape(-1, 2), tgt.reshape(-1, 2)
        obs = td.get("obstacles").reshape(pos.shape[0], -1, 4)
        p, t = pos.double().cpu().numpy(), tgt.double().cpu().numpy()
        off = obstacle_offsets(obs, self.parts.tables)
        steps = td.get("steps", None)
        new = np.zeros(p.shape[0], dtype=bool) if steps is None else steps.reshape(-1).cpu().numpy() == 0
        if self.obstacle_speed > 0:
            self._follow_moving(p, t, new, off.float().cpu())
        else:
            self._follow(p, t, new)
        held = np.asarray([x is not None for x in self._paths], dtype=bool)
        wp_np = np.where(held[:, None], self._wp, t)  # no path at all: head for the target
        self.last_waypoint = torch.as_tensor(wp_np, dtype=torch.float32)  # [B, 2] (read by the steering expert)
        cost_np = self._cost(p, t)
        offset = torch.as_tensor(wp_np, dtype=torch.float32) - pos.float().cpu()
        moving = off if self.obstacle_speed > 0 else None
        if self.label == "along_path" and self.action_mode == "continuous":
            offset = self._along_path(p, held, offset, moving)
        clean, k = self._actions(pos.float().cpu(), offset, moving)
        if self.action_mode == "continuous":
            act = self._safe_dart(pos.float().cpu(), clean, dart(clean, self.noise, self.rng, None), moving)
            td.set("action", act.reshape(*lead, 2).to(pos.device))
            td.set("expert_action", clean.reshape(*lead, 2).to(pos.device))
        else:
            assert k is not None
            noisy = dart(k, self.noise, self.rng, self.headings.shape[0])
            act = self._safe_dart(pos.float().cpu(), k, noisy, moving)
            td.set("action", act.reshape(lead).to(pos.device))
            td.set("expert_action", k.reshape(lead).to(pos.device))
        td.set("expert_cost_to_go", torch.as_tensor(cost_np, dtype=torch.float32).reshape(lead).to(pos.device))
        return td

    def _safe_dart(
        self, pos: torch.Tensor, clean: torch.Tensor, noisy: torch.Tensor, off: torch.Tensor | None
    ) -> torch.Tensor:
        """The executed action: DART's ``noisy`` one, or the ``clean`` one where the noisy step could enter an
        obstacle (grown by the robot radius; moving: at their speed): noise explores around the path, never
        into an obstacle (the clean step is the planned, collision-free one)."""
        if self.noise <= 0:
            return noisy
        step = noisy * self.step_length if self.action_mode == "continuous" else self.headings[noisy] * self.step_length
        speed = self.obstacle_speed if off is not None else 0.0
        bad = self._blocked(pos, step[:, None], off, self.robot_radius + PAD / 2, speed)[:, 0]
        return torch.where(bad.reshape(-1, *([1] * (noisy.dim() - 1))), clean, noisy)

    def _blocked(
        self, pos: torch.Tensor, moves: torch.Tensor, off: torch.Tensor | None, grow: float, speed: float = 0.0
    ) -> torch.Tensor:
        """``[B, M]``: moves ``[B, M, 2]`` that can enter an obstacle grown by ``grow`` (at offsets ``off``,
        moving at most ``speed``)."""
        t, pg = self.parts.tables, self.parts.geometry
        dev = t.planes.device
        o = None if off is None else off.to(dev)
        return moves_blocked(pos.to(dev), moves.to(dev), o, t, pg, grow, speed).cpu()

    def _actions(
        self, pos: torch.Tensor, offset: torch.Tensor, off: torch.Tensor | None
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The clean continuous action ``[B, 2]`` and (discrete) heading ``[B]`` from the planned ``offset``."""
        r = self.robot_radius
        if self.label_noise > 0:  # expert.kind=noisy: turned, unless the turned step hits something
            turned = rotate(offset, torch.randn(pos.shape[0], generator=self.rng) * self.label_noise)
            step = turned / (turned.norm(dim=-1, keepdim=True) / self.step_length).clamp(min=1.0)
            bad = self._blocked(pos, step[:, None], off, r)[:, 0]
            offset = torch.where(bad.unsqueeze(-1), offset, turned)
        clean = offset / self.step_length
        clean = clean / clean.norm(dim=-1, keepdim=True).clamp(min=1.0)
        if self.snap is not None:
            clean = self.snap[self._best(pos, offset, off, self.snap)]
        # the step to the waypoint, or (moving obstacles; or a robot that drifted next to a corner its leg
        # cuts) the nearest safe fan move: a label never steps into an obstacle
        clean = self._safe(pos, clean * self.step_length, off) / self.step_length
        k = self._best(pos, offset, off, self.headings) if self.action_mode == "discrete" else None
        return clean, k

    def _best(
        self, pos: torch.Tensor, offset: torch.Tensor, off: torch.Tensor | None, heads: torch.Tensor
    ) -> torch.Tensor:
        """The heading of ``heads`` ``[H, 2]`` best aligned with ``offset`` ``[B, 2]`` whose full step enters no
        obstacle (moving: grown by their speed); ``[B]`` int64."""
        steps = (heads * self.step_length).expand(pos.shape[0], -1, -1)
        hit = self._blocked(pos, steps, off, self.robot_radius, self.obstacle_speed if off is not None else 0.0)
        score = (heads.unsqueeze(0) * offset.unsqueeze(1)).sum(-1) / offset.norm(dim=-1, keepdim=True).clamp(min=1e-9)
        return torch.where(hit, torch.full_like(score, -10.0), score).argmax(-1)

    def _safe(self, pos: torch.Tensor, step: torch.Tensor, off: torch.Tensor | None) -> torch.Tensor:
        """``step`` ``[B, 2]``, or where it can enter an obstacle (moving: at their speed; ``off`` None: static,
        :func:`~rsac_rl.safety.polygon_moves.moves_blocked`) the safe fan move closest to it, or no move
        (always safe)."""
        grow, speed = self.robot_radius + 1e-3, self.obstacle_speed if off is not None else 0.0
        bad = self._blocked(pos, step[:, None], off, grow, speed)[:, 0]
        if not bad.any():
            return step
        idx = bad.nonzero().squeeze(-1)
        cand = (self._fan * self.step_length).expand(len(idx), -1, -1)
        hit = self._blocked(pos[idx], cand, None if off is None else off[idx], grow, speed)
        dist = (cand - step[idx, None]).norm(dim=-1).masked_fill(hit, math.inf)
        best = dist.argmin(-1)
        chosen = torch.where(hit.all(-1)[:, None], 0.0, cand[torch.arange(len(idx)), best])
        step = step.clone()
        step[idx] = chosen
        return step
