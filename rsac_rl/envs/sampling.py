"""Random collision-free starts and targets, and seeded random fields, drawn per episode by
:class:`~rsac_rl.envs.field_env.FieldEnv`.

Vectorised rejection sampling from the env's own generator (the global torch RNG is never touched), so a
seeded env draws the same points whatever else runs; random fields come from a tensor cache gathered by
seed in one indexing op (each field is built once, by :func:`~rsac_rl.envs.layouts.random_layout`).
"""

from __future__ import annotations

import torch

from rsac_rl.envs.geometry import inflate, points_in_boxes
from rsac_rl.envs.layouts import RandomLayoutSpec, random_layout

__all__ = ["LayoutCache", "sample_free_points"]

#: Seed ranges up to this size are cached as one dense tensor; larger ones per seed.
_DENSE_SEEDS = 1 << 16


class LayoutCache:
    """The obstacles of the random fields ``seed in [low, high)`` of ``spec``, built once per seed.

    ``obstacles(seeds)`` maps ``[M]`` int64 seeds to ``[M, K, 4]`` float32 (CPU) by one gather from a dense
    ``[high - low, K, 4]`` cache (ranges up to ``2**16`` seeds; larger ranges keep a per-seed dict).
    """

    def __init__(self, spec: RandomLayoutSpec, seeds: tuple[int, int]) -> None:
        self.spec, (self.low, self.high) = spec, seeds
        self.dense = self.high - self.low <= _DENSE_SEEDS
        n = self.high - self.low if self.dense else 0
        self._table = torch.zeros(n, spec.num_obstacles, 4)
        self._filled = torch.zeros(n, dtype=torch.bool)
        self._rows: dict[int, torch.Tensor] = {}

    def _build(self, seed: int) -> torch.Tensor:
        return random_layout(seed, self.spec).obstacle_tensor().reshape(self.spec.num_obstacles, 4)

    def obstacles(self, seeds: torch.Tensor) -> torch.Tensor:
        """``[M, K, 4]`` obstacles of the fields ``seeds`` ``[M]`` (on the CPU)."""
        seeds = seeds.cpu()
        if not self.dense:
            for s in seeds.tolist():
                if s not in self._rows:
                    self._rows[s] = self._build(s)
            rows = [self._rows[s] for s in seeds.tolist()]
            return torch.stack(rows) if rows else self._table.new_zeros(0, self.spec.num_obstacles, 4)
        rel = seeds - self.low
        missing = rel[~self._filled[rel]].unique()
        for r in missing.tolist():
            self._table[r] = self._build(r + self.low)
        self._filled[missing] = True
        return self._table[rel]


#: Candidates drawn per point and round.
_CANDIDATES = 32
#: Rounds of rejection sampling before giving up.
_ROUNDS = 100


def _snap_to_edges(cand: torch.Tensor, field: torch.Tensor, prob: float, rng: torch.Generator) -> torch.Tensor:
    """Move a share ``prob`` of the candidates ``[m, C, 2]`` onto a random wall of the field."""
    u = torch.rand(*cand.shape[:-1], 3, generator=rng, device=cand.device)
    snap = u[..., 0] < prob
    axis = (u[..., 1] < 0.5).long()  # which coordinate goes to the wall
    wall = torch.where(u[..., 2] < 0.5, 0.0, field[axis])
    snapped = cand.scatter(-1, axis.unsqueeze(-1), wall.unsqueeze(-1))
    return torch.where(snap.unsqueeze(-1), snapped, cand)


def sample_free_points(
    boxes: torch.Tensor,
    avoid: torch.Tensor | None,
    field: torch.Tensor,
    rng: torch.Generator,
    robot_radius: float,
    min_distance: float,
    edge_prob: float = 0.0,
) -> torch.Tensor:
    """One collision-free point per row of ``boxes``, by vectorised rejection sampling.

    Args:
        boxes: ``[M, K, 4]`` obstacles ``(x, y, w, h)``; a point keeps ``robot_radius + 1`` from each.
        avoid: ``[M, 2]`` points (the starts, when drawing targets) or None (drawing starts).
        field: ``[2]`` (width, height); rng: the generator drawn from.
        min_distance: a point is at least this far from its row of ``avoid`` (ignored without ``avoid``).
        edge_prob: share of the points (with ``avoid`` only) put on the field's boundary.

    Returns:
        ``[M, 2]`` points, float32 on ``field``'s device.

    Raises:
        RuntimeError: a row found no free point in ``_ROUNDS`` rounds.
    """
    dev = field.device
    M = boxes.shape[0]
    out = torch.zeros(M, 2, device=dev)
    todo = torch.ones(M, dtype=torch.bool, device=dev)
    grown = inflate(boxes, robot_radius + 1.0)
    for _ in range(_ROUNDS):
        idx = todo.nonzero().squeeze(-1)
        if idx.numel() == 0:
            return out
        cand = torch.rand(idx.numel(), _CANDIDATES, 2, generator=rng, device=dev) * field
        if avoid is not None and edge_prob > 0:  # targets: some on the boundary
            cand = _snap_to_edges(cand, field, edge_prob, rng)
        ok = ~points_in_boxes(cand, grown[idx].unsqueeze(1)).any(-1)  # [m, C]
        if avoid is not None:
            ok &= (cand - avoid[idx].unsqueeze(1)).norm(dim=-1) >= min_distance
        has = ok.any(-1)
        first = ok.float().argmax(-1)
        chosen = cand[torch.arange(idx.numel()), first]
        out[idx[has]] = chosen[has]
        todo[idx[has]] = False
    raise RuntimeError("could not sample a collision-free start/target point in 100 rounds")
