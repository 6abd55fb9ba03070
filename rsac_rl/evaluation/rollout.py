"""The one rollout loop: step a :class:`~rsac_rl.envs.FieldEnv` with a policy until every robot's first
episode ended, keeping every step.

Two formats come out of it:

- a *recording* (:func:`record_episodes`): TensorDict ``[N, T]``, one row per robot and step, with the state
  the policy acted in at the root and the env's answer under ``"next"`` (TorchRL's convention);
- *episode results* (:func:`to_rollout` of a recording, or :func:`rollout`): TensorDict ``[N]``, one row
  per episode (``start``, ``positions [N, T + 1, 2]``, outcome flags, ...). This is what the evaluator
  scores, what ``rollouts.pt`` stores and what the figures draw.

:func:`rollout` is :func:`to_rollout` of a lean recording (no observations or policy outputs), so the
evaluator, training's quick evaluation and the trajectory tools share the loop and see the same episodes
for the same env seed.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.metrics import no_progress

__all__ = ["episode", "episode_lengths", "record_episodes", "rollout", "to_rollout", "trajectory"]

#: Entries that are both the state a step acted in (root) and the env's answer (``"next"``): one
#: trajectory ``[N, T + 1, ...]`` per key holds both (root = ``[:, :-1]``, next = ``[:, 1:]``, views).
PATH_KEYS = ("observation", "position", "obstacles")
#: The target: the same in every step of a first episode, kept at the root.
STATE_KEYS = ("target",)
#: Policy outputs recorded (full recording) when the policy writes them.
POLICY_KEYS = ("action", "loc", "scale", "logits", "action_value", "expert_action", "expert_cost_to_go")
#: Env outputs recorded under ``"next"``, ``[N, 1]`` squeezed to ``[N]``.
NEXT_FLAT = (
    "reward",
    "done",
    "terminated",
    "truncated",
    "success",
    "collision",
    "out_of_field",
    "path_length",
    "steps",
)
#: The trajectories a lean recording (``full=False``) keeps: just what :func:`to_rollout` reads.
LEAN_PATH_KEYS = ("position", "obstacles")


@torch.no_grad()
def record_episodes(
    env: FieldEnv,
    policy: Callable[[TensorDictBase], Any],
    steps: int | None = None,
    deterministic: bool = True,
    full: bool = True,
    stop_stuck: int | None = None,
) -> TensorDict:
    """Run every robot of ``env`` through its first episode and keep every step: the one rollout loop.

    Reset, then ``policy(td)`` / ``env.step`` until every robot's first episode ended or ``steps`` steps
    were made. After a robot's episode ended the env keeps stepping it; those rows have ``valid`` False.

    Args:
        env: the field (``N = env.num_envs`` robots).
        policy: anything that reads the env's TensorDict and writes ``action`` (an actor, the expert).
        steps: at most this many steps (None: ``env.max_steps``); episodes still running then count as
            timeouts in :func:`to_rollout`.
        deterministic: act with the policy's mode (``ExplorationType.DETERMINISTIC``), else sample.
        full: keep observations and the policy's outputs; False keeps only what :func:`to_rollout` reads
            (``position``, ``target``, ``obstacles``, ``valid`` and ``"next"`` without ``observation``).
        stop_stuck: also stop once every robot still in its episode got less than
            :data:`~rsac_rl.evaluation.metrics.STUCK_PROGRESS` closer to its target over the last
            ``stop_stuck`` steps (None: never); those episodes end as time-outs. For quick evaluations:
            a stuck robot no longer costs the whole ``max_steps``.

    Returns:
        TensorDict with batch ``[N, T]`` (``T``: steps made, ``K`` obstacles, ``D = 5 + 2R`` observation
        size, ``H`` discrete headings). At the root, the state step ``t`` acted in: ``observation``
        ``[N, T, D]``, ``position``, ``target`` ``[N, T, 2]``, ``obstacles`` ``[N, T, K, 4]``; what the
        policy wrote: ``action`` (``[N, T, 2]`` float or ``[N, T]`` int64) and, when present, ``loc`` and
        ``scale`` ``[N, T, 2]`` (a SAC actor's pre-tanh Gaussian), ``logits`` and ``action_probs``
        ``[N, T, H]`` (a categorical actor), ``action_value`` ``[N, T, H]`` (a Q-value actor),
        ``expert_action`` and ``expert_cost_to_go`` ``[N, T]`` (the expert); ``valid`` ``[N, T]`` bool,
        whether step ``t`` belongs to the robot's first episode. Under ``"next"``, the env's answer:
        ``observation``, ``position``, ``obstacles`` as above, and ``reward``, ``path_length`` ``[N, T]``
        float, ``steps`` ``[N, T]`` int64, ``done``, ``terminated``, ``truncated``, ``success``,
        ``collision``, ``out_of_field`` ``[N, T]`` bool (the last three: the episode's flags so far).
        Root and ``"next"`` entries of one key are views of one trajectory ``[N, T + 1, ...]`` (see
        :func:`trajectory`); ``target`` and, in a static field, ``obstacles`` are expanded views of their
        value at reset (they do not change during a first episode).

    Raises:
        ValueError: ``steps < 1``.
    """
    N = env.num_envs
    limit = env.max_steps if steps is None else min(int(steps), env.max_steps)
    if limit < 1:
        raise ValueError(f"steps must be >= 1, got {steps!r}")
    path_keys = PATH_KEYS if full else LEAN_PATH_KEYS
    if not getattr(env, "dynamic", True):  # static obstacles: one copy, expanded over the steps
        path_keys = tuple(k for k in path_keys if k != "obstacles")
    td = env.reset()
    first = {k: td.get(k).clone() for k in {*path_keys, *STATE_KEYS, "obstacles"}}
    paths: dict[str, list[torch.Tensor]] = {k: [first[k]] for k in path_keys}
    cols: dict[str, list[torch.Tensor]] = {k: [] for k in ("valid", *NEXT_FLAT)}
    outputs: dict[str, list[torch.Tensor]] = {}
    alive = torch.ones(N, dtype=torch.bool)
    mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    with set_exploration_type(mode):
        for _ in range(limit):
            policy(td)
            for k in POLICY_KEYS if full else ():
                if k in td.keys():
                    outputs.setdefault(k, []).append(td.get(k).clone())
            nxt = env.step(td)["next"]
            cols["valid"].append(alive.clone())
            for k in path_keys:
                paths[k].append(nxt.get(k).clone())
            for k in NEXT_FLAT:
                cols[k].append(nxt.get(k).reshape(N).clone())
            alive = alive & ~cols["done"][-1]
            moving = alive if not stop_stuck else alive & ~_stuck(paths["position"], first, stop_stuck)
            if not moving.any():
                break
            td = nxt.exclude("reward", "done", "terminated", "truncated")
    return _assemble(first, paths, cols, outputs)


def _stuck(positions: list[torch.Tensor], first: dict[str, torch.Tensor], window: int) -> torch.Tensor:
    """``[N]`` bool: robots without progress over the last ``window`` steps of ``positions``
    (:func:`~rsac_rl.evaluation.metrics.no_progress`; all False before ``window`` steps were made)."""
    if len(positions) <= window:
        return torch.zeros(positions[0].shape[0], dtype=torch.bool)
    return no_progress(positions[-1 - window], positions[-1], first["target"])


def _assemble(
    first: dict[str, torch.Tensor],
    paths: dict[str, list[torch.Tensor]],
    cols: dict[str, list[torch.Tensor]],
    outputs: dict[str, list[torch.Tensor]],
) -> TensorDict:
    """The recording ``[N, T]`` of :func:`record_episodes` from its per-step lists (emptied on the way)."""
    N, T = first["target"].shape[0], len(cols["valid"])
    rec, nxt = TensorDict({}, batch_size=[N, T]), TensorDict({}, batch_size=[N, T])
    for k, seq in paths.items():
        path = torch.stack(seq, 1)
        seq.clear()
        rec.set(k, path[:, :-1])
        nxt.set(k, path[:, 1:])
    if "obstacles" not in paths:
        fixed = first["obstacles"].unsqueeze(1).expand(N, T, *first["obstacles"].shape[1:])
        rec.set("obstacles", fixed)
        nxt.set("obstacles", fixed)
    for k in STATE_KEYS:
        rec.set(k, first[k].unsqueeze(1).expand(N, T, *first[k].shape[1:]))
    for k, seq in outputs.items():
        rec.set(k, torch.stack(seq, 1))
    if "logits" in outputs:
        rec.set("action_probs", rec.get("logits").softmax(-1))
    rec.set("valid", torch.stack(cols.pop("valid"), 1))
    for k, seq in cols.items():
        nxt.set(k, torch.stack(seq, 1))
    rec.set("next", nxt)
    return rec


def trajectory(rec: TensorDictBase, key: str = "position") -> torch.Tensor:
    """Entry ``key`` of a recording over time, ``[N, T + 1, ...]``: the state before step 0, then after every
    step (``rec[key][:, :1]`` followed by ``rec["next", key]``). Keys: ``position``, ``obstacles``,
    ``observation`` (full recordings). Rows past an episode's end are not frozen (see :func:`to_rollout`)."""
    return torch.cat([rec.get(key)[:, :1], rec.get(("next", key))], dim=1)


def episode_lengths(rec: TensorDictBase) -> torch.Tensor:
    """Steps of each robot's first episode, ``[N]`` int64 (``valid.sum(-1)``)."""
    return rec.get("valid").sum(-1)


def episode(rec: TensorDictBase, index: int) -> TensorDictBase:
    """Robot ``index``'s first episode: the recording's rows ``[T_i]`` with ``valid`` True."""
    return rec[index, : int(episode_lengths(rec)[index])]


def to_rollout(rec: TensorDictBase) -> TensorDict:
    """A recording ``[N, T]`` as per-episode results ``[N]``.

    Returns ``start``, ``target`` ``[N, 2]``; ``obstacles_start``, ``obstacles_end`` ``[N, K, 4]`` (before the
    first step, after the last step of the episode); ``steps`` ``[N]`` int64; ``path_length``,
    ``reward_sum`` ``[N]``; ``success``, ``collision``, ``timeout`` ``[N]`` bool, the episode's ending (exactly
    one is set; a timeout: neither success nor collision, including episodes still running when the
    recording stopped); ``out_of_field`` ``[N]`` bool, whether the robot tried to leave the field during the
    episode (not an ending: it is held at the boundary and goes on; ``touched_boundary_rate`` in eval.json);
    ``positions`` ``[N, T + 1, 2]`` (frozen after the episode ended), ``rewards`` ``[N, T]`` (zero after
    it) and, for a filtered recording, ``index`` ``[N]``.
    """
    N, T = rec.batch_size
    L = episode_lengths(rec)
    last = (L - 1).clamp(min=0)
    ar = torch.arange(N)
    nxt = rec.get("next")
    pos = trajectory(rec, "position")
    t = torch.arange(T + 1)
    pos = torch.where((t[None, :] <= L[:, None]).unsqueeze(-1), pos, pos[ar, L].unsqueeze(1))
    rewards = torch.where(rec.get("valid"), nxt.get("reward"), torch.zeros(()))
    reward_sum = torch.zeros(N, dtype=rewards.dtype)
    for k in range(T):  # step by step, as the sum was always accumulated (same float rounding in eval.json)
        reward_sum += rewards[:, k]
    success = nxt.get("success")[ar, last]
    collision = nxt.get("collision")[ar, last]
    extra = {"index": rec.get("index")[:, 0].clone()} if "index" in rec.keys() else {}
    return TensorDict(
        {
            "start": rec.get("position")[:, 0].clone(),
            "target": rec.get("target")[:, 0].clone(),
            "obstacles_start": rec.get("obstacles")[:, 0].clone(),
            "obstacles_end": nxt.get("obstacles")[ar, last].clone(),
            "steps": nxt.get("steps")[ar, last].clone(),
            "path_length": nxt.get("path_length")[ar, last].clone(),
            "success": success.clone(),
            "collision": collision.clone(),
            "out_of_field": nxt.get("out_of_field")[ar, last].clone(),
            "timeout": ~success & ~collision,
            "reward_sum": reward_sum,
            "positions": pos,
            "rewards": rewards,
            **extra,
        },
        batch_size=[N],
    )


def rollout(
    env: FieldEnv,
    policy: Callable[[TensorDictBase], Any],
    deterministic: bool = True,
    max_steps: int | None = None,
    stop_stuck: int | None = None,
) -> TensorDict:
    """Per-episode results ``[N]`` (see :func:`to_rollout`) of every robot's first episode in ``env``:
    :func:`to_rollout` of a lean :func:`record_episodes` (at most ``max_steps`` steps, None: the env's;
    ``stop_stuck``: see there)."""
    rec = record_episodes(env, policy, steps=max_steps, deterministic=deterministic, full=False, stop_stuck=stop_stuck)
    return to_rollout(rec)
