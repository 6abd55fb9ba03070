"""``--help`` of the Hydra console scripts, generated from ``conf/``: every config key with its value and the
one-line comment its YAML file gives it, and every config group's options with each option file's first
comment line. Nothing is copied by hand: a key or comment added to a YAML file shows up here.

:func:`register_help` stores the text as Hydra's help config (``hydra/help``, a custom ``template``; Hydra
fills in ``$FLAGS_HELP``); :func:`rsac_rl.cli.common.hydra_app` selects it when ``--help`` is given. The
values are those of the config composed with the command line's overrides (``rsac-train algo=dqn --help``
shows DQN's keys and comments). The schema group (``schema/``, :data:`rsac_rl.configs.SCHEMA_GROUP`) is no
option and is not listed.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, ListConfig, OmegaConf

from rsac_rl.configs import conf_dir

__all__ = ["HELP_NAME", "file_comments", "group_options", "help_text", "key_comments", "register_help"]

#: The name of the help config in Hydra's ``hydra/help`` group.
HELP_NAME = "rsac_rl"
#: Groups selected in ``conf/config.yaml``'s defaults, then groups added with ``+GROUP=OPTION``.
SELECTED, ADDED = ("env", "model", "algo"), ("experiment", "arm")
_KEY = re.compile(r"^(?P<indent> *)(?P<key>[A-Za-z_][\w-]*):(?P<rest>.*)$")
_COLUMN = 44  # where the comments start in the listing


def _comment_in(rest: str) -> int:
    """The index of the ``#`` that starts a comment in a YAML line's value part (-1: none)."""
    if rest.lstrip().startswith("#"):
        return rest.index("#")
    return rest.find(" #") + 1 if " #" in rest else -1


def file_comments(path: Path) -> dict[str, str]:
    """``dotted key -> comment`` of one YAML file (keys relative to the file's package; a comment-only line
    right below a key's comment, at the same column, continues it; the defaults list is skipped)."""
    notes: dict[str, str] = {}
    stack: list[tuple[int, str]] = []
    last: tuple[str, int] | None = None  # the key whose comment may continue, and its column
    for line in path.read_text().splitlines():
        stripped = line.strip()
        if not stripped or stripped.startswith("- "):
            last = None if not stripped else last
            continue
        if stripped.startswith("#"):
            if last is not None and line.index("#") == last[1]:
                notes[last[0]] += " " + stripped.lstrip("#").strip()
            continue
        m = _KEY.match(line)
        last = None
        if m is None:
            continue
        indent = len(m["indent"])
        while stack and stack[-1][0] >= indent:
            stack.pop()
        stack.append((indent, m["key"]))
        dotted = ".".join(k for _, k in stack)
        at = _comment_in(m["rest"])
        if at >= 0 and dotted != "defaults":
            notes[dotted] = m["rest"][at:].lstrip("#").strip()
            last = (dotted, len(line) - len(m["rest"]) + at)
    return notes


def _package(path: Path, default: str) -> str:
    """The file's ``# @package`` (``""`` for ``_global_``), else ``default``."""
    for line in path.read_text().splitlines()[:3]:
        if line.startswith("# @package"):
            pkg = line.split(None, 2)[2].strip()
            return "" if pkg == "_global_" else pkg
    return default


def _chain(group: str, option: str, package: str | None = None) -> list[tuple[Path, str]]:
    """``(file, package)`` of ``group/option`` and then of the YAML files its defaults list names (the schema
    entries, overrides and ``_self_`` aside), most derived first."""
    path = conf_dir() / group / f"{option}.yaml"
    if not path.is_file():
        return []
    out = [(path, _package(path, group) if package is None else package)]
    for item in (yaml.safe_load(path.read_text()) or {}).get("defaults", []):
        if not isinstance(item, str) or item == "_self_":
            continue
        name, _, pkg = item.partition("@")
        sub_group, _, sub = name.lstrip("/").rpartition("/") if name.startswith("/") else (group, "", name)
        out += _chain(sub_group, sub, None if pkg in ("", "_here_") else pkg)
    return out


def key_comments(choices: Mapping[str, Any]) -> dict[str, str]:
    """``full dotted key -> comment`` for the chosen group options (``{"algo": "sac", ...}``): an experiment's or
    arm's comment first, then the algo's, model's, env's, then ``conf/config.yaml``'s."""
    sources: list[tuple[Path, str]] = []
    for group in (*ADDED, "algo", "model", "env"):
        if choices.get(group):
            sources += _chain(group, str(choices[group]))
    sources.append((conf_dir() / "config.yaml", ""))
    notes: dict[str, str] = {}
    for path, pkg in sources:
        for key, note in file_comments(path).items():
            notes.setdefault(f"{pkg}.{key}" if pkg else key, note)
    return notes


def group_options(group: str) -> list[str]:
    """The options of config group ``group``: the YAML files in ``conf/<group>/`` (never the schemas)."""
    return sorted(p.stem for p in (conf_dir() / group).glob("*.yaml"))


def _first_comment(path: Path) -> str:
    """The first comment line of a YAML file (its ``# @package`` line aside)."""
    for line in path.read_text().splitlines():
        if line.startswith("#") and not line.startswith("# @package"):
            return line.lstrip("#").strip()
        if line.strip() and not line.startswith("#"):
            break
    return ""


def _groups_part(choices: Mapping[str, Any]) -> list[str]:
    """The config groups, their options and each option's first comment line."""
    lines = ["== Config groups: GROUP=OPTION (experiment, arm: +GROUP=OPTION, added to the defaults) =="]
    for group in (*SELECTED, *ADDED):
        now = choices.get(group)
        lines.append(f"{group}" + (f" (now: {now})" if now else ""))
        for option in group_options(group):
            lines.append(f"  {option:<22}{_first_comment(conf_dir() / group / f'{option}.yaml')}")
    return lines


def _value(value: Any) -> str:
    """A leaf value as it reads in YAML (lists and mappings inline, interpolations as written)."""
    if isinstance(value, ListConfig | DictConfig):
        return json.dumps(OmegaConf.to_container(value, resolve=False))
    if value is None or isinstance(value, bool):
        return json.dumps(value)
    return str(value)


def _config_part(cfg: DictConfig, notes: Mapping[str, str], prefix: str = "", depth: int = 0) -> list[str]:
    """The composed config as YAML, each key followed by its comment."""
    lines = []
    for key, value in cfg.items_ex(resolve=False):
        dotted, pad = f"{prefix}{key}", "  " * depth
        note = notes.get(dotted, "")
        nested = isinstance(value, DictConfig) and len(value) > 0
        text = f"{pad}{key}:" if nested else f"{pad}{key}: {_value(value)}"
        lines.append(f"{text:<{_COLUMN}}  # {note}" if note else text)
        if nested:
            lines += _config_part(value, notes, dotted + ".", depth + 1)
    return lines


def help_text(prog: str, description: str, cfg: DictConfig, choices: Mapping[str, Any]) -> str:
    """The whole help page (Hydra's ``$FLAGS_HELP`` left in, for Hydra to fill in)."""
    lines = [f"{prog}: {description}".rstrip(), ""]
    lines += [
        f"usage: {prog} [GROUP=OPTION ...] [KEY=VALUE ...]   one run (run dir: hydra.run.dir=DIR)",
        f"       {prog} -m [KEY=A,B ...]                       a multirun sweep (hydra.sweep.dir=DIR)",
        "Errors: one line '[rsac_rl] ERROR: ...', exit status 2, no run dir left behind.",
        "",
        *_groups_part(choices),
        "",
        "== Config: KEY=VALUE (the values with the overrides given; the comments are conf/*.yaml's) ==",
        *_config_part(cfg, key_comments(choices)),
        "",
        "== Hydra flags (--hydra-help: Hydra's own config groups) ==",
    ]
    return "\n".join(lines) + "\n"


def register_help(prog: str, description: str, cfg: DictConfig, choices: Mapping[str, Any]) -> None:
    """Store the help page as ``hydra/help/rsac_rl`` in Hydra's ConfigStore (escaped for OmegaConf and for the
    ``string.Template`` Hydra fills it in with)."""
    from hydra.core.config_store import ConfigStore

    text = help_text(prog, description, cfg, choices).replace("$", "$$").replace("$${", "$\\${")
    template = text + "$FLAGS_HELP\n"
    ConfigStore.instance().store(
        group="hydra/help", name=HELP_NAME, node={"app_name": prog, "header": "", "footer": "", "template": template}
    )
