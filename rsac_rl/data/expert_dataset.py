"""Offline expert experience (the paper's §3.2): roll the expert out in FieldEnv, save, load.

"One exploration, many uses": :func:`collect_expert_data` rolls the expert of ``expert.kind``
(:func:`~rsac_rl.planning.expert.make_expert`: the exact planner by default) out for many robots at once
(DART noise: the executed action is perturbed, the clean action is the label), and
:func:`save_dataset` writes the ``[robots, time]`` TensorDict as a TensorDict memmap directory plus a
``dataset.json`` describing the env it came from; :func:`load_dataset` reads it back (memory-mapped) and checks
it fits the env it will train.

Dataset keys (batch ``[N, T]``): ``observation``, ``action`` (executed), ``expert_action`` (label),
``position``, ``target``, ``layout_seed`` ``[N, T, 1]`` (the field each step ran in; -1 for a fixed layout),
``("next", observation / reward / done / terminated / truncated / position)``,
``episode_complete`` (the transition belongs to an episode that ended inside the rollout, so its Monte
Carlo return is exact).

CLI (:mod:`rsac_rl.cli.expert`): ``rsac-expert expert.frames=100000 env.target=random`` writes
``<run dir>/expert_dataset``.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict
from torchrl.envs.utils import ExplorationType, set_exploration_type

from rsac_rl.envs import FieldEnv
from rsac_rl.planning.expert import make_expert
from rsac_rl.progress import progress_bar

log = logging.getLogger(__name__)

_KEEP = ("observation", "action", "expert_action", "position", "target", "layout_seed")
_KEEP_NEXT = ("observation", "reward", "done", "terminated", "truncated", "position", "success", "collision")


@torch.no_grad()
def collect_expert_data(
    env_kwargs: dict[str, Any],
    frames: int,
    num_envs: int = 256,
    clearance: float = 5.0,
    noise: float = 0.3,
    random_starts: bool = True,
    seed: int = 0,
    progress: bool = True,
    behaviour: Any | None = None,
    kind: str = "exact",
    kind_noise: float = 0.0,
    headings: int = 8,
    label: str = "waypoint",
    fallback_clearances: Sequence[float] = (),
) -> TensorDict:
    """Roll the expert out for ``ceil(frames / num_envs)`` steps of ``num_envs`` robots.

    Args:
        env_kwargs: :class:`FieldEnv` keyword arguments (``num_envs`` is set here).
        frames: transitions wanted (rounded up to a multiple of ``num_envs``).
        clearance, noise: the expert's (see :class:`ExpertPolicy`).
        random_starts: start every episode at a random free point instead of ``env.start``.
        behaviour: DAgger (Ross et al. 2011): when given, this policy (e.g. the pre-trained actor, run in
            deterministic mode) chooses the executed ``action`` and the expert only labels the states it
            visits (``expert_action``), so the labels cover the learner's own mistakes.
        kind, kind_noise, headings, label, fallback_clearances: which expert (``expert.kind``; see
            :func:`~rsac_rl.planning.expert.make_expert`); ``exact`` is the planner.

    Returns:
        TensorDict ``[num_envs, T]`` (keys in the module docstring).
    """
    if frames < 1 or num_envs < 1:
        raise ValueError(f"expert.frames and expert.num_envs must be >= 1, got {frames}, {num_envs}")
    kw = {**env_kwargs, "num_envs": num_envs, "seed": seed}
    if random_starts:
        kw["start"] = "random"
    env = FieldEnv(**kw)
    expert = make_expert(kind, env, clearance, noise, seed, kind_noise=kind_noise, headings=headings, label=label,
                         fallback_clearances=fallback_clearances)  # fmt: skip
    T = -(-frames // num_envs)
    td = env.reset()
    steps = []
    desc = "expert demos" if behaviour is None else "DAgger rollout"
    for _ in progress_bar(range(T), desc=desc, unit="step", enabled=progress):
        expert(td)
        if behaviour is not None:
            label = td["expert_action"]
            with set_exploration_type(ExplorationType.DETERMINISTIC):
                behaviour(td)
            td["action"] = td["action"].to(label.dtype).reshape(label.shape)
        out, td = env.step_and_maybe_reset(td)
        row = out.select(*_KEEP, *(("next", k) for k in _KEEP_NEXT))
        steps.append(row)
    data = torch.stack(steps, dim=1)  # [N, T]
    data["episode_complete"] = _complete_mask(data["next", "done"].squeeze(-1))
    return data


def _complete_mask(done: torch.Tensor) -> torch.Tensor:
    """``[N, T]`` bool: the step belongs to an episode that ends within the rollout."""
    # a step is complete if some later-or-equal step of the same robot is done
    rev = done.flip(-1).cumsum(-1).flip(-1)
    return rev > 0


def mc_returns(data: TensorDict, gamma: float) -> torch.Tensor:
    """Discounted return-to-go ``[N, T]`` of each transition within its episode (0 after the rollout end)."""
    r = data["next", "reward"].squeeze(-1)
    done = data["next", "done"].squeeze(-1)
    g = torch.zeros_like(r)
    acc = torch.zeros(r.shape[0])
    for t in range(r.shape[1] - 1, -1, -1):
        acc = r[:, t] + gamma * acc * (~done[:, t]).float()
        g[:, t] = acc
    return g


def dataset_meta(data: TensorDict, env_kwargs: dict[str, Any], **extra: Any) -> dict[str, Any]:
    """The ``dataset.json`` record of ``data`` ``[N, T]``: size, observation size, action mode, env kwargs."""
    n, t = data.batch_size
    return {
        "frames": n * t,
        "shape": [n, t],
        "obs_dim": int(data["observation"].shape[-1]),
        "action": env_kwargs.get("action", "continuous"),
        "num_headings": int(env_kwargs.get("num_headings", 8)),
        "env": env_kwargs,
        **extra,
    }


def save_dataset(data: TensorDict, path: str | Path, meta: dict[str, Any]) -> Path:
    """Write ``data`` as a TensorDict memmap directory with ``dataset.json``; returns the directory."""
    path = Path(path)
    data.memmap(path, num_threads=2)
    (path / "dataset.json").write_text(json.dumps(meta, indent=1, default=str))
    return path


def load_dataset(path: str | Path, obs_dim: int | None = None, action: str | None = None) -> TensorDict:
    """Load a dataset saved by :func:`save_dataset` (memory-mapped) and check it fits the env.

    Raises:
        ValueError: missing/unreadable dataset, or its observation size / action mode differ from the env's.
    """
    path = Path(path)
    meta_file = path / "dataset.json"
    if not meta_file.is_file():
        raise ValueError(f"expert.dataset: {str(path)!r} is not an expert dataset (no dataset.json)")
    meta = json.loads(meta_file.read_text())
    if obs_dim is not None and meta.get("obs_dim") != obs_dim:
        raise ValueError(
            f"expert.dataset: {str(path)!r} has observations of size {meta.get('obs_dim')}, the env gives {obs_dim}"
        )
    if action is not None and meta.get("action") != action:
        raise ValueError(f"expert.dataset: {str(path)!r} has {meta.get('action')!r} actions, the env uses {action!r}")
    return TensorDict.load_memmap(path)
