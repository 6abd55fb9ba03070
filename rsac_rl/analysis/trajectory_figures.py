"""Figures of recorded episodes for ``notebooks/explore_trajectories.ipynb``: paths by outcome, moving
obstacles as small multiples, per-step signals (reward, distance, lidar, action) and a path against the
exact optimum. Paths are drawn by :func:`rsac_rl.evaluation.figures.draw_episode`; every function returns a
:class:`matplotlib.figure.Figure` (or draws on a given axes) without pyplot.

``env`` arguments are anything with the field's geometry (a :class:`~rsac_rl.envs.FieldEnv`): ``width``,
``height``, ``robot_radius``, ``goal_radius``, ``dynamic``, ``lidar_rays``, ``lidar_range``,
``num_headings``. On a polygon field (:func:`~rsac_rl.evaluation.field_drawing.env_field` of ``env``) the
field is drawn in metres with a scale bar and the optimum is the polygon planner's.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
import torch
from matplotlib.figure import Figure
from tensordict import TensorDictBase

from rsac_rl.analysis.episodes import (
    action_headings,
    as_episodes,
    lidar_of,
    optimal_path,
    outcome_line,
    outcomes,
    target_distance,
)
from rsac_rl.evaluation.field_drawing import draw_field_outlines, env_field, field_at
from rsac_rl.evaluation.figures import draw_episode, draw_episodes, draw_obstacles, draw_outlines
from rsac_rl.evaluation.rollout import episode, episode_lengths, trajectory

__all__ = ["plot_compare_optimum", "plot_episodes", "plot_obstacle_frames", "plot_step_signals"]


def _new_axes(ax: Any, size: tuple[float, float] = (5.0, 5.0)) -> tuple[Figure, Any]:
    if ax is not None:
        return ax.figure, ax
    fig = Figure(figsize=size, dpi=100, layout="constrained")
    return fig, fig.add_subplot()


def plot_episodes(
    res: TensorDictBase | Mapping[str, Any],
    env: Any,
    indices: Iterable[int] | None = None,
    ax: Any = None,
    title: str | None = None,
    optimum: bool = True,
) -> Figure:
    """Several episodes over one field (:func:`~rsac_rl.evaluation.figures.draw_episodes`): paths coloured by
    outcome, starts (green dots), targets (red stars), the obstacles of the first shown episode (dynamic
    fields: at its end in grey, its start dashed) and, with ``optimum``, that episode's exact shortest path
    (black dashed). ``res``: episode results ``[N]`` or a recording ``[N, T]``. Returns the figure."""
    ep = as_episodes(res)
    fig, ax = _new_axes(ax)
    idx = list(range(ep.batch_size[0])) if indices is None else [int(i) for i in indices]
    if not idx:
        ax.text(0.5, 0.5, "no episodes", ha="center", va="center", transform=ax.transAxes)
        return fig
    title = title if title is not None else outcome_line(ep[torch.tensor(idx)])
    draw_episodes(ax, ep, idx, env, optimum=optimum, title=title)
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
    field = env_field(env)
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
        draw_obstacles(ax, obstacles[t], env.width, env.height, field)
        if field is None:
            draw_outlines(ax, obstacles[0], lw=0.7)
        else:
            draw_field_outlines(ax, field_at(field, obstacles[0]), lw=0.7)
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
    _action_panel(fig, ax_a, ep, env)
    ax_a.set_xlabel("step", fontsize=8)
    for ax in (ax_r, ax_d, ax_l, ax_a):
        ax.tick_params(labelsize=7)
    name = outcomes(rec[index : index + 1])[0]
    fig.suptitle(title if title is not None else f"robot {index}: {name} after {T} steps", fontsize=9)
    return fig


def _action_panel(fig: Figure, ax_a: Any, ep: TensorDictBase, env: Any) -> None:
    """Panel 4 of :func:`plot_step_signals`: the actions of episode rows ``ep`` ``[T]``."""
    T = ep.batch_size[0]
    t = np.arange(1, T + 1)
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


def plot_compare_optimum(
    results: Mapping[str, TensorDictBase | Mapping[str, Any]],
    index: int,
    env: Any,
    ax: Any = None,
) -> Figure:
    """Episode ``index`` of several policies on one field (``results``: ``{name: episode results or
    recording}``, all on the same episodes, e.g. :func:`~rsac_rl.analysis.trajectories.make_env` with one
    seed) beside the exact shortest path from that episode's start (black dashed). The legend gives each
    path's length and its ratio to the optimum."""
    fig, ax = _new_axes(ax)
    eps = {k: as_episodes(v) for k, v in results.items()}
    if not eps:
        ax.text(0.5, 0.5, "no results", ha="center", va="center", transform=ax.transAxes)
        return fig
    plan = optimal_path(next(iter(eps.values())), index, env)
    opt = plan.length if plan.ok else math.nan
    for j, (name, ep) in enumerate(eps.items()):
        length = float(ep["path_length"][index])
        o = outcomes(ep[index : index + 1])[0]
        ratio = f", x{length / opt:.3f}" if o == "success" and math.isfinite(opt) and opt > 0 else ""
        draw_episode(
            ax,
            ep,
            index,
            env.width,
            env.height,
            robot_radius=env.robot_radius,
            goal_radius=env.goal_radius,
            background=j == 0,
            color=f"C{j}",
            label=f"{name}: {o}, {length:.1f}{ratio}",
            legend=False,
            field=env_field(env),
        )
    ax.legend(loc="lower right", fontsize=7)
    ax.set_title(f"episode {index} against the exact optimum", fontsize=9)
    return fig
