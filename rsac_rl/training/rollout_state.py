"""What a run needs beyond ``state.pt``'s networks, replay and RNGs to resume *mid-episode*, so that a resumed run
continues the uninterrupted one bit for bit: the env's robots and obstacles where they are, the collector's
carrier (the current observations, episode reward sums, ``is_init``), its trajectory counter, the n-step
transform's held-back last steps, and the online expert's generator (``algo.bc_online``).

:func:`capture` runs at a checkpoint between two collector batches; :func:`restore` runs after a resumed run
builds its collector (and re-seeds the env, as every run does), just before the first batch. A ``state.pt``
without it (older code) resumes with fresh episodes, as before.
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.data import ReplayBuffer
from torchrl.envs.transforms import MultiStepTransform

from rsac_rl.envs import FieldEnv

__all__ = ["capture", "restore"]


def _nstep(replay: ReplayBuffer) -> MultiStepTransform | None:
    transform = getattr(replay, "_transform", None)
    for t in transform if transform is not None else ():
        if isinstance(t, MultiStepTransform):
            return t
    return None


def _clone(td: TensorDictBase | None) -> TensorDictBase | None:
    return None if td is None else td.clone()


def capture(env: FieldEnv, collector: Collector, replay: ReplayBuffer, expert: Any | None) -> dict[str, Any]:
    """The rollout state of a run between two collector batches (plain tensors and TensorDicts)."""
    nstep = _nstep(replay)
    state = {
        **env.rollout_state(),
        "carrier": collector._carrier.clone(),
        "traj_pool": collector._traj_pool.state_dict() if getattr(collector, "track_traj_ids", False) else None,
        "nstep_buffer": _clone(nstep._buffer) if nstep is not None else None,
    }
    rng = getattr(expert, "rng", None)
    state["expert_rng"] = rng.get_state() if isinstance(rng, torch.Generator) else None
    return state


def restore(
    saved: dict[str, Any], env: FieldEnv, collector: Collector, replay: ReplayBuffer, expert: Any | None
) -> None:
    """Put back what :func:`capture` saved: the next batch continues the saved episodes."""
    env.load_rollout_state(saved)
    # the saved values of the entries the new carrier has (the env's outputs and the collector's ids): what the
    # last batch left beside them (its actions, its "next") is written anew by the next step, and the new
    # collector's buffers are built for this carrier's layout (its policy may differ: no random warm-up wrapper)
    fresh, carrier = collector._carrier, saved["carrier"]
    missing = set(fresh.keys(True, True)) - set(carrier.keys(True, True))
    if missing:  # a layout change (a transform, a config key) would leave these at their reset values
        raise ValueError(f"the saved rollout state lacks {sorted(map(str, missing))}: resume with resume=false")
    fresh.update(carrier.select(*fresh.keys(True, True)))
    if saved["traj_pool"] is not None and getattr(collector, "track_traj_ids", False):
        collector._traj_pool.load_state_dict(saved["traj_pool"])
    nstep = _nstep(replay)
    if nstep is not None:
        nstep._buffer = _clone(saved["nstep_buffer"])
    rng = getattr(expert, "rng", None)
    if saved["expert_rng"] is not None and isinstance(rng, torch.Generator):
        rng.set_state(saved["expert_rng"])
