"""The experiment registry: every experiment of ``conf/experiment/``, what it is, whether ``make paper`` runs it
and how its before / after RL table is made. The Makefile, the report and the tests read it from here.

What stays in the YAML: an experiment's config and its sweep axes (``hydra.sweeper.params``: Hydra reads them
there, and :func:`sweep_axes` / :func:`jobs` read them back); what lives here: its title, ``make paper``'s run
order (:data:`PAPER_GRIDS`: a repeated config is copied from the earliest grid that ran it, so the order
decides which runs are copies) and the options of ``rsac-report before-after`` for its table.

The command line (what the Makefile calls; no torch import, ~0.3 s)::

    python -m rsac_rl.experiments grids            # make paper's grids, in run order
    python -m rsac_rl.experiments grids --tables   # those with a before / after RL table
    python -m rsac_rl.experiments table-args nstep # --group arm --reference n_step=5
    python -m rsac_rl.experiments list             # every experiment: name, paper grid or not, title
    python -m rsac_rl.experiments jobs nstep       # one line of overrides per job of the grid's sweep
"""

from __future__ import annotations

import argparse
import itertools
import sys
from collections.abc import Sequence
from dataclasses import dataclass

from omegaconf import OmegaConf

from rsac_rl.configs import conf_dir

__all__ = [
    "EXPERIMENTS",
    "EXPERT_JSON",
    "PAPER_GRIDS",
    "Experiment",
    "get",
    "jobs",
    "main",
    "sweep_axes",
    "table_grids",
    "titles",
]

#: The expert-quality benchmark result whose ratios the expert-quality tables print (instead of evaluating
#: each expert again): ``benchmarks/expert_quality.py``'s current file.
EXPERT_JSON = "benchmarks/results/expert_quality_kinds_32ef32a.json"


@dataclass(frozen=True)
class Experiment:
    """One ``conf/experiment/<name>.yaml``.

    Attributes:
        name: the file's stem, ``+experiment=<name>``, and the ``experiment`` tag its runs carry.
        title: what it is (the combined report's index and section headings).
        table: ``make paper`` writes its before / after RL table (``report/before_after_<name>.{json,md}``).
        group: ``--group`` of that table (``"arm"``: one row per arm tag; None: per expert kind).
        reference: ``--reference``: the arm the others are compared with, paired by seed.
        row: ``--row``: the eval.json row to tabulate (None: the first).
        expert_json: ``--expert-json``: read the experts' ratios from this file.
    """

    name: str
    title: str
    table: bool = False
    group: str | None = None
    reference: str | None = None
    row: str | None = None
    expert_json: str | None = None

    @property
    def paper(self) -> bool:
        """Whether ``make paper`` runs it."""
        return self.name in PAPER_GRIDS

    def table_args(self) -> list[str]:
        """The options of ``rsac-report before-after`` for its table (``[]`` without one)."""
        if not self.table:
            return []
        out: list[str] = []
        for flag, value in (("--group", self.group), ("--reference", self.reference), ("--row", self.row)):
            if value is not None:
                out += [flag, value]
        return out + (["--expert-json", self.expert_json] if self.expert_json else [])


_ARM_TABLE = {"table": True, "group": "arm", "reference": "full"}

#: Every experiment, in the order a combined report shows them (the paper's tables first).
EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment("paper_static", "R-SAC on the 7 targets, static obstacles (the paper's Table 3, Figs. 7-8)"),
    Experiment("compare", "DQN, D3QN and R-SAC at (500, 500) (Tables 4 and 6, Figs. 9 and 12)"),
    Experiment("paper_dynamic", "R-SAC on the 7 targets, moving obstacles (Table 5, Figs. 10-11)"),
    Experiment(
        "nstep", "Multi-step comparison, n = 1, 5, 10 (Figs. 13-14)", table=True, group="arm", reference="n_step=5"
    ),
    Experiment("ablation", "Ablation (Table 7, Figs. 15-16)", **_ARM_TABLE),
    Experiment(
        "expert_quality",
        "Expert quality: R-SAC pre-trained on each expert (issue #15)",
        table=True,
        expert_json=EXPERT_JSON,
    ),
    Experiment(
        "mechanisms_headings", "Ablation with the 8-heading expert (issue #15)", **_ARM_TABLE, expert_json=EXPERT_JSON
    ),
    Experiment("ablation_dynamic", "Ablation among moving obstacles (issue #15)", **_ARM_TABLE),
    Experiment("ablation_no_expert", "Ablation without expert experience, 40k RL frames (issue #15)", **_ARM_TABLE),
    Experiment("ablation_generalist", "Ablation for random start/target pairs (issue #15)", **_ARM_TABLE, row="random"),
    Experiment("generalist", "One policy for every start and target (beyond the paper)"),
    Experiment("generalist_layouts", "One policy for unseen fields (beyond the paper)"),
    Experiment("generalist_fields", "One policy for unseen real fields (beyond the paper, issue #27)"),
    Experiment("unicycle", "R-SAC for a differential-drive robot on the 7 targets (issue #29)"),
    Experiment("ackermann", "R-SAC for a car-like robot on the 7 targets (issue #29)"),
    Experiment("robust", "Policies for the robustness table, with and without domain randomisation (issue #29)"),
)

#: ``make paper``'s grids in the order it runs them (Tables 3-7, then issue 15's), 230 runs at 5 seeds.
PAPER_GRIDS: tuple[str, ...] = (
    "paper_static",
    "paper_dynamic",
    "compare",
    "nstep",
    "ablation",
    "expert_quality",
    "mechanisms_headings",
    "ablation_dynamic",
    "ablation_no_expert",
    "ablation_generalist",
)

_BY_NAME = {e.name: e for e in EXPERIMENTS}


def get(name: str) -> Experiment:
    """The registered experiment ``name``.

    Raises:
        KeyError: no such experiment (the message lists the registered ones).
    """
    try:
        return _BY_NAME[name]
    except KeyError:
        raise KeyError(f"no experiment {name!r} in rsac_rl.experiments (one of: {', '.join(_BY_NAME)})") from None


def titles() -> dict[str, str]:
    """``name -> title`` of every experiment, in the report's order."""
    return {e.name: e.title for e in EXPERIMENTS}


def table_grids() -> list[str]:
    """The paper grids with a before / after RL table, in run order."""
    return [g for g in PAPER_GRIDS if get(g).table]


def sweep_axes(name: str) -> dict[str, str]:
    """The experiment's own sweep axes (``hydra.sweeper.params`` of its YAML, as written: ``{"seed":
    "0,1,2,3,4", ...}``); ``{}`` for an experiment that is one run."""
    cfg = OmegaConf.load(conf_dir() / "experiment" / f"{name}.yaml")
    params = OmegaConf.select(cfg, "hydra.sweeper.params")
    return {} if params is None else {str(k): str(v) for k, v in params.items()}


def jobs(name: str) -> list[list[str]]:
    """The override lists of the experiment's jobs: ``+experiment=<name>`` and one value of each sweep axis
    (their cartesian product, in Hydra's order; one job without axes)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    parser = OverridesParser.create()
    axes = []
    for key, values in sweep_axes(name).items():
        override = parser.parse_overrides([f"{key}={values}"])[0]
        axes.append([f"{key}={v}" for v in override.sweep_string_iterator()])
    return [[f"+experiment={name}", *combo] for combo in itertools.product(*axes)]


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m rsac_rl.experiments``: see the module docstring."""
    parser = argparse.ArgumentParser(prog="python -m rsac_rl.experiments", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    grids = sub.add_parser("grids", help="make paper's grids, space-separated, in run order")
    grids.add_argument("--tables", action="store_true", help="only those with a before / after RL table")
    sub.add_parser("table-args", help="rsac-report before-after's options for a grid's table").add_argument("name")
    sub.add_parser("list", help="every experiment: name, paper grid or not, title")
    sub.add_parser("jobs", help="one line of overrides per job of an experiment's sweep").add_argument("name")
    args = parser.parse_args(argv)
    if args.command == "grids":
        lines = [" ".join(table_grids() if args.tables else PAPER_GRIDS)]
    elif args.command == "list":
        lines = [f"{e.name:<22}{'paper' if e.paper else '-':<7}{e.title}" for e in EXPERIMENTS]
    else:
        try:
            exp = get(args.name)
        except KeyError as e:
            parser.error(str(e.args[0]))
        lines = [" ".join(exp.table_args())] if args.command == "table-args" else [" ".join(j) for j in jobs(exp.name)]
    sys.stdout.write("".join(line + "\n" for line in lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
