"""Sensor and actuation noise and latency (``env.noise.*``), as pure tensor math on draws made outside.

Per step and robot the env draws ``2R + 5`` standard normals ``z`` (:data:`draw_count`) and the step reads:

- ``lidar_std``: each reading ``+ lidar_std * z`` (clipped to ``[0, lidar_range]``);
- ``lidar_dropout``: each ray returns nothing (reads ``lidar_range``) with this probability;
- ``pose_std`` / ``heading_std``: the position (per axis) and heading the policy observes are off by
  ``std * z`` (i.i.d. per step: a localisation error, not a drift);
- ``action_std``: the executed action is ``a + action_std * z`` (per component, clipped to ``[-1, 1]``);
- ``latency_steps``: the action executes ``k`` steps late (the first ``k`` steps of an episode stand still).

Every Gaussian is truncated at 3 standard deviations (``z`` clipped to ``[-3, 3]``), so errors are bounded
(what the shield's guarantee needs): a pose error is at most :func:`pose_bound`, a heading error at most
``3 heading_std``. With ``randomize`` (domain randomisation for training) each episode draws each level
uniformly from ``[0, level]`` (latency: an integer in ``0..latency_steps``), held in the state's
``noise_scale`` ``[N, 6]`` (fractions of the levels; ones without ``randomize``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import torch

__all__ = ["NoiseSpec", "actuate", "draw_count", "make_noise", "pose_bound", "sense"]

_CLIP = 3.0


@dataclass(frozen=True)
class NoiseSpec:
    """The levels of ``env.noise`` (hashable: a compiled step specialises on them)."""

    lidar_std: float = 0.0
    lidar_dropout: float = 0.0
    pose_std: float = 0.0
    heading_std: float = 0.0
    action_std: float = 0.0
    latency_steps: int = 0
    randomize: bool = False

    @property
    def active(self) -> bool:
        """Whether any noise or latency is on."""
        return any(getattr(self, f.name) for f in fields(self) if f.name != "randomize")


def make_noise(noise: Mapping[str, Any] | NoiseSpec | None) -> NoiseSpec | None:
    """The :class:`NoiseSpec` of an ``env.noise`` mapping, None when everything is off; ValueError on bad values."""
    if isinstance(noise, NoiseSpec):
        spec = noise
    else:
        kw = dict(noise or {})
        names = [f.name for f in fields(NoiseSpec)]
        unknown = set(kw) - set(names)
        if unknown:
            raise ValueError(f"env.noise has no key(s) {sorted(unknown)}; keys: {names}")
        spec = NoiseSpec(**{k: (bool(v) if k == "randomize" else int(v) if k == "latency_steps" else float(v))
                            for k, v in kw.items()})  # fmt: skip
    for f in fields(spec):
        v = getattr(spec, f.name)
        if f.name != "randomize" and (not math.isfinite(v) or v < 0):
            raise ValueError(f"env.noise.{f.name} must be >= 0, got {v}")
    if spec.lidar_dropout >= 1:
        raise ValueError(f"env.noise.lidar_dropout is a probability in [0, 1), got {spec.lidar_dropout}")
    return spec if spec.active else None


def draw_count(rays: int) -> int:
    """Standard normals one robot's step reads: ``R`` lidar, ``R`` dropout, 2 pose, 1 heading, 2 action."""
    return 2 * rays + 5


def pose_bound(spec: NoiseSpec | None) -> float:
    """The largest position error the policy can observe (``3 sqrt(2) pose_std``: both axes at 3 std)."""
    return 0.0 if spec is None else _CLIP * math.sqrt(2.0) * spec.pose_std


def draw_scale(spec: NoiseSpec, m: int, rng: torch.Generator, device: torch.device | str) -> torch.Tensor:
    """Each of ``m`` new episodes' ``noise_scale`` ``[m, 6]``: ones, or uniform fractions with ``randomize``
    (the latency's a multiple of ``1 / latency_steps``)."""
    if not spec.randomize:
        return torch.ones(m, 6, device=device)
    s = torch.rand(m, 6, generator=rng, device=device)
    if spec.latency_steps:
        k = torch.randint(0, spec.latency_steps + 1, (m,), generator=rng, device=device)
        s[:, 5] = k.float() / spec.latency_steps
    return s


def actuate(
    action: torch.Tensor,
    queue: torch.Tensor,
    z: torch.Tensor,
    scale: torch.Tensor,
    spec: NoiseSpec,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The executed actions ``[N, 2]`` and the new queue ``[N, L, 2]`` from the policy's ``action`` ``[N, 2]``,
    the queue of the last ``L = latency_steps`` actions (oldest first), the action draws ``z`` ``[N, 2]`` and
    ``scale`` ``[N, 6]``."""
    a = action.to(torch.float32)
    lag = spec.latency_steps
    if lag:
        hist = torch.cat([queue, a[:, None]], 1)  # [N, L + 1, 2]
        k = (scale[:, 5] * lag).round().long()  # this robot's latency
        a = hist.gather(1, (lag - k)[:, None, None].expand(-1, 1, 2)).squeeze(1)
        queue = hist[:, 1:].clone(memory_format=torch.contiguous_format)  # contiguous: a compiled step's input
    if spec.action_std:
        a = (a + (spec.action_std * scale[:, 4:5]) * z.clamp(-_CLIP, _CLIP)).clamp(-1.0, 1.0)
    return a, queue


def sense(
    lidar: torch.Tensor,
    position: torch.Tensor,
    heading: torch.Tensor | None,
    z: torch.Tensor,
    scale: torch.Tensor,
    spec: NoiseSpec,
    max_range: float,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """What the robot perceives: lidar ``[N, R]``, position ``[N, 2]`` and heading ``[N]`` (or None) with the
    noise of ``spec``, from the true values and the draws ``z`` ``[N, 2R + 5]``."""
    r = lidar.shape[1]
    zc = z.clamp(-_CLIP, _CLIP)
    if spec.lidar_std:
        lidar = (lidar + (spec.lidar_std * scale[:, 0:1]) * zc[:, :r]).clamp(0.0, max_range)
    if spec.lidar_dropout:
        dropped = torch.special.ndtr(z[:, r : 2 * r]) < spec.lidar_dropout * scale[:, 1:2]
        lidar = torch.where(dropped, max_range, lidar)
    if spec.pose_std:
        position = position + (spec.pose_std * scale[:, 2:3]) * zc[:, 2 * r : 2 * r + 2]
    if heading is not None and spec.heading_std:
        heading = heading + (spec.heading_std * scale[:, 3]) * zc[:, 2 * r + 2]
    return lidar, position, heading
