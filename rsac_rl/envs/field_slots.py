"""Generated real fields, drawn anew as episodes end: :class:`GeneratedFieldEnv`.

``FieldEnv(layout="random", random_layout={"generator": "orchard", ...})`` (any of
:data:`~rsac_rl.fields.generators.FIELD_GENERATORS`) builds this env: the ``N`` robots are split evenly
into ``field_slots`` *slots* (contiguous rows), each slot a polygon :class:`~rsac_rl.envs.FieldEnv` of its
own generated field (``generated_field(generator, seed)``, the seed drawn from ``layout_seeds`` by the env's
generator). A slot's field is replaced by a newly drawn one at the first reset that restarts all of its
robots together: with one robot per slot (``field_slots >= N``) that is every episode, a new field per
episode as ``layout=random`` draws rectangle fields; with several, a slot older than ``slot_lifetime`` steps
(0: ``max_steps``) ends its robots' episodes as truncated (``done`` and ``truncated`` set, the step itself
taken in the old field), so the next reset draws its new field.

Why slots and not one batched step over many fields: every polygon table (pieces, edges, circles) would need a
per-robot field index in every gather of the step (:mod:`rsac_rl.envs.polygon_near`); a slot is the existing
polygon step, unchanged, run once per slot (``field_slots`` calls per step: worth it up to a few dozen).

Contract (as :class:`FieldEnv`'s): outputs ``[N, ...]``; ``obstacles`` ``[N, K, 4]`` padded with zero rows
to ``K = random_layout.num_obstacles`` (fields with more obstacles are not drawn); ``layout_seed`` ``[N, 1]``
is the field seed of each robot's slot (kind ``KINDS[seed % 3]`` for ``generator=fields``). Observations are
each field's own (positions normalised by its size). Not supported: ``compile=true``, fixed starts / targets.
"""

from __future__ import annotations

import logging
import math
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torchrl.envs import EnvBase

from rsac_rl.envs.field_env import FieldEnv
from rsac_rl.envs.layouts import RandomLayoutSpec, random_spec_dict
from rsac_rl.envs.physics import check_action, check_num_envs
from rsac_rl.envs.polygon_geometry import field_obstacle_count
from rsac_rl.fields import Field
from rsac_rl.fields.generators import FIELD_GENERATORS, generated_field
from rsac_rl.threads import configure_torch_threads

log = logging.getLogger(__name__)

__all__ = ["GeneratedFieldEnv"]

#: Draws of a field seed before giving up (a field with more obstacles than ``num_obstacles`` is drawn again).
_DRAWS = 100
#: Generated fields kept (they are small; the polygon tables are cached by :mod:`rsac_rl.envs.polygon_env`).
_FIELD_CACHE = 4096
#: Single-robot envs kept for fields no slot holds any more (expert labels of old replay rows).
_PROBE_CACHE = 64
#: FieldEnv's attributes every slot shares, copied from the first slot.
_SHARED = ("step_length", "goal_radius", "lidar_range", "dynamic", "obstacle_speed", "max_steps", "robot_radius",
           "action_mode", "num_headings", "lidar_rays", "min_target_distance", "edge_target_prob", "reward_cfg",
           "obs_dim", "_headings", "_ray_dirs", "_check_headings", "robot", "body_radius", "_public")  # fmt: skip


class GeneratedFieldEnv(FieldEnv):
    """``N`` robots on generated real fields, ``field_slots`` fields at a time (module docstring).

    Args: those of :class:`FieldEnv` (``layout="random"``, ``random_layout.generator`` a real-field
    generator; ``random_layout.num_obstacles`` caps the obstacles of a drawn field, ``field_slots`` and
    ``slot_lifetime`` as in the module docstring). ``start`` and ``target`` must be ``"random"``.

    Attributes: ``generator``, ``layout_seeds`` ``(low, high)``, ``slot_bounds`` (each slot's rows
    ``[a, b)``), ``slot_seeds`` (each slot's field seed), ``generated_fields`` (True).
    """

    generated_fields = True

    def __init__(
        self,
        num_envs: int = 1,
        layout: str = "random",
        random_layout: RandomLayoutSpec | Mapping[str, Any] | None = None,
        layout_seeds: Sequence[int] = (0, 10_000),
        seed: int | None = 0,
        device: str | torch.device = "cpu",
        threads: int | None = None,
        **kwargs: Any,
    ) -> None:
        configure_torch_threads(threads)
        check_num_envs(num_envs)
        spec = random_spec_dict(random_layout)
        self.generator = str(spec.get("generator"))
        if self.generator not in FIELD_GENERATORS:
            raise ValueError(f"GeneratedFieldEnv needs a real-field generator ({', '.join(FIELD_GENERATORS)})")
        for key in ("start", "target"):
            if kwargs.get(key, "random") != "random":
                raise ValueError(
                    f"env.{key} must be random on generated fields (each field has its own free space): "
                    "use env.start=random env.target=random (or +experiment=generalist_fields)"
                )
        lo, hi = (int(v) for v in layout_seeds)
        if not 0 <= lo < hi:
            raise ValueError(f"env.layout_seeds must be [low, high) with 0 <= low < high, got {layout_seeds}")
        EnvBase.__init__(self, device=device, batch_size=torch.Size([num_envs]))
        self.num_envs, self.layout_seeds, self.layout, self.random_layouts = num_envs, (lo, hi), None, True
        self.num_obstacles = int(spec.get("num_obstacles", 8))
        slots = max(1, min(int(spec.get("field_slots", 16)), num_envs))
        base, extra = divmod(num_envs, slots)
        ends = torch.tensor([base + (f < extra) for f in range(slots)]).cumsum(0).tolist()
        self.slot_bounds = list(zip([0, *ends[:-1]], ends, strict=True))
        self._sub_kw = {**kwargs, "start": "random", "target": "random", "device": device}
        self.rng = torch.Generator(device=device)
        self.rng.manual_seed(0 if seed is None else int(seed))
        self._fields: OrderedDict[int, Field] = OrderedDict()
        self._probes: OrderedDict[int, FieldEnv] = OrderedDict()
        self._build_slots()
        first = self._slots[0]
        if first.robot.active:
            raise ValueError(
                "env.robot.kinematics other than holonomic and env.noise are not supported on generated fields "
                "yet: use a fixed field (env.layout=FILE.geojson or KIND:SEED) or the rectangle layouts"
            )
        for name in _SHARED:
            setattr(self, name, getattr(first, name))
        self._start = self._target = None
        self.lifetime = int(spec.get("slot_lifetime", 0)) or int(self.max_steps)
        self.width = self.height = math.nan  # every field has its own size (describe(): the slots')
        self._td_batch = torch.Size([num_envs])
        self._make_specs()

    # ------------------------------------------------------------------ slots
    def field(self, seed: int) -> Field:
        """The generated field of ``seed`` (cached)."""
        f = self._fields.get(seed)
        if f is None:
            f = self._fields[seed] = generated_field(self.generator, seed)
            if len(self._fields) > _FIELD_CACHE:
                self._fields.popitem(last=False)
        return f

    def _draw_slot(self, f: int) -> None:
        """Slot ``f`` gets a newly drawn field (a fresh FieldEnv of its rows, not reset yet)."""
        lo, hi = self.layout_seeds
        for _ in range(_DRAWS):
            s = int(torch.randint(lo, hi, (1,), generator=self.rng, device=self.device))
            if field_obstacle_count(self.field(s)) <= self.num_obstacles:
                break
        else:
            raise RuntimeError(
                f"{_DRAWS} {self.generator} fields in a row had more than env.random_layout.num_obstacles="
                f"{self.num_obstacles} obstacles: raise it"
            )
        sub_seed = int(torch.randint(0, 2**62, (1,), generator=self.rng, device=self.device))
        self._put_slot(f, s, sub_seed)
        self._age[f], self._fresh[f] = 0, True

    def _put_slot(self, f: int, seed: int, sub_seed: int = 0) -> None:
        """Slot ``f`` holds a fresh FieldEnv of field ``seed`` (its rows, its own generator seed)."""
        a, b = self.slot_bounds[f]
        self._slots[f] = FieldEnv(num_envs=b - a, layout=self.field(seed), seed=sub_seed, **self._sub_kw)
        self.slot_seeds[f] = seed
        self._seed_rows[f] = torch.full((b - a, 1), seed, dtype=torch.long, device=self.device)

    def _build_slots(self) -> None:
        n = len(self.slot_bounds)
        self._slots: list[FieldEnv] = [None] * n  # type: ignore[list-item]
        self.slot_seeds, self._age, self._fresh = [0] * n, [0] * n, [True] * n
        self._seed_rows: list[torch.Tensor] = [None] * n  # type: ignore[list-item]
        for f in range(n):
            self._draw_slot(f)

    def env_for_seed(self, seed: int) -> FieldEnv:
        """A FieldEnv of field ``seed`` (the slot's that holds it, else a cached one-robot env): for its
        polygon tables (experts, shields)."""
        for f, s in enumerate(self.slot_seeds):
            if s == seed:
                return self._slots[f]
        env = self._probes.get(seed)
        if env is None:
            env = self._probes[seed] = FieldEnv(num_envs=1, layout=self.field(seed), **self._sub_kw)
            if len(self._probes) > _PROBE_CACHE:
                self._probes.popitem(last=False)
        return env

    def _join(self, parts: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
        """Per-slot dicts -> one ``[N, ...]`` dict (obstacles padded to ``K``, the slots' field seeds)."""
        out = {}
        for k in parts[0]:
            if k == "layout_seed":
                out[k] = torch.cat(self._seed_rows)
            elif k == "obstacles":
                out[k] = torch.cat([torch.nn.functional.pad(p[k], (0, 0, 0, self.num_obstacles - p[k].shape[1]))
                                    for p in parts])  # fmt: skip
            else:
                out[k] = torch.cat([p[k] for p in parts])
        return out

    @property
    def _s(self) -> dict[str, torch.Tensor]:  # type: ignore[override]
        return self._join([sub._s for sub in self._slots])

    # ------------------------------------------------------------------ FieldEnv's hooks
    def _use_compiled_step(self, compile: bool) -> None:
        if compile:
            raise ValueError("env.compile=true is not supported on generated fields (each slot steps eagerly)")
        self.compiled = False

    def _advance(self, action: torch.Tensor, checked: bool = False) -> dict[str, torch.Tensor]:
        if not checked:
            check_action(action, self.num_envs, self._check_headings)
        pairs = zip(self._slots, self.slot_bounds, strict=True)
        parts = [sub._advance(action[a:b], checked=True) for sub, (a, b) in pairs]
        out = self._join(parts)
        for f, (a, b) in enumerate(self.slot_bounds):
            self._age[f] += 1
            self._fresh[f] = False
            if self._age[f] >= self.lifetime:  # the slot's field is done: every robot there ends its episode
                out["truncated"][a:b] |= ~out["terminated"][a:b]
                out["done"][a:b] = True
        return out

    def _reset_rows(self, idx: torch.Tensor) -> torch.Tensor:
        idx = idx.sort().values
        obs = []
        for f, (a, b) in enumerate(self.slot_bounds):
            local = idx[(idx >= a) & (idx < b)] - a
            if not local.numel():
                continue
            if local.numel() == b - a and not self._fresh[f]:  # all its robots start again: a new field
                self._draw_slot(f)
            obs.append(self._slots[f]._reset_rows(local))
        return torch.cat(obs) if obs else torch.zeros(0, self.obs_dim, device=self.device)

    def _reset_outputs(self) -> dict[str, torch.Tensor]:
        return self._join([sub._reset_outputs() for sub in self._slots])

    def _set_seed(self, seed: int | None) -> None:
        self.rng.manual_seed(0 if seed is None else int(seed))
        self._build_slots()

    def rollout_state(self) -> dict[str, Any]:
        held = zip(self.slot_seeds, self._age, self._slots, strict=True)
        slots = [(s, age, sub.rollout_state()) for s, age, sub in held]
        return {"env_rng": self.rng.get_state(), "slots": slots, "fresh": list(self._fresh)}

    def load_rollout_state(self, saved: Mapping[str, Any]) -> None:
        for f, (s, age, sub_state) in enumerate(saved["slots"]):
            self._put_slot(f, s)
            self._slots[f].load_rollout_state(sub_state)
            self._age[f] = age
        self._fresh = list(saved["fresh"])
        self.rng.set_state(saved["env_rng"])

    def describe(self) -> dict[str, Any]:
        d = self._slots[0].describe()
        return {**d, "width": None, "height": None, "layout": f"random:{self.generator}"}
