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

from rsac_rl import torchrl_compat as compat
from rsac_rl.envs import FieldEnv

__all__ = ["capture", "restore"]


def _clone(td: TensorDictBase | None) -> TensorDictBase | None:
    return None if td is None else td.clone()


def capture(env: FieldEnv, collector: Collector, replay: ReplayBuffer, expert: Any | None) -> dict[str, Any]:
    """The rollout state of a run between two collector batches (plain tensors and TensorDicts)."""
    nstep = compat.multistep_transform(replay)
    state = {
        **env.rollout_state(),
        "carrier": compat.collector_carrier(collector).clone(),
        "traj_pool": compat.traj_pool_state(collector),
        "nstep_buffer": _clone(compat.multistep_buffer(nstep)) if nstep is not None else None,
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
    fresh, carrier = compat.collector_carrier(collector), saved["carrier"]
    missing = set(fresh.keys(True, True)) - set(carrier.keys(True, True))
    if missing:  # a layout change (a transform, a config key) would leave these at their reset values
        raise ValueError(f"the saved rollout state lacks {sorted(map(str, missing))}: resume with resume=false")
    fresh.update(carrier.select(*fresh.keys(True, True)))
    compat.load_traj_pool_state(collector, saved["traj_pool"])
    nstep = compat.multistep_transform(replay)
    if nstep is not None:
        compat.set_multistep_buffer(nstep, _clone(saved["nstep_buffer"]))
    rng = getattr(expert, "rng", None)
    if saved["expert_rng"] is not None and isinstance(rng, torch.Generator):
        rng.set_state(saved["expert_rng"])
