"""Config plumbing shared by the console scripts: where ``conf/`` lives, env keyword arguments from the
``env`` group, and validation that rejects a bad config before any work starts."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, ListConfig, OmegaConf

#: Every ``algo.name``; the DQN family trains a greedy Q-network instead of a SAC actor.
SAC_ALGOS = ("rsac", "sac")
DQN_ALGOS = ("dqn", "d3qn")
ALGOS = SAC_ALGOS + DQN_ALGOS


class ConfigError(ValueError):
    """A config value is invalid; the message names the key, the value and what is allowed."""


def conf_dir() -> Path:
    """The Hydra config tree: ``rsac_rl/conf`` in a built wheel, else ``conf/`` of the checkout."""
    here = Path(__file__).resolve().parent
    for cand in (here / "conf", here.parent / "conf"):
        if (cand / "config.yaml").is_file():
            return cand
    raise FileNotFoundError(f"no conf/config.yaml next to {here} (broken install?)")


def to_plain(value: Any) -> Any:
    """OmegaConf containers to plain Python (lists, dicts); anything else unchanged."""
    if isinstance(value, DictConfig | ListConfig):
        return OmegaConf.to_container(value, resolve=True)
    return value


ENV_KEYS = (
    "layout",
    "start",
    "target",
    "dynamic",
    "obstacle_speed",
    "max_steps",
    "step_length",
    "goal_radius",
    "robot_radius",
    "action",
    "num_headings",
    "lidar_rays",
    "lidar_range",
    "reward",
    "random_layout",
    "layout_seeds",
    "min_target_distance",
    "edge_target_prob",
)


def env_kwargs(env_cfg: Mapping[str, Any], **overrides: Any) -> dict[str, Any]:
    """Keyword arguments of :class:`~rsac_rl.envs.FieldEnv` from the ``env`` config group."""
    kw = {k: to_plain(env_cfg[k]) for k in ENV_KEYS if k in env_cfg}
    layout = kw.get("layout")
    if isinstance(layout, str) and layout not in ("paper", "random"):
        kw["layout"] = str(Path(layout).expanduser().resolve())
    kw.update(overrides)
    return kw


def _fail(key: str, value: Any, allowed: str) -> None:
    raise ConfigError(f"{key}={value!r} is invalid: {allowed}")


def _num(cfg: Mapping[str, Any], key: str, lo: float | None = None, hi: float | None = None, **kw: Any) -> None:
    """Check ``cfg[key]`` is a number in a range (``lo``/``hi`` exclusive unless ``lo_incl``/``hi_incl``)."""
    path = kw.get("path", key)
    if key not in cfg or cfg[key] is None:
        if kw.get("optional"):
            return
        _fail(path, None, "a number is required")
    v = cfg[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        _fail(path, v, "must be a finite number")
    if kw.get("integer") and not isinstance(v, int):
        _fail(path, v, "must be an integer")
    lo_ok = lo is None or (v >= lo if kw.get("lo_incl") else v > lo)
    hi_ok = hi is None or (v <= hi if kw.get("hi_incl", True) else v < hi)
    if not (lo_ok and hi_ok):
        lo_s = "" if lo is None else ("[" if kw.get("lo_incl") else "(") + f"{lo:g}"
        hi_s = "" if hi is None else f"{hi:g}" + ("]" if kw.get("hi_incl", True) else ")")
        _fail(path, v, f"must be in {lo_s or '(-inf'}, {hi_s or 'inf)'}")


def validate(cfg: DictConfig) -> None:
    """Reject a bad config with one :class:`ConfigError` naming the key (before any run artefact exists).

    The env itself re-checks geometry (start/target inside an obstacle, layout files) when it is built,
    which :func:`rsac_rl.envs.FieldEnv` does in the same early phase.
    """
    _num(cfg, "threads", 0, integer=True, optional=True)
    env = cfg.env
    _validate_env(env, "env")
    over = cfg.eval.get("env") if "eval" in cfg else None
    if over:
        if not isinstance(over, Mapping):
            _fail("eval.env", over, "must be a mapping of env keys (e.g. {layout_seeds: [100000, 110000]})")
        unknown = sorted(set(over) - set(ENV_KEYS))
        if unknown:
            _fail(f"eval.env.{unknown[0]}", over[unknown[0]], "not an env key: one of " + ", ".join(ENV_KEYS))
        _validate_env(eval_env_config(cfg), "eval.env")
    if "algo" in cfg:
        a = cfg.algo
        if a.name not in ALGOS:
            _fail("algo.name", a.name, "one of " + ", ".join(ALGOS))
        _num(a, "n_step", 0, integer=True, path="algo.n_step")
        _num(a, "gamma", 0, 1, hi_incl=True, path="algo.gamma")
        _num(a, "batch_size", 0, integer=True, path="algo.batch_size")
        _num(a, "buffer_size", 0, integer=True, path="algo.buffer_size")
        _num(a, "lr", 0, path="algo.lr")
        _num(a, "alpha", 0, 1, lo_incl=True, path="algo.alpha")
        _num(a, "beta", 0, 1, lo_incl=True, path="algo.beta")
        _num(a, "utd_ratio", 0, path="algo.utd_ratio")
        _num(a, "target_update", 0, 1, path="algo.target_update")
        _num(a, "expert_ratio", 0, 1, lo_incl=True, path="algo.expert_ratio")
        _num(a, "pretrain_steps", 0, lo_incl=True, integer=True, path="algo.pretrain_steps")
        _num(a, "pretrain_batch_size", 0, integer=True, optional=True, path="algo.pretrain_batch_size")
        _num(a, "pretrain_lr", 0, optional=True, path="algo.pretrain_lr")
        _num(a, "grad_clip", 0, optional=True, path="algo.grad_clip")
        if a.name in DQN_ALGOS:
            _validate_dqn(a, env)
        else:
            _num(a, "bc_weight", 0, lo_incl=True, path="algo.bc_weight")
            _num(a, "alpha_init", 0, path="algo.alpha_init")
            _num(a, "target_entropy_weight", 0, 1, path="algo.target_entropy_weight")
    if "model" in cfg:
        _num(cfg.model, "hidden", 0, integer=True, path="model.hidden")
        _num(cfg.model, "depth", 0, integer=True, path="model.depth")
    if "collector" in cfg:
        c = cfg.collector
        _num(c, "num_envs", 0, integer=True, path="collector.num_envs")
        _num(c, "frames_per_batch", 0, integer=True, path="collector.frames_per_batch")
        _num(c, "total_frames", 0, lo_incl=True, integer=True, path="collector.total_frames")
        _num(c, "init_random_frames", 0, lo_incl=True, integer=True, path="collector.init_random_frames")
    if "eval" in cfg:
        _num(cfg.eval, "episodes", 0, integer=True, path="eval.episodes")
        _num(cfg.eval, "max_steps", 0, integer=True, optional=True, path="eval.max_steps")
    if "expert" in cfg:
        _num(cfg.expert, "clearance", 0, lo_incl=True, path="expert.clearance")
        _num(cfg.expert, "noise", 0, lo_incl=True, path="expert.noise")
        _num(cfg.expert, "episodes", 0, integer=True, path="expert.episodes")
        _num(cfg.expert, "frames", 0, integer=True, path="expert.frames")
        _num(cfg.expert, "dagger_rounds", 0, lo_incl=True, integer=True, optional=True, path="expert.dagger_rounds")
        _num(cfg.expert, "dagger_steps", 0, integer=True, optional=True, path="expert.dagger_steps")
    if "logger" in cfg and cfg.logger.backend not in ("csv", "tensorboard", "wandb", "mlflow", "", None):
        _fail("logger.backend", cfg.logger.backend, "one of csv, tensorboard, wandb, mlflow")


def _validate_env(env: Mapping[str, Any], prefix: str) -> None:
    """The numeric and choice keys of an ``env`` group (``prefix`` names it in the message)."""
    for key in ("step_length", "goal_radius", "lidar_range"):
        _num(env, key, 0, path=f"{prefix}.{key}")
    for key in ("robot_radius", "obstacle_speed", "min_target_distance"):
        _num(env, key, 0, lo_incl=True, path=f"{prefix}.{key}")
    for key in ("max_steps", "num_headings", "num_envs"):
        _num(env, key, 0, integer=True, path=f"{prefix}.{key}")
    _num(env, "lidar_rays", 0, lo_incl=True, integer=True, path=f"{prefix}.lidar_rays")
    if env.get("action") not in ("continuous", "discrete"):
        _fail(f"{prefix}.action", env.get("action"), "one of continuous, discrete")


def eval_env_config(cfg: DictConfig) -> DictConfig:
    """The env group the final evaluation uses: ``env`` with the ``eval.env`` overrides merged in (e.g.
    held-out ``layout_seeds``, another ``layout`` file, ``dynamic: true``); plain ``env`` when there are none."""
    over = cfg.eval.get("env") if "eval" in cfg else None
    if not over:
        return cfg.env
    return OmegaConf.merge(cfg.env, over)  # type: ignore[return-value]


def layout_seed_overlap(train_env: Mapping[str, Any], eval_env: Mapping[str, Any]) -> tuple[int, int] | None:
    """The ``[low, high)`` range of field seeds both envs draw from when both use ``layout=random``, else None.

    A held-out evaluation (``+experiment=generalist_layouts``) must give None: no evaluated field was trained on.
    """
    if train_env.get("layout") != "random" or eval_env.get("layout") != "random":
        return None
    (a, b), (c, d) = (tuple(int(v) for v in e.get("layout_seeds", (0, 10_000))) for e in (train_env, eval_env))
    lo, hi = max(a, c), min(b, d)
    return (lo, hi) if lo < hi else None


def _validate_dqn(a: Mapping[str, Any], env: Mapping[str, Any]) -> None:
    """The DQN / D3QN keys of ``conf/algo/dqn.yaml``."""
    if env.get("action") != "discrete":
        _fail("env.action", env.get("action"), f"algo.name={a['name']} acts on headings: must be discrete")
    for key in ("eps_init", "eps_end"):
        _num(a, key, 0, 1, lo_incl=True, path=f"algo.{key}")
    if a["eps_end"] > a["eps_init"]:
        _fail("algo.eps_end", a["eps_end"], f"must be <= algo.eps_init={a['eps_init']} (epsilon only decreases)")
    _num(a, "eps_annealing_frames", 1, lo_incl=True, integer=True, path="algo.eps_annealing_frames")
    _num(a, "hard_update_interval", 1, lo_incl=True, integer=True, optional=True, path="algo.hard_update_interval")
    _num(a, "margin", 0, lo_incl=True, path="algo.margin")
    for key in ("double", "dueling", "expert_pretrain", "prioritized"):
        if not isinstance(a.get(key), bool):
            _fail(f"algo.{key}", a.get(key), "must be true or false")
    if a.get("loss_function", "l2") not in ("l2", "l1", "smooth_l1"):
        _fail("algo.loss_function", a.get("loss_function"), "one of l2, l1, smooth_l1")


def eval_env_record(cfg: DictConfig, train_env: Mapping[str, Any] | None) -> dict[str, Any]:
    """What ``eval.json`` says about the evaluated env: the ``eval.env`` overrides and, when the policy's
    training env is known (``train_env``: ``cfg.env`` in ``rsac-train``, the checkpoint's in ``rsac-eval``, None
    for the expert) and either side uses random fields, the fields trained on and evaluated on and the
    overlap of their seed ranges (None for a held-out evaluation)."""
    rec: dict[str, Any] = {"eval_env": to_plain(cfg.eval.get("env")) or {}}
    if train_env is None:
        return rec
    ev, tr = eval_env_config(cfg), train_env

    def fields(e: Mapping[str, Any]) -> Any:
        return to_plain(e.get("layout_seeds", [0, 10_000])) if e.get("layout") == "random" else e.get("layout")

    if tr.get("layout") == "random" or ev.get("layout") == "random":
        overlap = layout_seed_overlap(tr, ev)
        rec["layouts"] = {"train": fields(tr), "eval": fields(ev), "overlap": list(overlap) if overlap else None}
    return rec
