"""New episodes' first states, drawn many at a time: what :class:`~rsac_rl.envs.field_env.FieldEnv` resets
robots to.

A reset of ``M`` robots used to sample ``M`` fields, starts, targets and lidar readings with ~100 small
tensor ops whatever ``M`` (a few robots finish each step), which cost a batched env about a quarter of its
step. :class:`EpisodePool` draws them for many episodes in one vectorised call and hands out rows in order,
so a reset is a few copies. The episodes come from the env's own generator (which also draws the moving
obstacles' directions) in pool-sized batches, so what a seeded env draws depends on its seed and on its
sequence of steps and resets, as before; robots take the rows in the order they finish (lowest index first).
"""

from __future__ import annotations

from collections.abc import Callable

import torch

__all__ = ["EpisodePool"]


class EpisodePool:
    """First states of future episodes, ``size`` drawn at a time by ``draw`` (the first batch: as many as
    the first :meth:`take` asks for).

    Args:
        draw: ``draw(m)`` returns ``m`` new episodes as a dict of ``[m, ...]`` tensors (the env's generator).
        size: episodes drawn per refill (a refill keeps the rows not handed out yet, first).
    """

    def __init__(self, draw: Callable[[int], dict[str, torch.Tensor]], size: int) -> None:
        if size < 1:
            raise ValueError(f"size must be >= 1, got {size}")
        self._draw, self.size = draw, size
        self._rows: dict[str, torch.Tensor] | None = None
        self._next = 0

    def clear(self) -> None:
        """Drop the rows drawn so far (after the env is re-seeded)."""
        self._rows, self._next = None, 0

    def _available(self) -> int:
        return 0 if self._rows is None else next(iter(self._rows.values())).shape[0] - self._next

    def take(self, m: int) -> dict[str, torch.Tensor]:
        """The next ``m`` episodes, ``[m, ...]`` per key. If fewer are left, ``max(size, m)`` more are drawn
        first — or exactly ``m`` by the first take after construction or :meth:`clear`, so the first reset
        of a (re-)seeded env draws what a reset of ``m`` robots drew without a pool (an evaluation's
        episodes, for one, are the same as before pools)."""
        if m == 0 and self._rows is None:  # nothing to hand out, and the first real take still draws exactly
            return self._draw(0)
        if self._available() < m:
            count = m if self._rows is None else max(self.size, m)
            new = {k: v.contiguous() for k, v in self._draw(count).items()}
            if self._rows is not None:
                new = {k: torch.cat([v[self._next :], new[k]]) for k, v in self._rows.items()}
            self._rows, self._next = new, 0
        start, self._next = self._next, self._next + m
        return {k: v[start : self._next] for k, v in self._rows.items()}  # type: ignore[union-attr]
