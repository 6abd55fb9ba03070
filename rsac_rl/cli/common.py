"""What every Hydra console script shares: the typed schemas registered, the command line checked before
Hydra runs (renamed, unknown or mistyped keys fail at once with exit code 2 and one line), and a task
split into a ``check`` phase (bad config or input: exit 2, one logged line, no run artefact) and the work.
"""

from __future__ import annotations

import difflib
import logging
import sys
from collections.abc import Callable, Sequence

from omegaconf import DictConfig, OmegaConf

from rsac_rl.config_checks import validate
from rsac_rl.configs import REMOVED_HINT, RENAMED_KEYS, ConfigError, conf_dir, register_configs

log = logging.getLogger("rsac_rl")

__all__ = ["check_command_line", "hydra_app"]

#: Hydra config groups that an override can select (``env=dynamic``, ``+experiment=ablation``).
GROUPS = ("env", "model", "algo", "arm", "experiment")


def _key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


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


def check_command_line(argv: Sequence[str]) -> str | None:
    """One line saying what is wrong with the overrides in ``argv`` (renamed, unknown or mistyped keys,
    syntax), or None when Hydra can compose them. Sweeps are checked with their first value."""
    from hydra import compose, initialize_config_dir

    overrides = [a for a in argv if "=" in a and not a.startswith("-")]
    overrides = [o for o in overrides if not _key(o).startswith(("hydra.", "hydra/"))]
    for o in overrides:
        key = _key(o)
        if key in RENAMED_KEYS:
            new = RENAMED_KEYS[key]
            return (
                f"config key {key!r} was renamed to {new!r}"
                if new
                else f"config key {key!r} was removed: {REMOVED_HINT[key]}"
            )
    try:
        concrete = _concrete(overrides)
        with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
            compose("config", overrides=concrete)
    except Exception as e:  # noqa: BLE001 - any composition error becomes one line
        try:  # an unknown key gets the nearest known one (composes the groups alone: only on this path)
            line = _unknown_key_line(concrete, [o for o in concrete if _key(o) in GROUPS])
        except Exception:  # noqa: BLE001 - the groups themselves do not compose: Hydra's message says why
            line = None
        parts = [str(e)] + ([str(e.__cause__)] if e.__cause__ is not None else [])
        return line or " ".join(" ".join(parts).split())
    return None


def _fail(message: str) -> None:
    if not logging.getLogger().handlers:
        logging.basicConfig(level=logging.INFO, format="[%(name)s] %(levelname)s: %(message)s")
    log.error("%s", message)
    sys.exit(2)


def hydra_app(
    run: Callable[[DictConfig], None], check: Callable[[DictConfig], None] | None = None, *, job_name: str
) -> None:
    """Run a Hydra app over ``conf/config.yaml``: the command line is checked first, then every config is
    validated (:func:`rsac_rl.config_checks.validate`) and ``check(cfg)`` run; a :class:`ConfigError` or
    ``ValueError`` there exits with code 2 and one logged line before any work. Then ``run(cfg)``.
    ``job_name`` names the job's log file (``RUN/<job_name>.log``) and Hydra's ``hydra.job.name``."""
    import hydra

    register_configs()
    line = check_command_line(sys.argv[1:])
    if line:
        _fail(line)
    if not any(a.startswith("hydra.job.name=") for a in sys.argv[1:]):
        # beside the user's overrides: Hydra's parser takes the positional overrides as one contiguous run
        first = next((i for i, a in enumerate(sys.argv) if i and "=" in a and not a.startswith("-")), len(sys.argv))
        sys.argv.insert(first, f"hydra.job.name={job_name}")

    @hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="config")
    def _main(cfg: DictConfig) -> None:
        try:
            validate(cfg)
            if check is not None:
                check(cfg)
        except (ConfigError, ValueError) as e:
            _fail(str(e))
        run(cfg)

    _main()
