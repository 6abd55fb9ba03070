"""Exploring trajectories (for ``notebooks/explore_trajectories.ipynb``): per-step recordings, episode
tables, outcome filters, observation slices and the figures built on them.

Two data formats meet here:

- a *recording* (:func:`record_episodes`): TensorDict ``[N, T]``, one row per robot and step, with what the
  policy saw and did at step ``t`` at the root and what the env answered under ``"next"`` (TorchRL's
  convention), including the obstacles at every step (moving fields) and the policy's own outputs
  (``loc``/``scale`` of a SAC actor, ``action_probs`` of a categorical actor, ...);
- an *episode result* (:func:`rsac_rl.evaluation.evaluate.rollout`,
  :func:`rsac_rl.analysis.runs.load_rollouts`): TensorDict
  ``[N]`` with one row per episode (``start``, ``positions [N, T + 1, 2]``, outcome flags, ...).
  :func:`to_rollout` turns a recording into one.

Example::

    from rsac_rl.analysis.trajectories import load_subject, make_env, record_episodes, to_rollout, filter_episodes
    subject = load_subject(None)                      # the paper field and a tiny behaviour-cloned actor
    env = make_env(subject.env_kwargs, robots=4, start="random", seed=0)
    rec = record_episodes(env, subject.policy, steps=300)          # [4, T]
    crashed = filter_episodes(to_rollout(rec), "collision")        # the episodes that ended in a collision
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from tensordict import TensorDict, TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from rsac_rl.analysis.figures import draw_field
from rsac_rl.analysis.runs import Run, load_run
from rsac_rl.analysis.tables import markdown_table
from rsac_rl.envs import FieldEnv

__all__ = [
    "OUTCOMES",
    "OUTCOME_COLORS",
    "Subject",
    "action_headings",
    "default_env_kwargs",
    "episode",
    "episode_lengths",
    "episode_table",
    "filter_episodes",
    "lidar_of",
    "load_subject",
    "make_env",
    "markdown_table",
    "observation_parts",
    "optimal_path",
    "outcome_counts",
    "outcome_line",
    "outcomes",
    "plot_compare_optimum",
    "plot_episodes",
    "plot_obstacle_frames",
    "plot_step_signals",
    "record_episodes",
    "target_distance",
    "tiny_bc_actor",
    "to_rollout",
    "trajectory",
    "untrained_actor",
]

#: The ways an episode ends (exclusive and exhaustive: a timeout is any episode that neither reached the
#: target nor collided before its step limit).
OUTCOMES: tuple[str, ...] = ("success", "collision", "timeout")
#: Path colours by outcome in the figures.
OUTCOME_COLORS: dict[str, str] = {"success": "tab:blue", "collision": "tab:red", "timeout": "tab:orange"}
#: Filters :func:`filter_episodes` accepts besides :data:`OUTCOMES`.
EXTRA_FILTERS: tuple[str, ...] = ("failure", "out_of_field")

#: Entries of the state the action was chosen in (root of a recording).
_STATE_KEYS = ("observation", "position", "target", "obstacles")
#: Policy outputs recorded when the policy writes them.
_POLICY_KEYS = ("action", "loc", "scale", "logits", "action_value", "expert_action", "expert_cost_to_go")
#: Env outputs recorded under ``"next"``; the ``[N, 1]`` ones are squeezed to ``[N]``.
_NEXT_KEYS = ("observation", "position", "obstacles")
_NEXT_FLAT = (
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


# ------------------------------------------------------------------------------------------------ recording
@torch.no_grad()
def record_episodes(
    env: FieldEnv,
    policy: Callable[[TensorDictBase], Any],
    steps: int | None = None,
    deterministic: bool = True,
) -> TensorDict:
    """Run every robot of ``env`` through its first episode and keep every step.

    The loop is :func:`rsac_rl.evaluation.evaluate.rollout`'s (reset, then ``policy(td)`` / ``env.step`` until every
    robot's first episode ended or ``steps`` steps were made), so with the same env seed both see the same
    episodes (:func:`to_rollout` of the recording equals ``rollout``'s result).

    Args:
        env: the field (``N = env.num_envs`` robots).
        policy: anything that reads the env's TensorDict and writes ``action`` (an actor, the expert).
        steps: at most this many steps (None: ``env.max_steps``); episodes still running then count as
            timeouts in :func:`to_rollout` / :func:`outcomes`.
        deterministic: act with the policy's mode (``ExplorationType.DETERMINISTIC``), else sample.

    Returns:
        TensorDict with batch ``[N, T]`` (``T``: steps made, ``K`` obstacles, ``D = 5 + 2R`` observation
        size, ``H`` discrete headings). At the root, the state step ``t`` acted in: ``observation``
        ``[N, T, D]``, ``position``, ``target`` ``[N, T, 2]``, ``obstacles`` ``[N, T, K, 4]``; what the
        policy wrote: ``action`` (``[N, T, 2]`` float or ``[N, T]`` int64) and, when present, ``loc`` and
        ``scale`` ``[N, T, 2]`` (a SAC actor's pre-tanh Gaussian), ``logits`` and ``action_probs``
        ``[N, T, H]`` (a categorical actor), ``action_value`` ``[N, T, H]`` (a Q-value actor),
        ``expert_action`` and ``expert_cost_to_go`` ``[N, T]`` (the expert); ``valid`` ``[N, T]`` bool,
        whether step ``t`` belongs to the robot's first episode (after it ended the env keeps stepping the
        robot; those rows are no part of the episode). Under ``"next"``, the env's answer:
        ``observation``, ``position``, ``obstacles`` as above, and ``reward``, ``path_length`` ``[N, T]``
        float, ``steps`` ``[N, T]`` int64, ``done``, ``terminated``, ``truncated``, ``success``,
        ``collision``, ``out_of_field`` ``[N, T]`` bool (the last three: the episode's flags so far).
    """
    N = env.num_envs
    limit = env.max_steps if steps is None else min(int(steps), env.max_steps)
    if limit < 1:
        raise ValueError(f"steps must be >= 1, got {steps!r}")
    td = env.reset()
    alive = torch.ones(N, dtype=torch.bool)
    rows: list[TensorDict] = []
    mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    with set_exploration_type(mode):
        for _ in range(limit):
            policy(td)
            nxt = env.step(td)["next"]
            row: dict[str, Any] = {k: td.get(k).clone() for k in _STATE_KEYS}
            for k in _POLICY_KEYS:
                if k in td.keys():
                    row[k] = td.get(k).clone()
            if "logits" in row:
                row["action_probs"] = row["logits"].softmax(-1)
            row["valid"] = alive.clone()
            nrow = {k: nxt.get(k).clone() for k in _NEXT_KEYS}
            nrow.update({k: nxt.get(k).reshape(N).clone() for k in _NEXT_FLAT})
            row["next"] = TensorDict(nrow, batch_size=[N])
            rows.append(TensorDict(row, batch_size=[N]))
            alive &= ~nrow["done"]
            if not alive.any():
                break
            td = nxt.exclude("reward", "done", "terminated", "truncated")
    return torch.stack(rows, dim=1)


def trajectory(rec: TensorDictBase, key: str = "position") -> torch.Tensor:
    """Entry ``key`` of a recording over time, ``[N, T + 1, ...]``: the state before step 0, then after every
    step (``rec[key][:, :1]`` followed by ``rec["next", key]``). Keys: ``position``, ``obstacles``,
    ``observation``. Rows past an episode's end are not frozen (see :func:`to_rollout`)."""
    return torch.cat([rec.get(key)[:, :1], rec.get(("next", key))], dim=1)


def episode_lengths(rec: TensorDictBase) -> torch.Tensor:
    """Steps of each robot's first episode, ``[N]`` int64 (``valid.sum(-1)``)."""
    return rec.get("valid").sum(-1)


def episode(rec: TensorDictBase, index: int) -> TensorDictBase:
    """Robot ``index``'s first episode: the recording's rows ``[T_i]`` with ``valid`` True."""
    return rec[index, : int(episode_lengths(rec)[index])]


def to_rollout(rec: TensorDictBase) -> TensorDict:
    """A recording ``[N, T]`` as per-episode results ``[N]`` in :func:`rsac_rl.evaluation.evaluate.rollout`'s format.

    Returns ``start``, ``target`` ``[N, 2]``; ``obstacles_start``, ``obstacles_end`` ``[N, K, 4]`` (before the
    first step, after the last step of the episode); ``steps`` ``[N]`` int64; ``path_length``,
    ``reward_sum`` ``[N]``; ``success``, ``collision``, ``out_of_field``, ``timeout`` ``[N]`` bool;
    ``positions`` ``[N, T + 1, 2]`` (frozen after the episode ended) and ``rewards`` ``[N, T]`` (zero after it).
    """
    N, T = rec.batch_size
    L = episode_lengths(rec)
    last = (L - 1).clamp(min=0)
    ar = torch.arange(N)
    nxt = rec.get("next")
    pos = trajectory(rec, "position")
    t = torch.arange(T + 1)
    pos = torch.where((t[None, :] <= L[:, None]).unsqueeze(-1), pos, pos[ar, L].unsqueeze(1))
    valid = rec.get("valid")
    rewards = torch.where(valid, nxt.get("reward"), torch.zeros(()))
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
            "reward_sum": rewards.sum(-1),
            "positions": pos,
            "rewards": rewards,
            **extra,
        },
        batch_size=[N],
    )


def _as_episodes(res: TensorDictBase | Mapping[str, Any]) -> TensorDictBase:
    """Episode results ``[N]`` from a rollout TensorDict, a dict of tensors, or a recording ``[N, T]``."""
    if isinstance(res, TensorDictBase):
        return to_rollout(res) if res.batch_dims == 2 else res
    n = int(torch.as_tensor(res["steps"]).shape[0])
    return TensorDict({k: torch.as_tensor(v) for k, v in res.items()}, batch_size=[n])


# ------------------------------------------------------------------------------------------ outcomes, tables
def outcomes(res: TensorDictBase | Mapping[str, Any]) -> list[str]:
    """The outcome (one of :data:`OUTCOMES`) of each episode of ``res`` (episode results ``[N]`` or a
    recording ``[N, T]``)."""
    ep = _as_episodes(res)
    s, c = ep["success"].reshape(-1), ep["collision"].reshape(-1)
    return ["success" if a else "collision" if b else "timeout" for a, b in zip(s.tolist(), c.tolist(), strict=True)]


def outcome_counts(res: TensorDictBase | Mapping[str, Any]) -> dict[str, int]:
    """``{outcome: episodes}`` over :data:`OUTCOMES` (zeros included)."""
    found = outcomes(res)
    return {o: found.count(o) for o in OUTCOMES}


def outcome_line(res: TensorDictBase | Mapping[str, Any]) -> str:
    """``"6 episodes: success 3, timeout 3"`` (outcomes with no episode left out)."""
    counts = outcome_counts(res)
    n = sum(counts.values())
    parts = ", ".join(f"{k} {v}" for k, v in counts.items() if v)
    return f"{n} episode{'s' if n != 1 else ''}" + (f": {parts}" if parts else "")


def _outcome_mask(ep: TensorDictBase, outcome: str) -> torch.Tensor:
    s, c = ep["success"].reshape(-1), ep["collision"].reshape(-1)
    masks = {
        "success": s,
        "collision": c & ~s,
        "timeout": ~s & ~c,
        "failure": ~s,
        "out_of_field": ep["out_of_field"].reshape(-1),
    }
    if outcome not in masks:
        raise ValueError(f"outcome must be one of {(*OUTCOMES, *EXTRA_FILTERS)}, got {outcome!r}")
    return masks[outcome]


def filter_episodes(res: TensorDictBase | Mapping[str, Any], outcome: str | Sequence[str]) -> TensorDictBase:
    """The episodes of ``res`` with the given outcome(s), in their order, plus ``index`` ``[M]`` (their
    row in ``res``).

    Args:
        res: episode results ``[N]`` (rollout format) or a recording ``[N, T]`` (rows are kept whole).
        outcome: one of :data:`OUTCOMES`, ``"failure"`` (not success) or ``"out_of_field"`` (tried to leave
            the field at least once), or a sequence of them (their union).

    Returns:
        The selected rows ``[M]`` (or ``[M, T]``), a copy; ``index`` counts rows of the unfiltered data even
        when ``res`` was filtered before.
    """
    names = [outcome] if isinstance(outcome, str) else list(outcome)
    if isinstance(res, TensorDictBase):
        data = res
    else:
        data = _as_episodes(res)
    ep = _as_episodes(data)
    mask = torch.zeros(ep.batch_size[0], dtype=torch.bool)
    for name in names:
        mask |= _outcome_mask(ep, name)
    idx = mask.nonzero().squeeze(-1)
    out = data[idx].clone()
    if "index" in data.keys():  # filtering a filtered result keeps the original rows' numbers
        rows = data.get("index")
        orig = (rows if rows.dim() == 1 else rows[:, 0])[idx]
    else:
        orig = idx
    index = orig if data.batch_dims == 1 else orig[:, None].expand(-1, data.batch_size[1])
    out.set("index", index.clone())
    return out


def episode_table(
    res: TensorDictBase | Mapping[str, Any], env: FieldEnv | None = None, label: str | None = None
) -> list[dict[str, Any]]:
    """One row per episode: ``policy`` (only when ``label`` is given: its value, for tables that stack
    several policies), ``episode`` (row index, or the ``index`` entry of a filtered result),
    ``outcome``, ``steps``, ``path_length``, ``optimal_path_length`` (exact shortest path to the goal disk
    among the start obstacles: ``res["optimal_path_length"]`` as in ``rollouts.pt``, else computed when
    ``env`` is given, else None), ``optimality_ratio`` (successful episodes), ``reward_sum``,
    ``out_of_field``, ``start``, ``target`` (lists of two floats)."""
    ep = _as_episodes(res)
    idx = ep["index"].tolist() if "index" in ep.keys() else list(range(ep.batch_size[0]))
    if "optimal_path_length" in ep.keys():
        opt = ep["optimal_path_length"].tolist()
    elif env is not None and idx:
        from rsac_rl.evaluation.evaluate import optimal_lengths

        opt = optimal_lengths(ep, env).tolist()
    else:
        opt = [None] * len(idx)
    rows = []
    for i, (name, o) in enumerate(zip(outcomes(ep), opt, strict=True)):
        length = float(ep["path_length"][i])
        ok = o is not None and math.isfinite(o) and o > 0
        rows.append(
            {
                **({"policy": label} if label is not None else {}),
                "episode": int(idx[i]),
                "outcome": name,
                "steps": int(ep["steps"][i]),
                "path_length": round(length, 2),
                "optimal_path_length": round(float(o), 2) if ok else None,
                "optimality_ratio": round(length / float(o), 3) if ok and name == "success" else None,
                "reward_sum": round(float(ep["reward_sum"][i]), 2),
                "out_of_field": bool(ep["out_of_field"][i]),
                "start": [round(float(v), 1) for v in ep["start"][i]],
                "target": [round(float(v), 1) for v in ep["target"][i]],
            }
        )
    return rows


# ------------------------------------------------------------------------------------ observation slices
def observation_parts(obs: torch.Tensor, lidar_rays: int) -> dict[str, torch.Tensor]:
    """Split observations ``[..., 5 + 2R]`` (``R = lidar_rays``) into FieldEnv's parts, as normalised there.

    Returns ``position`` ``[..., 2]`` (scaled to ``[-1, 1]``), ``target_vector`` ``[..., 2]`` and
    ``distance`` ``[...]`` (divided by the field's longer side), ``lidar`` ``[..., R]`` (divided by
    ``lidar_range``) and ``lidar_delta`` ``[..., R]`` (change since the previous step / ``2 * step_length``).

    Raises:
        ValueError: the last dim is not ``5 + 2 * lidar_rays``.
    """
    R = int(lidar_rays)
    if obs.shape[-1] != 5 + 2 * R:
        raise ValueError(f"observation size {obs.shape[-1]} does not fit lidar_rays={R} (expected {5 + 2 * R})")
    return {
        "position": obs[..., 0:2],
        "target_vector": obs[..., 2:4],
        "distance": obs[..., 4],
        "lidar": obs[..., 5 : 5 + R],
        "lidar_delta": obs[..., 5 + R : 5 + 2 * R],
    }


def lidar_of(obs: torch.Tensor, lidar_rays: int, lidar_range: float | None = None) -> torch.Tensor:
    """The lidar ranges ``[..., R]`` in observations ``[..., 5 + 2R]``: ray ``k`` points at angle
    ``2 pi k / R`` (counter-clockwise from +x). Normalised as in the observation (1 = nothing within range),
    or in field units when ``lidar_range`` is given."""
    lidar = observation_parts(obs, lidar_rays)["lidar"]
    return lidar if lidar_range is None else lidar * float(lidar_range)


def target_distance(rec: TensorDictBase) -> torch.Tensor:
    """Distance to the target ``[N, T + 1]`` in field units, before step 0 and after every step."""
    return (rec.get("target")[:, :1] - trajectory(rec, "position")).norm(dim=-1)


def action_headings(rec: TensorDictBase, num_headings: int | None = None) -> torch.Tensor:
    """Heading (radians, counter-clockwise from +x, in ``(-pi, pi]``) of every recorded action ``[N, T]``:
    ``atan2`` of a continuous action, ``2 pi k / num_headings`` of discrete heading ``k``."""
    a = rec.get("action")
    if a.is_floating_point() and a.shape[-1] == 2 and a.dim() == rec.batch_dims + 1:
        return torch.atan2(a[..., 1], a[..., 0])
    if num_headings is None:
        raise ValueError("discrete actions need num_headings")
    ang = a.long().double() * (2 * math.pi / int(num_headings))
    return torch.atan2(ang.sin(), ang.cos()).float()


def optimal_path(res: TensorDictBase | Mapping[str, Any], index: int, env: Any, clearance: float = 0.0) -> Any:
    """The exact shortest path (:func:`rsac_rl.planning.visgraph.shortest_path`, a ``PlanResult`` with
    ``length``, ``waypoints``, ``ok``) of episode ``index``: from its start to the goal disk around its target
    among its obstacles at the start. ``env`` supplies ``width``, ``height``, ``robot_radius`` and
    ``goal_radius``."""
    from rsac_rl.planning.visgraph import shortest_path

    ep = _as_episodes(res)
    return shortest_path(
        ep["start"][index].tolist(),
        ep["target"][index].tolist(),
        ep["obstacles_start"][index],
        env.width,
        env.height,
        radius=env.robot_radius,
        clearance=clearance,
        goal_radius=env.goal_radius,
    )


# ------------------------------------------------------------------------------------------------ subjects
def default_env_kwargs(**overrides: Any) -> dict[str, Any]:
    """:class:`FieldEnv` keyword arguments of ``conf/env/static.yaml`` (the paper's field), with ``overrides``."""
    from omegaconf import OmegaConf

    from rsac_rl.configs import conf_dir, env_kwargs

    return env_kwargs(OmegaConf.load(Path(conf_dir()) / "env" / "static.yaml"), **overrides)


def make_env(env_kwargs: Mapping[str, Any], robots: int = 4, seed: int = 0, **overrides: Any) -> FieldEnv:
    """``FieldEnv(**env_kwargs)`` with ``robots`` robots, env seed ``seed`` and ``overrides`` (e.g.
    ``dynamic=True``, ``start="random"``, ``max_steps=400``). Two calls with the same arguments give the same
    episodes, so policies can be compared on them."""
    return FieldEnv(**{**dict(env_kwargs), **overrides, "num_envs": int(robots), "seed": int(seed)})


def untrained_actor(env: FieldEnv, hidden: int = 64, depth: int = 2, residual: bool = True, seed: int = 0) -> Any:
    """A freshly initialised actor for ``env`` (SAC tanh-Gaussian or categorical, by the env's action mode);
    the global torch RNG is left as it was."""
    from rsac_rl.models.builders import make_discrete_actor, make_sac_actor

    build = make_sac_actor if env.action_mode == "continuous" else make_discrete_actor
    with torch.random.fork_rng():
        torch.manual_seed(int(seed))
        actor = build(env.obs_dim, env.action_spec_unbatched, hidden, depth, residual)
    return actor.eval()


def tiny_bc_actor(
    env_kwargs: Mapping[str, Any],
    frames: int = 4096,
    steps: int = 400,
    hidden: int = 64,
    depth: int = 2,
    residual: bool = True,
    batch_size: int = 256,
    lr: float = 3e-3,
    seed: int = 0,
) -> tuple[Any, dict[str, Any]]:
    """A small actor behaviour-cloned from the expert in a few seconds (demo data for the notebooks).

    Collects ``frames`` expert transitions (:func:`rsac_rl.data.expert_dataset.collect_expert_data`: DART
    noise, random starts) and takes ``steps`` Adam steps on the BC loss of
    :func:`rsac_rl.algorithms.pretrain.bc_loss` (squared error of the deterministic action, or cross-entropy of
    the heading logits). It is no trained R-SAC agent: it reaches some targets and fails on others, which
    is what the exploration notebook needs to show.

    Returns ``(actor, meta)`` with ``meta`` as in a checkpoint (:func:`rsac_rl.evaluation.checkpoint.policy_meta`).
    """
    from rsac_rl.data.expert_dataset import collect_expert_data
    from rsac_rl.models.policy import policy_meta

    kw = dict(env_kwargs)
    probe = FieldEnv(**{**kw, "num_envs": 1})
    continuous = probe.action_mode == "continuous"
    demos = collect_expert_data(kw, frames, num_envs=min(64, int(frames)), progress=False, seed=seed).reshape(-1)
    actor = untrained_actor(probe, hidden, depth, residual, seed)
    actor.train()
    opt = torch.optim.Adam(actor.parameters(), lr=lr)
    gen = torch.Generator().manual_seed(int(seed))
    for _ in range(int(steps)):
        batch = demos[torch.randint(0, demos.shape[0], (int(batch_size),), generator=gen)]
        dist = actor.get_dist(batch)
        target = batch.get("expert_action")
        if continuous:
            loss = (dist.deterministic_sample - target).pow(2).sum(-1).mean()
        else:
            loss = torch.nn.functional.cross_entropy(dist.logits, target.reshape(-1).long())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    actor.eval()
    model = {"residual": bool(residual), "hidden": int(hidden), "depth": int(depth)}
    return actor, policy_meta(probe.obs_dim, probe.action_mode, probe.num_headings, model, algo="rsac")


@dataclass
class Subject:
    """What the exploration notebook looks at: a policy and the env it acts in.

    Attributes:
        name: where the policy came from (a checkpoint path, or ``"tiny BC actor (demo)"``).
        policy: reads ``observation``, writes ``action`` (and its distribution's parameters).
        meta: the checkpoint's ``policy_meta`` (``obs_dim``, ``action``, ``num_headings``, ``model``, ...).
        env_kwargs: :class:`FieldEnv` keyword arguments of the run (or the paper field).
        run: the loaded run dir, or None.
    """

    name: str
    policy: Any
    meta: dict[str, Any]
    env_kwargs: dict[str, Any]
    run: Run | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def evaluated(self) -> dict[str, TensorDict]:
        """The run's evaluated episodes (``rollouts.pt``: ``{target_key: TensorDict [N]}``), ``{}`` without."""
        return dict(self.run.rollouts or {}) if self.run is not None else {}

    def describe(self) -> str:
        """A few Markdown lines: source, action mode, network, field and run."""
        m = self.meta.get("model", {})
        kw = self.env_kwargs
        lines = [
            f"**policy**: {self.name}",
            f"- action: {self.meta.get('action')} (obs_dim {self.meta.get('obs_dim')}), algo "
            f"{self.meta.get('algo', 'rsac')}, net hidden={m.get('hidden')} depth={m.get('depth')} "
            f"residual={m.get('residual')}",
            f"- field: layout={kw.get('layout', 'paper')}, start={kw.get('start')}, target={kw.get('target')}, "
            f"dynamic={kw.get('dynamic', False)}",
        ]
        if self.run is not None:
            lines.append(f"- run: `{self.run.path}` (seed {self.run.seed}, overrides {self.run.overrides})")
        lines += [f"- {n}" for n in self.notes]
        return "\n".join(lines)


def load_subject(
    run_dir: str | Path | None = None,
    checkpoint: str = "last.pt",
    seed: int = 0,
    action: str = "continuous",
    bc_frames: int = 4096,
    bc_steps: int = 400,
) -> Subject:
    """The policy and env to explore.

    Args:
        run_dir: an ``rsac-train`` run dir (``.hydra/config.yaml``, ``checkpoints/<checkpoint>``, optionally
            ``rollouts.pt``): its actor (:func:`rsac_rl.evaluation.checkpoint.load_policy`) in its field. None: the
            paper field (``conf/env/static.yaml`` with ``env.action=action``) and :func:`tiny_bc_actor`,
            built on the fly in a few seconds (demo data, no training run needed).
        checkpoint: file name under ``run_dir/checkpoints`` (``last.pt`` or ``best.pt``) or a path.

    Raises:
        FileNotFoundError: ``run_dir`` has no ``eval.json`` or no such checkpoint.
        ValueError: the checkpoint does not fit the run's env (observation size or action mode).
    """
    if run_dir is None:
        kw = default_env_kwargs(action=action)
        actor, meta = tiny_bc_actor(kw, frames=bc_frames, steps=bc_steps, seed=seed)
        note = f"behaviour-cloned from {bc_frames} expert frames in {bc_steps} steps (demo data, not a trained agent)"
        return Subject("tiny BC actor (demo)", actor, meta, kw, None, [note])
    from rsac_rl.configs import env_kwargs
    from rsac_rl.evaluation.checkpoint import load_policy

    run = load_run(run_dir)
    ck = Path(checkpoint)
    if not ck.is_absolute() and not ck.is_file():
        ck = run.path / "checkpoints" / checkpoint
    if not ck.is_file():
        raise FileNotFoundError(f"no checkpoint {ck}")
    kw = env_kwargs(run.config["env"]) if run.has_config and "env" in run.config else default_env_kwargs()
    policy, meta = load_policy(ck)
    probe = FieldEnv(**{**kw, "num_envs": 1})
    if meta["obs_dim"] != probe.obs_dim or meta["action"] != probe.action_mode:
        raise ValueError(
            f"{ck}: the policy expects obs_dim {meta['obs_dim']} / {meta['action']!r}, the run's env gives "
            f"{probe.obs_dim} / {probe.action_mode!r}"
        )
    return Subject(str(ck), policy, meta, kw, run)


# --------------------------------------------------------------------------------------------------- figures
def _new_axes(ax: Any, size: tuple[float, float] = (5.0, 5.0)) -> tuple[Figure, Any]:
    if ax is not None:
        return ax.figure, ax
    fig = Figure(figsize=size, dpi=100, layout="constrained")
    return fig, fig.add_subplot()


def _episode_xy(ep: TensorDictBase, i: int) -> np.ndarray:
    return ep["positions"][i, : int(ep["steps"][i]) + 1].numpy()


def plot_episodes(
    res: TensorDictBase | Mapping[str, Any],
    env: Any,
    indices: Iterable[int] | None = None,
    ax: Any = None,
    title: str | None = None,
    optimum: bool = True,
) -> Figure:
    """Several episodes over one field: paths coloured by outcome (:data:`OUTCOME_COLORS`), starts (green
    dots), targets (red stars), the obstacles as they were at the first shown episode's start (dynamic
    fields: at its end in grey, its start dashed) and, with ``optimum``, that episode's exact shortest path
    (black dashed). ``res``: episode results ``[N]`` or a recording; ``env`` supplies ``width``,
    ``height``, ``robot_radius``, ``goal_radius``, ``dynamic``. Returns the figure."""
    ep = _as_episodes(res)
    fig, ax = _new_axes(ax)
    idx = list(range(ep.batch_size[0])) if indices is None else [int(i) for i in indices]
    if not idx:
        ax.text(0.5, 0.5, "no episodes", ha="center", va="center", transform=ax.transAxes)
        return fig
    dynamic = bool(getattr(env, "dynamic", False))
    first = idx[0]
    draw_field(ax, ep["obstacles_end" if dynamic else "obstacles_start"][first], env.width, env.height)
    if dynamic:
        for x, y, w, h in ep["obstacles_start"][first].tolist():
            ax.add_patch(Rectangle((x, y), w, h, fill=False, ls="--", ec="0.3", zorder=1))
    if optimum and not dynamic:
        plan = optimal_path(ep, first, env)
        if plan.ok:
            wx, wy = zip(*plan.waypoints, strict=True)
            ax.plot(wx, wy, "--", color="k", lw=1.0, zorder=2, label=f"optimum {plan.length:.1f}")
    names = outcomes(ep)
    seen: set[str] = set()
    for i in idx:
        xy = _episode_xy(ep, i)
        o = names[i]
        label = o if o not in seen else None
        seen.add(o)
        ax.plot(xy[:, 0], xy[:, 1], "-", color=OUTCOME_COLORS[o], lw=1.3, alpha=0.85, zorder=3, label=label)
        ax.plot(*ep["start"][i].tolist(), "o", color="tab:green", ms=4, zorder=4)
        ax.plot(*ep["target"][i].tolist(), "*", color="tab:red", ms=10, zorder=4)
    ax.legend(loc="lower right", fontsize=7)
    ax.set_title(title if title is not None else outcome_line(ep[torch.tensor(idx)]), fontsize=9)
    return fig


def plot_obstacle_frames(
    rec: TensorDictBase,
    index: int,
    env: Any,
    frames: int = 6,
    rays: bool = True,
    ncols: int = 3,
) -> Figure:
    """Small multiples of one recorded episode in a moving field: at ``frames`` evenly spaced times ``t``
    (the first is 0, the last the episode's end) the obstacles where they were then (grey), where they were
    at the start (dashed), the path so far (blue), the robot (black dot) and, with ``rays``, its lidar
    readings at ``t`` (the observation's ranges along the ray directions). ``env`` supplies ``width``,
    ``height``, ``lidar_rays``, ``lidar_range``."""
    L = int(episode_lengths(rec)[index])
    times = sorted({int(round(v)) for v in np.linspace(0, L, max(1, int(frames)))})
    obstacles = trajectory(rec, "obstacles")[index]
    pos = trajectory(rec, "position")[index].numpy()
    obs = trajectory(rec, "observation")[index]
    R = int(getattr(env, "lidar_rays", 0))
    ncols = max(1, min(int(ncols), len(times)))
    nrows = -(-len(times) // ncols)
    fig = Figure(figsize=(3.0 * ncols, 3.0 * nrows + 0.3), dpi=100, layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    ang = np.arange(R) * (2 * math.pi / max(R, 1))
    for k, ax in enumerate(axes.ravel()):
        if k >= len(times):
            ax.axis("off")
            continue
        t = times[k]
        draw_field(ax, obstacles[t], env.width, env.height)
        for x, y, w, h in obstacles[0].tolist():
            ax.add_patch(Rectangle((x, y), w, h, fill=False, ls="--", ec="0.3", lw=0.7, zorder=1))
        if rays and R:
            ranges = lidar_of(obs[t], R, env.lidar_range).numpy()
            px, py = pos[t]
            for a, r in zip(ang, ranges, strict=True):
                ax.plot([px, px + r * math.cos(a)], [py, py + r * math.sin(a)], "-", color="tab:green", lw=0.6)
        ax.plot(pos[: t + 1, 0], pos[: t + 1, 1], "-", color="tab:blue", lw=1.2, zorder=3)
        ax.plot(*pos[t], "ko", ms=3, zorder=4)
        ax.plot(*rec.get("target")[index, 0].tolist(), "*", color="tab:red", ms=9, zorder=4)
        ax.set_title(f"t = {t}", fontsize=8)
        ax.tick_params(labelsize=6)
    fig.suptitle(f"robot {index}: {outcomes(rec[index : index + 1])[0]} after {L} steps", fontsize=9)
    return fig


def plot_step_signals(rec: TensorDictBase, index: int, env: Any, title: str | None = None) -> Figure:
    """Per-step signals of one recorded episode (``[T_i]`` steps), four panels sharing the step axis:

    1. reward per step and its running sum;
    2. distance to the target (field units) and, for the expert, its planned cost-to-go;
    3. the lidar ranges (field units) of every ray as a heat map (rows: rays at ``2 pi k / R``);
    4. the action: continuous, the action's components and its heading (radians, right axis) and, for a
       SAC actor, ``tanh(loc)``; discrete, the actor's action probabilities as a heat map (one-hot of the
       chosen heading for policies without ``action_probs``) with the chosen heading marked.

    ``env`` supplies ``lidar_rays``, ``lidar_range``, ``num_headings``.
    """
    ep = episode(rec, index)
    T = ep.batch_size[0]
    t = np.arange(1, T + 1)
    fig = Figure(figsize=(8.0, 9.0), dpi=100, layout="constrained")
    ax_r, ax_d, ax_l, ax_a = fig.subplots(4, 1, sharex=True)
    r = ep.get(("next", "reward")).numpy()
    ax_r.plot(t, r, "-", color="C0", lw=1.0, label="reward")
    ax_r2 = ax_r.twinx()
    ax_r2.plot(t, np.cumsum(r), "-", color="C1", lw=1.0, label="running sum")
    ax_r.set_ylabel("reward", fontsize=8)
    ax_r2.set_ylabel("sum", fontsize=8, color="C1")
    dist = target_distance(rec)[index, : T + 1].numpy()
    ax_d.plot(np.arange(T + 1), dist, "-", color="C0", lw=1.2, label="distance to target")
    if "expert_cost_to_go" in ep.keys():
        ax_d.plot(np.arange(T), ep.get("expert_cost_to_go").numpy(), "--", color="C2", lw=1.0, label="cost-to-go")
    ax_d.set_ylabel("field units", fontsize=8)
    ax_d.legend(fontsize=7, loc="upper right")
    R = int(getattr(env, "lidar_rays", 0))
    if R:
        lid = lidar_of(trajectory(ep.unsqueeze(0), "observation")[0], R, env.lidar_range).numpy()
        im = ax_l.imshow(lid.T, aspect="auto", origin="lower", extent=(-0.5, T + 0.5, -0.5, R - 0.5), cmap="viridis_r")
        fig.colorbar(im, ax=ax_l, label="range", pad=0.01)
        ax_l.set_ylabel("lidar ray", fontsize=8)
    else:
        ax_l.text(0.5, 0.5, "no lidar", ha="center", va="center", transform=ax_l.transAxes)
    a = ep.get("action")
    if a.is_floating_point() and a.dim() == 2:
        a = a.numpy()
        ax_a.plot(t, a[:, 0], "-", color="C0", lw=1.0, label="action x")
        ax_a.plot(t, a[:, 1], "-", color="C1", lw=1.0, label="action y")
        if "loc" in ep.keys():
            m = ep.get("loc").tanh().numpy()
            ax_a.plot(t, m[:, 0], ":", color="C0", lw=0.9, label="tanh(loc) x")
            ax_a.plot(t, m[:, 1], ":", color="C1", lw=0.9, label="tanh(loc) y")
        ax_h = ax_a.twinx()
        ax_h.plot(t, action_headings(ep.unsqueeze(0))[0].numpy(), ".", color="C3", ms=2, label="heading")
        ax_h.set_ylabel("heading (rad)", fontsize=8, color="C3")
        ax_a.set_ylabel("action", fontsize=8)
        ax_a.legend(fontsize=7, loc="upper right", ncol=2)
    else:
        H = int(getattr(env, "num_headings", 8))
        if "action_probs" in ep.keys():
            probs, what = ep.get("action_probs").numpy(), "probability"
        else:
            probs, what = torch.nn.functional.one_hot(a.long(), H).float().numpy(), "chosen"
        im = ax_a.imshow(probs.T, aspect="auto", origin="lower", extent=(0.5, T + 0.5, -0.5, H - 0.5), vmin=0, vmax=1)
        fig.colorbar(im, ax=ax_a, label=what, pad=0.01)
        ax_a.plot(t, a.numpy(), ".", color="w", ms=2)
        ax_a.set_ylabel("heading k", fontsize=8)
    ax_a.set_xlabel("step", fontsize=8)
    for ax in (ax_r, ax_d, ax_l, ax_a):
        ax.tick_params(labelsize=7)
    name = outcomes(rec[index : index + 1])[0]
    fig.suptitle(title if title is not None else f"robot {index}: {name} after {T} steps", fontsize=9)
    return fig


def plot_compare_optimum(
    results: Mapping[str, TensorDictBase | Mapping[str, Any]],
    index: int,
    env: Any,
    ax: Any = None,
) -> Figure:
    """Episode ``index`` of several policies on one field (``results``: ``{name: episode results or
    recording}``, all on the same episodes, e.g. :func:`make_env` with one seed) beside the exact shortest
    path from that episode's start (black dashed). The legend gives each path's length and its ratio to
    the optimum."""
    fig, ax = _new_axes(ax)
    eps = {k: _as_episodes(v) for k, v in results.items()}
    if not eps:
        ax.text(0.5, 0.5, "no results", ha="center", va="center", transform=ax.transAxes)
        return fig
    ref = next(iter(eps.values()))
    draw_field(ax, ref["obstacles_start"][index], env.width, env.height)
    plan = optimal_path(ref, index, env)
    opt = plan.length if plan.ok else math.nan
    if plan.ok:
        wx, wy = zip(*plan.waypoints, strict=True)
        ax.plot(wx, wy, "--", color="k", lw=1.1, zorder=2, label=f"optimum {opt:.1f}")
    for j, (name, ep) in enumerate(eps.items()):
        xy = _episode_xy(ep, index)
        length = float(ep["path_length"][index])
        o = outcomes(ep[index : index + 1])[0]
        ratio = f", x{length / opt:.3f}" if o == "success" and math.isfinite(opt) and opt > 0 else ""
        ax.plot(xy[:, 0], xy[:, 1], "-", color=f"C{j}", lw=1.4, zorder=3, label=f"{name}: {o}, {length:.1f}{ratio}")
    ax.plot(*ref["start"][index].tolist(), "o", color="tab:green", ms=5, zorder=4)
    ax.plot(*ref["target"][index].tolist(), "*", color="tab:red", ms=11, zorder=4)
    ax.legend(loc="lower right", fontsize=7)
    ax.set_title(f"episode {index} against the exact optimum", fontsize=9)
    return fig
