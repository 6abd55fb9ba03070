"""The expert on generated real fields (:class:`~rsac_rl.envs.field_slots.GeneratedFieldEnv`): each row is
labelled by the :class:`~rsac_rl.planning.polygon_expert.PolygonExpert` of its own field, picked by the row's
``layout_seed``.

Rows of one field are handed to that field's expert together, in their order; the env's rows of a slot are
contiguous and keep their order, so a slot's expert keeps its paths between steps as on a fixed field. An
arbitrary batch (a flattened replay batch for ``algo.bc_online``) works too: the polygon expert checks every
cached path before it follows it.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import TYPE_CHECKING, Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

from rsac_rl.planning.polygon_expert import FAST_CIRCLE_SIDES, PolygonExpert

if TYPE_CHECKING:
    from rsac_rl.envs.field_slots import GeneratedFieldEnv

__all__ = ["SlotExpert"]

#: Field experts kept (least recently used dropped): a few generations of the env's slots.
_KEPT = 256


class SlotExpert(TensorDictModuleBase):
    """Per-field :class:`PolygonExpert` s of a generated-fields env.

    Args:
        env: the :class:`~rsac_rl.envs.field_slots.GeneratedFieldEnv` (its fields by seed: ``env_for_seed``).
        kwargs: :meth:`PolygonExpert.for_env`'s (clearance, noise, seed, label_noise, snap_headings); each
            field's expert draws its DART noise from ``seed`` plus the field seed.

    TensorDict contract: :class:`PolygonExpert`'s, and reads ``layout_seed`` ``[B, 1]`` (which field).
    """

    def __init__(self, env: GeneratedFieldEnv, **kwargs: Any) -> None:
        super().__init__()
        self.env = env
        self.seed = int(kwargs.pop("seed", 0))
        self.kwargs = kwargs  # the rest, for every field's expert
        self.action_mode = env.action_mode
        self._experts: OrderedDict[int, PolygonExpert] = OrderedDict()
        self.in_keys = ["position", "target", "obstacles", "layout_seed"]
        self.out_keys = ["action", "expert_action", "expert_cost_to_go"]

    @classmethod
    def for_env(cls, env: GeneratedFieldEnv, **kwargs: Any) -> SlotExpert:
        """The expert of ``env`` (``kwargs`` as the class's)."""
        return cls(env, **kwargs)

    def expert(self, seed: int) -> PolygonExpert:
        """The expert of field ``seed`` (built once, kept while recently used)."""
        e = self._experts.get(seed)
        if e is None:
            sub = self.env.env_for_seed(seed)
            kw = {"circle_sides": FAST_CIRCLE_SIDES, **self.kwargs}
            e = self._experts[seed] = PolygonExpert.for_env(sub, seed=self.seed + seed, **kw)
            if len(self._experts) > _KEPT:
                self._experts.popitem(last=False)
        self._experts.move_to_end(seed)
        return e

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        """Label (and act for) every row with its field's expert; returns ``td`` with ``action``,
        ``expert_action`` and ``expert_cost_to_go`` written."""
        lead = td.batch_size
        flat = td.reshape(-1)
        seeds = flat.get("layout_seed").reshape(-1)
        n = seeds.shape[0]
        pos = flat.get("position")
        cols: dict[str, torch.Tensor] = {}
        wp = torch.zeros(n, 2)
        for s in seeds.unique().tolist():
            rows = (seeds == s).nonzero().squeeze(-1)
            e = self.expert(int(s))
            k = int(e.parts.tables.base.shape[0])
            sub = flat.select("position", "target", "obstacles", *(("steps",) if "steps" in flat.keys() else ()))[rows]
            sub.set("obstacles", sub.get("obstacles")[:, :k])
            e(sub)
            wp[rows] = e.last_waypoint
            for key in self.out_keys:
                v = sub.get(key)
                if key not in cols:
                    cols[key] = v.new_zeros((n, *v.shape[1:]))
                cols[key][rows] = v
        self.last_waypoint = wp  # [B, 2]: each row's next path vertex (read by the steering expert)
        for key, v in cols.items():
            td.set(key, v.reshape(*lead, *v.shape[1:]).to(pos.device))
        return td
