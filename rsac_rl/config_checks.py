"""Range checks of a composed config: every field's ``lo``/``hi``/``choices`` metadata in the schemas of
:mod:`rsac_rl.configs`, unknown keys, and the few rules that tie two keys together. One :class:`ConfigError`
names the key, the value and what is allowed, before any run artefact exists. :func:`check_section` also checks
keyword arguments against a schema (``FieldEnv``'s, the DQN builders').
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from typing import Any

from omegaconf import DictConfig

from rsac_rl.configs import (
    ALGOS,
    DQN_ALGOS,
    STATELESS_EXPERTS,
    CollectorConfig,
    Config,
    ConfigError,
    DQNConfig,
    EnvConfig,
    EvalConfig,
    ExpertConfig,
    LoggerConfig,
    ModelConfig,
    SACConfig,
    eval_env_config,
    to_plain,
)

__all__ = ["algo_schema", "check_epsilon", "check_section", "validate"]


def _fail(key: str, value: Any, allowed: str) -> None:
    raise ConfigError(f"{key}={value!r} is invalid: {allowed}")


def _check_field(f: dataclasses.Field, value: Any, path: str, hint: Any = None) -> None:
    meta = f.metadata
    if hint in (int, int | None) and value is not None and (isinstance(value, bool) or not isinstance(value, int)):
        _fail(path, value, "must be an integer")
    if "choices" in meta and value not in meta["choices"]:
        _fail(path, value, "one of " + ", ".join(str(c) for c in meta["choices"] if c not in ("", None)))
    if "lo" not in meta or value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        _fail(path, value, "must be a finite number")
    lo, hi, lo_incl, hi_incl = meta["lo"], meta["hi"], meta["lo_incl"], meta["hi_incl"]
    lo_ok = lo is None or (value >= lo if lo_incl else value > lo)
    hi_ok = hi is None or (value <= hi if hi_incl else value < hi)
    if not (lo_ok and hi_ok):
        lo_s = "(-inf" if lo is None else ("[" if lo_incl else "(") + f"{lo:g}"
        hi_s = "inf)" if hi is None else f"{hi:g}" + ("]" if hi_incl else ")")
        _fail(path, value, f"must be in {lo_s}, {hi_s}")


def check_section(schema: type, section: Mapping[str, Any], prefix: str) -> None:
    """Check every ranged/choice field of ``schema`` in ``section`` (recursing into nested dataclasses);
    raises :class:`ConfigError` naming ``prefix.key``. Unknown keys are an error too."""
    names = {f.name for f in dataclasses.fields(schema)}
    hints = typing.get_type_hints(schema)
    for key in section:
        if key not in names:
            _fail(
                f"{prefix}.{key}", section[key], "not a key of " + prefix + " (one of " + ", ".join(sorted(names)) + ")"
            )
    for f in dataclasses.fields(schema):
        if f.name not in section:
            continue
        value = section[f.name]
        nested = hints[f.name]
        if isinstance(nested, type) and dataclasses.is_dataclass(nested) and isinstance(value, Mapping):
            check_section(nested, value, f"{prefix}.{f.name}")
        else:
            _check_field(f, to_plain(value), f"{prefix}.{f.name}", hints[f.name])


def algo_schema(name: str) -> type:
    """The ``algo`` schema of algorithm ``name``."""
    return DQNConfig if name in DQN_ALGOS else SACConfig


def validate(cfg: DictConfig) -> None:
    """Reject a bad config with one :class:`ConfigError` naming the key (before any run artefact exists).

    Checks every section against its schema's ranges and choices, then the rules that tie keys together.
    The env re-checks geometry (start/target inside an obstacle, layout files) when it is built.
    """
    sections = {"env": EnvConfig, "model": ModelConfig, "collector": CollectorConfig, "expert": ExpertConfig}
    sections |= {"eval": EvalConfig, "logger": LoggerConfig}
    for key, schema in sections.items():
        if key in cfg:
            check_section(schema, {k: v for k, v in cfg[key].items() if k != "env"}, key)
    top = {f.name: f for f in dataclasses.fields(Config)}
    for key in cfg:
        if key not in top:  # ``+name=value`` adds a key to the struct config: none is read
            _fail(str(key), cfg[key], "not a config key (one of " + ", ".join(sorted(top)) + ")")
    for key in ("threads", "checkpoint_interval", "policy"):
        if key in cfg:
            _check_field(top[key], cfg[key], key)
    over = cfg.eval.get("env") if "eval" in cfg else None
    if over:
        check_section(EnvConfig, over, "eval.env")
        check_section(EnvConfig, eval_env_config(cfg), "eval.env")
    env = cfg.get("env") or {}
    robot = env.get("robot") or {}
    if "expert" in cfg and robot.get("kinematics", "holonomic") != "holonomic":
        from rsac_rl.planning.expert import STEERING_KINDS  # a steering robot's expert tracks the planner's path

        if cfg.expert.get("kind") not in STEERING_KINDS:
            _fail("expert.kind", cfg.expert.get("kind"), f"a steering robot's expert is one of {STEERING_KINDS}")
    if "expert" in cfg and cfg.expert.get("slot_lifetime", 0):
        from rsac_rl.envs.layouts import draws_generated_fields  # the test FieldEnv itself uses to pick slots

        if not draws_generated_fields(env.get("layout"), env.get("random_layout")):
            allowed = "only for generated fields (env.layout=random with a real-field env.random_layout.generator): 0"
            _fail("expert.slot_lifetime", cfg.expert.slot_lifetime, allowed)
    if "algo" in cfg:
        a = cfg.algo
        if a.get("name") not in ALGOS:
            _fail("algo.name", a.get("name"), "one of " + ", ".join(ALGOS))
        check_section(algo_schema(a.name), a, "algo")
        if a.name not in DQN_ALGOS and a.bc_online:  # training/online_labels.py: a stateless expert labels
            if a.bc_weight <= 0:
                _fail("algo.bc_online", True, "labels online states for the BC term: needs algo.bc_weight > 0")
            if cfg.expert.kind not in STATELESS_EXPERTS:
                _fail("expert.kind", cfg.expert.kind, f"algo.bc_online needs a stateless expert: {STATELESS_EXPERTS}")
        if a.name not in DQN_ALGOS and a.get("progress_reward", "euclidean") != "euclidean" and not a.bc_online:
            _fail(
                "algo.progress_reward",
                a.progress_reward,
                "the online labels' planner measures it: needs algo.bc_online",
            )
        if a.name in DQN_ALGOS:
            if cfg.env.get("action") != "discrete":
                _fail("env.action", cfg.env.get("action"), f"algo.name={a.name} acts on headings: must be discrete")
            check_epsilon(a.eps_init, a.eps_end)


def check_epsilon(eps_init: float, eps_end: float) -> None:
    """Epsilon-greedy exploration only anneals down: ``algo.eps_end <= algo.eps_init``."""
    if eps_end > eps_init:
        _fail("algo.eps_end", eps_end, f"must be <= algo.eps_init={eps_init} (epsilon only decreases)")
