"""Replay buffer construction: [robots, time] storage, n-step returns, optional prioritized sampling.

Data flow: the collector yields batches ``[N, T]`` (robots first, time last). ``buffer.extend(batch)``
runs the inverse ``MultiStepTransform`` along the time dim *per robot* (so n-step windows never cross
robots), then writes the transformed steps into a 2-D storage (``ndim=2``; TorchRL stores it as
``[capacity / N, N]`` and extends along time). ``buffer.sample()`` returns a flat ``[B]`` batch of
transitions with ``index [B, 2]`` (and ``priority_weight [B]`` for a prioritized buffer).

n-step entries (``n_step > 1``), per transition t with window length ``k <= n`` (cut at the first
``done`` inside the window):

* ``("next", "reward")`` = ``sum_{i<k} gamma**i r_{t+i}`` (the raw reward is kept in
  ``("next", "original_reward")``),
* ``steps_to_next_obs`` = k and ``gamma`` = gamma**k,
* every other ``("next", *)`` entry (observation, terminated, done, truncated) is taken from step
  ``t+k-1``, so ``("next", "observation")`` is ``s_{t+k}``.

The losses' TD(0) estimator then bootstraps with ``gamma**steps_to_next_obs * (1 - terminated)``; build
them with the same gamma. ``done_keys=["done", "truncated"]`` is required in TorchRL 0.14.1: with the
default ``done_keys`` the transform leaves ``("next", "terminated")`` at step t, and a window that reaches a
termination bootstraps from the terminal state. Keep ``"terminated"`` out of ``done_keys`` so that it is
gathered from ``t+k-1``. Extend with unflattened ``[N, T]`` data; the transform holds back the last n
steps of each extend until the next one (so the first extend stores ``T - n`` steps per robot).
"""

from __future__ import annotations

import weakref
from pathlib import Path

import torch
from torchrl.data import (
    LazyMemmapStorage,
    LazyTensorStorage,
    PrioritizedSampler,
    TensorDictPrioritizedReplayBuffer,
    TensorDictReplayBuffer,
)
from torchrl.envs.transforms import MultiStepTransform

__all__ = ["PRIORITY_KEY", "anneal_beta", "make_replay_buffer"]

PRIORITY_KEY = "td_error"
MULTISTEP_DONE_KEYS = ["done", "truncated"]

# initial beta of every prioritized sampler built here (for anneal_beta), without touching torchrl objects
_BETA_START: weakref.WeakKeyDictionary[PrioritizedSampler, float] = weakref.WeakKeyDictionary()


def make_replay_buffer(
    capacity: int,
    batch_size: int | None,
    n_step: int = 1,
    gamma: float = 0.99,
    prioritized: bool = False,
    alpha: float = 0.7,
    beta: float = 0.5,
    num_envs: int = 1,
    scratch_dir: str | Path | None = None,
    device: str | torch.device = "cpu",
    *,
    eps: float = 1e-6,
    prefetch: int | None = None,
) -> TensorDictReplayBuffer:
    """Build the off-policy replay buffer.

    Args:
        capacity: maximum number of stored transitions (frames, all robots together); rounded up to a
            multiple of ``num_envs``.
        batch_size: transitions per ``sample()``; None: every ``sample(n)`` names its size (as
            :class:`~rsac_rl.data.batches.MixedBatches` does; TorchRL warns when a call overrides a given one).
            ``prefetch`` needs one.
        n_step: n of the n-step return; ``1`` adds no transform.
        gamma: discount of the n-step return (must equal the loss' value-estimator gamma).
        prioritized: proportional prioritized replay (Schaul et al. 2016) on ``"td_error"``.
        alpha: priority exponent.
        beta: initial importance-sampling exponent (anneal with :func:`anneal_beta`).
        num_envs: number of robots N per extended batch ``[N, T]``.
        scratch_dir: memory-map the storage in this folder (``LazyMemmapStorage``); ``None``: in RAM.
        device: storage device (``LazyTensorStorage`` only; memmap storage lives on CPU).
        eps: priority floor added to ``|td_error|``.
        prefetch: number of batches prefetched in background threads (``None``: off).

    Returns:
        A ``TensorDictReplayBuffer`` (uniform) or ``TensorDictPrioritizedReplayBuffer`` with
        ``priority_key="td_error"``; after a loss call, ``buffer.update_tensordict_priority(sample)``.
    """
    if capacity < 1 or (batch_size is not None and batch_size < 1) or n_step < 1 or num_envs < 1:
        raise ValueError(
            f"capacity, batch_size, n_step and num_envs must be >= 1, got {capacity}, {batch_size}, "
            f"{n_step}, {num_envs}"
        )
    capacity = -(-capacity // num_envs) * num_envs
    if scratch_dir is not None:
        storage = LazyMemmapStorage(capacity, scratch_dir=str(scratch_dir), ndim=2, existsok=True)
    else:
        storage = LazyTensorStorage(capacity, device=device, ndim=2)
    transform = (
        MultiStepTransform(n_steps=n_step, gamma=gamma, done_keys=list(MULTISTEP_DONE_KEYS)) if n_step > 1 else None
    )
    common = dict(storage=storage, transform=transform, batch_size=batch_size, prefetch=prefetch)
    if prioritized:
        buffer: TensorDictReplayBuffer = TensorDictPrioritizedReplayBuffer(
            alpha=alpha, beta=beta, eps=eps, priority_key=PRIORITY_KEY, **common
        )
        _BETA_START[buffer.sampler] = float(beta)
    else:
        buffer = TensorDictReplayBuffer(priority_key=PRIORITY_KEY, **common)
    return buffer


def anneal_beta(
    buffer: TensorDictReplayBuffer,
    frac: float,
    beta_start: float | None = None,
    beta_end: float = 1.0,
) -> float | None:
    """Linearly anneal the IS exponent: ``beta = beta_start + frac * (beta_end - beta_start)``.

    ``frac`` (training progress) is clipped to ``[0, 1]``; ``beta_start`` defaults to the buffer's initial
    beta. Returns the new beta, or ``None`` for a uniform buffer (no-op).
    """
    sampler = buffer.sampler
    if not isinstance(sampler, PrioritizedSampler):
        return None
    if beta_start is None:
        beta_start = _BETA_START.setdefault(sampler, float(sampler.beta))
    frac = min(max(float(frac), 0.0), 1.0)
    new_beta = beta_start + frac * (beta_end - beta_start)
    sampler.beta = new_beta
    return new_beta
