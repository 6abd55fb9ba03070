"""What every Hydra console script shares: the typed schemas registered, the command line checked before
Hydra runs (renamed, unknown or mistyped keys, a group option that does not exist: exit code 2 and one
line), ``--help`` generated from ``conf/`` (:mod:`rsac_rl.cli.help`), and a task split into a ``check`` phase
(bad config or input: exit 2, one line, the run dir put back as it was: :mod:`rsac_rl.cli.rundir`) and the
work. Every error is one line ``[rsac_rl] ERROR: ...`` (:mod:`rsac_rl.cli.errors`), Hydra's composition
errors included. Nothing here imports torch: the checks that need none answer in about a second.
"""

from __future__ import annotations

import difflib
import logging
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NoReturn

from omegaconf import DictConfig, OmegaConf, open_dict

from rsac_rl.cli.errors import usage_error
from rsac_rl.config_checks import validate
from rsac_rl.configs import REMOVED_HINT, RENAMED_KEYS, ConfigError, conf_dir, register_configs

log = logging.getLogger("rsac_rl")

__all__ = ["check_command_line", "fail", "hydra_app"]

#: Hydra's flags that pick what a command does, of which one may be given (short and long spelling).
_MODE_FLAGS = (("--run", "-r"), ("--multirun", "-m"), ("--cfg", "-c"), ("--info", "-i"), ("--shell-completion", "-sc"))
#: Hydra config groups that an override can select (``env=dynamic``, ``+experiment=ablation``).
GROUPS = ("env", "model", "algo", "arm", "experiment")


def _key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def _is_override(arg: str) -> bool:
    """Whether a command-line argument is a Hydra override (``key=value``, ``+key=value``, ``~key``)."""
    return "=" in arg and not arg.startswith("-") or arg.startswith("~")


def _concrete(overrides: list[str]) -> list[str]:
    """The overrides with every sweep (``a,b``, ``range(...)``) replaced by its first value."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    out = []
    for o in OverridesParser.create().parse_overrides(overrides):
        if o.is_sweep_override():
            out.append(f"{o.get_key_element()}={next(iter(o.sweep_string_iterator()))}")
        else:
            out.append(o.input_line or f"{o.get_key_element()}={o.get_value_element_as_str()}")
    return out


def _flat_keys(cfg: DictConfig, prefix: str = "") -> list[str]:
    keys = []
    for k, v in cfg.items_ex(resolve=False):
        path = f"{prefix}{k}"
        keys.append(path)
        if isinstance(v, DictConfig):
            keys += _flat_keys(v, path + ".")
    return keys


def _unknown_key_line(overrides: list[str], groups_only: list[str]) -> str | None:
    """``unknown config key ...`` for the first override whose key the composed config does not have."""
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        base = compose("config", overrides=groups_only)
    keys = _flat_keys(base)
    for o in overrides:
        key = _key(o)
        if o.startswith(("+", "~")) or key in GROUPS or key.startswith("eval.env."):
            continue
        if OmegaConf.select(base, key, default="<missing>") == "<missing>":
            near = difflib.get_close_matches(key, keys, n=1)
            return f"unknown config key {key!r}" + (f" (did you mean {near[0]!r}?)" if near else "")
    return None


def _group_option_line(overrides: list[str]) -> str | None:
    """``GROUP=OPTION: no such option ...`` for the first group override (every value of a sweep) whose option
    is no YAML file of ``conf/GROUP/`` (the schemas of ``schema/`` are none)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from rsac_rl.cli.help import group_options

    for o in OverridesParser.create().parse_overrides(overrides):
        group = o.key_or_group
        if group not in GROUPS or o.is_delete() or o.package:
            continue
        try:
            values = list(o.sweep_string_iterator()) if o.is_sweep_override() else [o.get_value_element_as_str()]
        except Exception:  # noqa: BLE001 - a glob or range over options: Hydra expands it, composition checks it
            continue
        options = group_options(group)
        for v in values:
            if v not in options:
                add = "+" if group in ("experiment", "arm") else ""
                return f"{add}{group}={v}: no such option of config group {group!r} (one of: {', '.join(options)})"
    return None


def _composition_line(e: Exception) -> str:
    """Hydra's composition error as one line, without its config search path."""
    parts = [str(e)] + ([str(e.__cause__)] if e.__cause__ is not None else [])
    return " ".join(" ".join(parts).split("Config search path:")[0].split())


def _renamed_or_deleted_line(overrides: list[str]) -> str | None:
    """The line for the first override of a renamed or removed key, or one deleting a key (``~seed``: the
    config keys are all needed; only a group can be left out, ``~arm``)."""
    for o in overrides:
        key = _key(o)
        if key in RENAMED_KEYS:
            new = RENAMED_KEYS[key]
            return (
                f"config key {key!r} was renamed to {new!r}"
                if new
                else f"config key {key!r} was removed: {REMOVED_HINT[key]}"
            )
        if o.startswith("~") and key not in GROUPS and not key.startswith("eval.env."):
            return f"{o.split('=', 1)[0]}: a config key cannot be deleted (give it a value: {key}=VALUE)"
    return None


def check_command_line(argv: Sequence[str]) -> str | None:
    """One line saying what is wrong with the overrides in ``argv`` (renamed, deleted, unknown or mistyped keys,
    a group option that does not exist, a bad ``hydra.*`` override, syntax), or None when Hydra can compose
    them. Sweeps are composed with their first value (every value of a group sweep is checked)."""
    from hydra import compose, initialize_config_dir

    modes = [m for m in _MODE_FLAGS if any(a in m for a in argv)]
    if len(modes) > 1:
        given, each = " and ".join(m[0] for m in modes), ", ".join(m[0] for m in _MODE_FLAGS)
        return f"{given} exclude each other: give one of {each}"
    if _MODE_FLAGS[-1] in modes:  # its install=bash is no override
        return None
    every = [a for a in argv if _is_override(a)]
    overrides = [o for o in every if not _key(o).startswith(("hydra.", "hydra/"))]
    line = _renamed_or_deleted_line(overrides)
    if line:
        return line
    concrete = overrides
    try:
        line = _group_option_line(overrides)
        if line:
            return line
        concrete = _concrete(overrides)
        hydra_part = _concrete([o for o in every if o not in overrides])
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            compose("config", overrides=concrete + hydra_part, return_hydra_config=bool(hydra_part))
    except Exception as e:  # noqa: BLE001 - any composition error becomes one line
        try:  # an unknown key gets the nearest known one (composes the groups alone: only on this path)
            line = _unknown_key_line(concrete, [o for o in concrete if _key(o) in GROUPS])
        except Exception:  # noqa: BLE001 - the groups themselves do not compose: Hydra's message says why
            line = None
        return line or _composition_line(e)
    return None


def fail(message: str) -> NoReturn:
    """Exit with status 2 and one line ``[rsac_rl] ERROR: message``; inside a Hydra job (the check phase),
    the job's run dir is first put back as it was before this command (:func:`rsac_rl.cli.rundir.undo_run_dir`)."""
    from hydra.core.hydra_config import HydraConfig

    from rsac_rl.cli.rundir import undo_run_dir

    if HydraConfig.initialized():
        undo_run_dir(HydraConfig.get().runtime.output_dir)
    usage_error(message)


#: The name of the run-dir guard among Hydra's callbacks (``hydra.callbacks``).
_GUARD = "rsac_rl_run_dir"
_HELP_FLAGS = ("--help", "-h")


def _help_overrides(argv: Sequence[str], prog: str, description: str) -> list[str]:
    """For ``--help``: the help page of the config composed with ``argv``'s overrides, stored as Hydra's help
    config (:func:`rsac_rl.cli.help.register_help`); returns the override that selects it."""
    from hydra import compose, initialize_config_dir

    from rsac_rl.cli.help import HELP_NAME, register_help

    overrides = _concrete([a for a in argv if _is_override(a) and not _key(a).startswith(("hydra.", "hydra/"))])
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        cfg = compose("config", overrides=overrides, return_hydra_config=True)
    choices = dict(cfg.hydra.runtime.choices)
    with open_dict(cfg):
        del cfg["hydra"]
    register_help(prog, description, cfg, choices)
    return [f"hydra/help={HELP_NAME}"]


def _hydra_overrides(argv: Sequence[str], job_name: str) -> list[str]:
    """What :func:`hydra_app` adds to the command line: the job's name (unless given) and the run-dir guard."""
    extra = [] if any(a.startswith("hydra.job.name=") for a in argv) else [f"hydra.job.name={job_name}"]
    return [*extra, f"+hydra.callbacks.{_GUARD}._target_=rsac_rl.cli.rundir.RunDirGuard"]


def hydra_app(
    run: Callable[[DictConfig], None],
    check: Callable[[DictConfig], None] | None = None,
    *,
    job_name: str,
    prog: str | None = None,
    description: str = "",
) -> None:
    """Run a Hydra app over ``conf/config.yaml``: the command line is checked first, then every config is
    validated (:func:`rsac_rl.config_checks.validate`) and ``check(cfg)`` run; a :class:`ConfigError` or
    ``ValueError`` there exits with code 2 and one line before any work, and leaves the run dir as it found
    it (:func:`fail`). Then ``run(cfg)``. ``job_name`` names the job's log file (``RUN/<job_name>.log``) and
    Hydra's ``hydra.job.name``; ``prog`` (default: the script's name) and ``description`` head ``--help``."""
    import hydra

    from rsac_rl.cli.rundir import forget

    register_configs()
    forget()
    argv = sys.argv[1:]
    line = check_command_line(argv)
    if line:
        usage_error(line)
    extra = _hydra_overrides(argv, job_name)
    if any(a in _HELP_FLAGS for a in argv):
        prog = prog or Path(sys.argv[0]).name
        about = " ".join(description.split("\n\n")[0].replace("``", "").split()).removeprefix(f"{prog}:")
        extra += _help_overrides(argv, prog, about.strip())
    if not any(a in _MODE_FLAGS[-1] for a in argv):  # shell completion's install=bash is no override
        # Hydra's parser takes the positional overrides as one contiguous run: the flags first, then every
        # override (``rsac-train algo=dqn --help seed=3`` works), ours ahead of the user's
        flags = [a for a in argv if not _is_override(a)]
        sys.argv[1:] = [*flags, *extra, *(a for a in argv if _is_override(a))]

    @hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="config")
    def _main(cfg: DictConfig) -> None:
        try:
            validate(cfg)
            if check is not None:
                check(cfg)
        except (ConfigError, ValueError) as e:
            fail(str(e))
        run(cfg)

    try:
        _main()
    except BrokenPipeError:  # the reader of --help or --cfg went away (``| head``): no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(1)
