"""The generated pages of the documentation site: nothing here is copied by hand.

- :func:`config_reference`: every config key of every group, with its type and range (the dataclasses of
  ``rsac_rl/configs.py``), its value in each option of its group (the composed ``conf/`` tree) and its one-line
  comment (the YAML files, read by :func:`rsac_rl.cli.help.key_comments`).
- :func:`cli_reference`: each console script's ``--help`` output.
- :func:`results_page`: the tables of the latest ``make paper`` report (``report.json``) and its before / after RL
  tables (``before_after_<grid>.json``), with the command behind each.

``docs/hooks/mkdocs_hooks.py`` adds them to the site at build time (nothing is written into ``docs/``);
``tests/test_docs.py`` checks the config reference against the dataclasses.
"""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
import typing
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]

#: group -> (its schema's dataclass name in rsac_rl.configs, the options whose values are listed)
GROUPS: dict[str, tuple[str, tuple[str, ...]]] = {
    "env": ("EnvConfig", ("static", "dynamic")),
    "model": ("ModelConfig", ("residual", "mlp")),
    "algo (SAC family)": ("SACConfig", ("rsac", "sac")),
    "algo (DQN family)": ("DQNConfig", ("dqn", "d3qn")),
    "collector": ("CollectorConfig", ()),
    "expert": ("ExpertConfig", ()),
    "eval": ("EvalConfig", ()),
    "logger": ("LoggerConfig", ()),
    "top level": ("Config", ()),
}
CLIS = ("train", "eval", "plan", "expert", "report", "export")
#: the make paper report the results page is generated from
PAPER_DIR = "benchmarks/results/make_paper_3789608"


# ------------------------------------------------------------------------------------------ config keys
def _type_name(tp: Any) -> str:
    """A field's type as it reads in Python (``int | None``, ``list[int]``, ``Any``)."""
    if isinstance(tp, type) and not typing.get_args(tp):
        return "Any" if tp is typing.Any else tp.__name__
    if tp is typing.Any:
        return "Any"
    text = str(tp).replace("typing.", "").replace("NoneType", "None")
    return text.replace("Optional[", "").rstrip("]") + " | None" if text.startswith("Optional[") else text


def _range(f: dataclasses.Field) -> str:
    """``(0, 1]``, ``[1, ∞)``, ``one of a, b`` or empty, from the field's metadata."""
    meta = f.metadata
    if "choices" in meta:
        return "one of " + ", ".join(f"`{c}`" for c in meta["choices"])
    if "lo" not in meta:
        return ""
    lo, hi = meta["lo"], meta["hi"]
    left = "(-∞" if lo is None else ("[" if meta["lo_incl"] else "(") + f"{lo:g}"
    right = "∞)" if hi is None else f"{hi:g}" + ("]" if meta["hi_incl"] else ")")
    return f"{left}, {right}"


def schema_keys(schema: type, prefix: str = "") -> list[tuple[str, dataclasses.Field, Any]]:
    """``(dotted key, field, resolved type)`` of every leaf key of a schema dataclass (nested ones expanded)."""
    hints = typing.get_type_hints(schema)
    out = []
    for f in dataclasses.fields(schema):
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            out += schema_keys(tp, f"{prefix}{f.name}.")
        else:
            out.append((f"{prefix}{f.name}", f, tp))
    return out


def _compose(overrides: list[str]) -> Any:
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from rsac_rl.configs import conf_dir

    GlobalHydra.instance().clear()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return compose("config", overrides=overrides)


def _lookup(cfg: Any, dotted: str) -> str:
    from omegaconf import DictConfig, ListConfig, OmegaConf

    node = cfg
    for part in dotted.split("."):
        if not isinstance(node, DictConfig) or part not in node:
            return "—"
        node = node._get_node(part)
    if isinstance(node, DictConfig | ListConfig):
        return "`" + json.dumps(OmegaConf.to_container(node, resolve=False)) + "`"
    value = node._value()
    return "`" + (json.dumps(value) if value is None or isinstance(value, bool) else str(value)) + "`"


def _md(rst: str) -> str:
    """A docstring's reST roles and double backquotes as Markdown code."""
    text = re.sub(r":\w+:`~?([\w.]+)`", lambda m: f"`{m[1].rsplit('.', 1)[-1]}`", rst)
    return " ".join(text.replace("``", "`").split())


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def config_reference() -> str:
    """The config reference page (Markdown): one table per group, every key of its schema."""
    from rsac_rl import configs
    from rsac_rl.cli.help import key_comments

    lines = [
        "# Config reference",
        "",
        "Generated at build time from the schemas in `rsac_rl/configs.py` (key, type, range) and from the",
        "composed `conf/` tree (each option's value and the key's one-line YAML comment); `rsac-train --help`",
        "prints the same comments. A range `(0, 1]` excludes 0 and includes 1. Any key is overridden on the",
        "command line as `GROUP.KEY=VALUE` (`algo.n_step=10`), a group's option as `GROUP=OPTION` (`algo=dqn`).",
        "",
    ]
    for title, (schema_name, options) in GROUPS.items():
        schema = getattr(configs, schema_name)
        group = title.split()[0]
        prefix = "" if group == "top" else f"{group}."
        choices = {"algo": options[0]} if group == "algo" else {group: options[0]} if options else {}
        cfgs = {opt: _compose([f"{group}={opt}"]) for opt in options} or {"default": _compose([])}
        notes = key_comments({"algo": "rsac", "model": "residual", "env": "static", **choices})
        lines += [f"## `{title}`" if group != "top" else "## Top-level keys", ""]
        lines += [f"Schema: `rsac_rl.configs.{schema_name}`. {_md(schema.__doc__ or '')}", ""]
        head = " | ".join(f"`{group}={o}`" for o in options) if options else "default"
        lines += [f"| key | type | range | {head} | comment |", "|---|---|---|" + "---|" * len(cfgs) + "---|"]
        for dotted, f, tp in schema_keys(schema):
            if group == "top" and dotted.split(".")[0] in GROUP_KEYS:
                continue  # a group: its own table
            key = prefix + dotted
            values = " | ".join(_cell(_lookup(c, key)) for c in cfgs.values())
            comment = _cell(notes.get(key, ""))
            lines.append(f"| `{key}` | `{_cell(_type_name(tp))}` | {_range(f)} | {values} | {comment} |")
        lines.append("")
    return "\n".join(lines + _options_part())


def _options_part() -> list[str]:
    """Every option of every config group, with the first comment line of its file."""
    from rsac_rl.cli.help import group_options
    from rsac_rl.configs import conf_dir

    lines = ["## Groups and their options", "", "`GROUP=OPTION` (`experiment` and `arm`: `+GROUP=OPTION`).", ""]
    lines += ["| group | option | what it is (the file's first comment) |", "|---|---|---|"]
    for group in ("env", "model", "algo", "experiment", "arm"):
        for option in group_options(group):
            text = (conf_dir() / group / f"{option}.yaml").read_text().splitlines()
            first = next((t for t in text if t.startswith("#") and not t.startswith("# @package")), "")
            lines.append(f"| `{group}` | `{option}` | {_cell(first.lstrip('#').strip())} |")
    return lines + [""]


#: top-level keys of ``Config`` that are groups (listed in their own tables)
GROUP_KEYS = {"env", "model", "algo", "collector", "expert", "eval", "logger"}


# ------------------------------------------------------------------------------------------------ CLIs
def cli_help(name: str, *subcommand: str) -> str:
    """``rsac-<name> [subcommand] --help`` (run in a fresh process, as a user would)."""
    code = f"import sys; sys.argv[0] = 'rsac-{name}'; from rsac_rl.cli.{name} import main; main()"
    out = subprocess.run(
        [sys.executable, "-c", code, *subcommand, "--help"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
        check=True,
    )
    return out.stdout.rstrip()


def cli_reference() -> str:
    """The CLI reference page: every console script's ``--help``, and each subcommand's (``rsac-report
    before-after``: :data:`rsac_rl.cli.report.SUBCOMMANDS`)."""
    from rsac_rl.cli.report import SUBCOMMANDS as REPORT_SUBCOMMANDS

    subcommands = {"report": tuple(REPORT_SUBCOMMANDS)}
    lines = [
        "# CLI reference",
        "",
        "Generated at build time from each console script's `--help` output (`rsac_rl/cli/`). The Hydra apps",
        "(`rsac-train`, `rsac-eval`, `rsac-expert`) list every config key with its value and YAML comment;",
        "`rsac-train algo=dqn --help` shows DQN's. Every CLI fails with one line `[rsac_rl] ERROR: ...` and exit",
        "status 2. See also the [config reference](config.md).",
        "",
    ]
    for name in CLIS:
        lines += [f"## `rsac-{name}`", "", "```text", f"$ rsac-{name} --help", cli_help(name), "```", ""]
        for sub in subcommands.get(name, ()):
            title = f"rsac-{name} {sub}"
            lines += [f"### `{title}`", "", "```text", f"$ {title} --help", cli_help(name, sub), "```", ""]
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------------ results
def _ci(m: dict | None, fmt: str = ".3f", pct: bool = False) -> str:
    k = "mean" if m and "mean" in m else "point"
    if not m or m.get(k) is None:
        return "—"
    scale = 100 if pct else 1
    unit = " %" if pct else ""
    point = f"{m[k] * scale:{fmt}}{unit}"
    if m.get("lo") is None or m["lo"] == m["hi"]:
        return point + (f" ({m['stat']}, n = {m['n']})" if m.get("n") and m.get("stat") == "mean" else "")
    return f"{point} [{m['lo'] * scale:{fmt}}, {m['hi'] * scale:{fmt}}]"


def results_page() -> str:
    """The results page: every grid of the latest make paper, from its JSON."""
    paper = ROOT / PAPER_DIR
    report = json.loads((paper / "report.json").read_text())
    lines = [
        "# Results: the latest `make paper`",
        "",
        f"Generated at build time from `{PAPER_DIR}/report.json` (`rsac-report` over the ten grids) and",
        f"`{PAPER_DIR}/before_after_<grid>.json` (`rsac-report before-after`). IQM over seeds with 95 %",
        "stratified-bootstrap confidence intervals (rliable); the mean where fewer than 5 runs count. The whole",
        "command: `make paper` (5 seeds, 230 runs, ~4 h on 2 cores); one grid:",
        "",
        "```bash",
        "OMP_NUM_THREADS=1 .venv/bin/rsac-train -m +experiment=GRID hydra/launcher=joblib hydra.launcher.n_jobs=2 \\",
        "    algo.parallel_update=false hydra.sweep.dir=multirun/paper/GRID reuse_runs=$PWD/multirun/paper",
        ".venv/bin/rsac-report multirun/paper/GRID --out report/GRID",
        "```",
        "",
        "The narrative, the verdicts and the older figures are on the [paper's experiments](paper-experiments.md)",
        "and [claims](../claims.md) pages.",
        "",
    ]
    order = [Path(d).name for d in report["dirs"]]
    for grid in order:
        rows = [r for r in report["rows"] if r["experiment"] == grid]
        aggs = [a for a in report["aggregates"] if a["experiment"] == grid]
        if not rows:
            continue
        lines += [f"## `{grid}`", "", f"`rsac-train -m +experiment={grid}`; its report: `{PAPER_DIR}/{grid}/`.", ""]
        lines += [
            "| field | target | arm | runs | success | collisions | path length | optimality ratio | SPL | paper |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            m = r["metrics"]
            paper_len = (r.get("paper") or {}).get("path_length")
            lines.append(
                f"| {r['section']} | ({r['target'].replace(',', ', ')}) | {r['arm']} | {r['seeds']} | "
                f"{_ci(m.get('success_rate'), '.1f', True)} | {_ci(m.get('collision_rate'), '.1f', True)} | "
                f"{_ci(m.get('path_length'), '.2f')} | {_ci(m.get('optimality_ratio'))} | {_ci(m.get('spl'))} | "
                f"{paper_len if paper_len is not None else '—'} |"
            )
        if aggs and any(a["targets"] > 1 for a in aggs):
            lines += ["", "Over all targets:", "", "| field | arm | runs | success | optimality ratio | SPL |"]
            lines.append("|---|---|---|---|---|---|")
            for a in aggs:
                m = a["metrics"]
                lines.append(
                    f"| {a['section']} | {a['arm']} | {a['runs']} | {_ci(m.get('success_rate'), '.1f', True)} | "
                    f"{_ci(m.get('optimality_ratio'))} | {_ci(m.get('spl'))} |"
                )
        lines += ["", *_before_after(paper / f"before_after_{grid}.json", grid), ""]
    return "\n".join(lines)


def _before_after(path: Path, grid: str) -> list[str]:
    """The before / after RL table of one grid (``rsac-report before-after``'s JSON), or nothing."""
    if not path.is_file():
        return []
    data = json.loads(path.read_text())
    out = [
        f"Before / after RL: `rsac-report before-after multirun/paper/{grid} ARGS` with make paper's"
        f" arguments (`python -m rsac_rl.experiments table-args {grid}`), from `{path.relative_to(ROOT)}`:",
        "",
        "| arm | target | ratio pre-trained | ratio after RL | RL's change | success after RL | collisions after RL |",
        "|---|---|---|---|---|---|---|",
    ]
    for arm, k in data["kinds"].items():
        out.append(
            f"| {arm} | {k.get('target', '')} | {_ci(k.get('pretrained_ratio'))} | {_ci(k.get('after_rl_ratio'))} | "
            f"{_ci(k.get('rl_change'), '+.3f')} | {_ci(k.get('after_rl_success_rate'), '.1f', True)} | "
            f"{_ci(k.get('after_rl_collision_rate'), '.1f', True)} |"
        )
    return out


# ------------------------------------------------------------------------------------------------ API
#: the subpackages with an API page (``reference/api/<name>.md``), and what each holds
API = {
    "envs": "the batched TorchRL environment, its pure step, layouts, generators, geometry, gymnasium envs",
    "fields": "real fields: the field model, GeoJSON / YAML readers, validation, generators",
    "planning": "the exact planners (visibility graph, polygons) and the experts",
    "models": "residual-like MLP, dueling head, actor / critic builders, the policy builder",
    "algorithms": "the Algorithm interface, SAC (continuous + discrete), DQN / D3QN, updater, pre-training",
    "data": "replay buffers, mixed online + expert batches, expert datasets",
    "training": "the Trainer, its state, checkpoints, logging, reuse of runs and pre-trainings",
    "evaluation": "one rollout loop, metrics, evaluate -> eval.json, checkpoint loading, the path figures",
    "safety": "the safety shield and stuck-robot recovery",
    "deploy": "export to ONNX / torch.export and the numpy + onnxruntime runtime",
    "analysis": "run loading, statistics, grouping, tables, figures, the report, trajectories, before / after RL "
    "tables, grid times",
    "cli": "the console scripts' mains",
}
TOP_MODULES = ("configs", "config_checks", "compose", "experiments", "paper", "progress", "threads", "torchrl_compat")


def api_page(package: str) -> str:
    """``::: rsac_rl.<package>.<module>`` for every module of a subpackage (mkdocstrings renders them)."""
    pkg = ROOT / "rsac_rl" / package
    mods = sorted(p.stem for p in pkg.glob("*.py") if p.stem != "__init__")
    lines = [f"# `rsac_rl.{package}`", "", f"{API[package].capitalize()}. Generated from the docstrings.", ""]
    lines += [f"::: rsac_rl.{package}", "    options:", "      members: false", ""]
    for mod in mods:
        lines += [f"## `rsac_rl.{package}.{mod}`", "", f"::: rsac_rl.{package}.{mod}", "    options:"]
        lines += ["      show_root_heading: false", "      heading_level: 3", ""]
    return "\n".join(lines)


def api_top_page() -> str:
    """The package's top-level modules."""
    lines = ["# `rsac_rl`", "", "The package and its top-level modules. Generated from the docstrings.", ""]
    lines += ["::: rsac_rl", "    options:", "      members: false", ""]
    for mod in TOP_MODULES:
        lines += [f"## `rsac_rl.{mod}`", "", f"::: rsac_rl.{mod}", "    options:"]
        lines += ["      show_root_heading: false", "      heading_level: 3", ""]
    return "\n".join(lines)


def changelog_page() -> str:
    """``CHANGELOG.md``, as it is."""
    return (ROOT / "CHANGELOG.md").read_text()


def results_files_page() -> str:
    """``benchmarks/results/INDEX.md`` as ``benchmarks/results_index.py`` writes it (entries as code, not links)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import results_index

    text = results_index.index_text().replace("# benchmarks/results: index", "# Results index", 1)
    return re.sub(r"\[(`[^`]+`)\]\([^)]+\)", r"\1", text)


#: files of the repository the site shows (site path -> repository path)
ASSETS = {"assets/paper_static_paths.png": f"{PAPER_DIR}/paper_static/paths.png"}

PAGES = {
    "changelog.md": changelog_page,
    "results/files.md": results_files_page,
    "reference/config.md": config_reference,
    "reference/cli.md": cli_reference,
    "results/paper-tables.md": results_page,
    "reference/api/index.md": api_top_page,
    **{f"reference/api/{name}.md": (lambda name=name: api_page(name)) for name in API},
}

if __name__ == "__main__":  # python docs/hooks/gen_pages.py reference/config.md: print one page
    sys.stdout.write(PAGES[sys.argv[1]]() + "\n")
