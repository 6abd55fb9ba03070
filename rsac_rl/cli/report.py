"""``rsac-report DIR [DIR ...] [--out OUT]``: the paper-style report (:func:`rsac_rl.analysis.report.build_report`)
of run dirs and multirun sweeps; and the two tables ``make paper`` writes beside it, as subcommands:

- ``rsac-report before-after SWEEP [SWEEP ...] [--group arm] [--reference ARM] [--row KEY] [--expert-json FILE]
  [--markdown FILE]``: the before / after RL table of a grid (:mod:`rsac_rl.analysis.before_after`), JSON on
  stdout (``report/before_after_<grid>.json``);
- ``rsac-report grid-times [SWEEP ...]``: how long each grid took (:mod:`rsac_rl.analysis.grid_times`), JSON on
  stdout (``report/grid_times.json``).

A first argument that names a subcommand selects it (a run dir of that name: ``./before-after``). The arguments
and the dirs' presence are checked before the analysis stack (torch, matplotlib, rliable) loads; an error is one
line ``[rsac_rl] ERROR: rsac-report[ SUBCOMMAND]: ...``, exit status 2.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from rsac_rl.cli.errors import OneLineParser, error_line

__all__ = ["SUBCOMMANDS", "main"]

#: What ``rsac-report SUBCOMMAND --help`` explains: each subcommand and what it writes.
_SUBCOMMAND_HELP = {
    "before-after": "the before / after RL table of a grid (make paper's report/before_after_<grid>.{json,md})",
    "grid-times": "how long each grid took (make paper's report/grid_times.json)",
}


def _parser() -> argparse.ArgumentParser:
    ap = OneLineParser(
        prog="rsac-report",
        description="Tables (like the paper's Tables 3-7) and figures (paths, performance profiles, reward and "
        "TD-error curves, raw and per step of the n-step return) from rsac-train run dirs and multirun sweeps; "
        "runs are grouped by their experiment/arm tags. 95 % CIs are rliable's stratified bootstrap of the mean "
        "(the IQM from 5 runs on).",
        epilog="subcommands (each with its own --help): "
        + "; ".join(f"rsac-report {name}: {what}" for name, what in _SUBCOMMAND_HELP.items())
        + ". A run dir named like a subcommand: ./NAME.",
    )
    ap.add_argument("dirs", nargs="+", help="run dirs or multirun sweep dirs (searched for eval.json)")
    ap.add_argument("--out", default=None, help="output dir for report.md and the PNGs (default: the first DIR)")
    ap.add_argument("--resamples", type=int, default=2000, help="rliable bootstrap resamples (default 2000)")
    ap.add_argument("--seed", type=int, default=0, help="numpy seed of rliable's bootstrap (default 0)")
    ap.add_argument("--smooth", type=int, default=1, help="moving-average window of the curves (default 1: raw)")
    ap.add_argument(
        "--ignore",
        action="append",
        default=[],
        metavar="KEY",
        help="config key (or prefix) that does not separate runs without experiment/arm tags (repeatable)",
    )
    ap.add_argument(
        "--one-report",
        action="store_true",
        help="runs of several experiments in one set of tables (default: one report per experiment in OUT/<name>/ "
        "and OUT/report.md holding them all)",
    )
    ap.add_argument("-v", "--verbose", action="store_true", help="log progress")
    return ap


def _check_dirs(dirs: Sequence[str]) -> None:
    """What build_report would reject first, found before the analysis stack loads: a dir that does not exist
    or holds no ``eval.json`` at all. Raises ``FileNotFoundError`` (build_report checks the rest)."""
    for d in dirs:
        if not Path(d).is_dir():
            raise FileNotFoundError(f"{d}: no such directory")
        if next(Path(d).rglob("eval.json"), None) is None:
            raise FileNotFoundError(f"{d}: no runs found (no eval.json at or below it)")


def _before_after_parser() -> argparse.ArgumentParser:
    ap = OneLineParser(
        prog="rsac-report before-after",
        description="The before / after RL table of one grid as JSON on stdout: per expert kind (or per arm tag), "
        "the expert's optimality ratio at the grid's target and, over seeds, the ratio, success, SPL and "
        "collisions of the policy after pre-training (eval_pretrained.json) and after RL (eval.json), RL's change "
        "(paired by seed), each with rliable's stratified-bootstrap 95 % CI (IQM from 5 runs on, else the mean).",
    )
    ap.add_argument(
        "sweep", type=Path, nargs="+", metavar="SWEEP", help="sweep directories (their runs one level below are pooled)"
    )
    ap.add_argument(
        "--expert-json",
        type=Path,
        default=None,
        metavar="FILE",
        help="a benchmarks/expert_quality.py result holding each kind's ratio (default: evaluate each expert, one "
        "deterministic episode per kind)",
    )
    ap.add_argument("--group", choices=("expert", "arm"), default="expert", help="one row per expert kind or arm")
    ap.add_argument(
        "--reference",
        default=None,
        metavar="ARM",
        help="with --group arm: the arm the others are compared to, paired by seed (the same seed gives the same "
        "demonstrations)",
    )
    ap.add_argument(
        "--row",
        default=None,
        metavar="KEY",
        help="the eval.json row (target key) to tabulate; default: the first (e.g. random for random "
        "start/target pairs: no expert ratio)",
    )
    ap.add_argument("--markdown", type=Path, default=None, metavar="FILE", help="also write the table as markdown here")
    return ap


def _before_after(argv: Sequence[str]) -> int:
    """``rsac-report before-after``: the table's JSON on stdout (and ``--markdown``'s file)."""
    args = _before_after_parser().parse_args(argv)
    for d in args.sweep:
        if not d.is_dir():
            raise FileNotFoundError(f"{d}: no such directory")
    from rsac_rl.analysis.before_after import before_after, markdown

    table = before_after(args.sweep, args.group, args.reference, args.row, args.expert_json)
    sys.stdout.write(json.dumps(table, indent=1) + "\n")
    if args.markdown is not None:
        args.markdown.write_text(markdown(table, args.reference))
    return 0


def _grid_times_parser() -> argparse.ArgumentParser:
    ap = OneLineParser(
        prog="rsac-report grid-times",
        description="How long each grid took, as JSON on stdout: per sweep dir its runs (finished, finished in an "
        "earlier invocation, copied from an earlier grid, started from another run's pre-training), the wall time "
        "from the first run's start (its .hydra/overrides.yaml) to the last run's end (its eval.json) in minutes, "
        "and the sum and median of the runs' own train_wall_s. A dir without runs gets a note.",
    )
    ap.add_argument(
        "sweep", type=Path, nargs="*", metavar="SWEEP", help="sweep directories (default: every dir in multirun/paper)"
    )
    return ap


def _grid_times(argv: Sequence[str]) -> int:
    """``rsac-report grid-times``: the JSON on stdout."""
    from rsac_rl.analysis.grid_times import grids_times, paper_sweeps

    args = _grid_times_parser().parse_args(argv)
    sys.stdout.write(json.dumps(grids_times(args.sweep or paper_sweeps()), indent=1) + "\n")
    return 0


#: ``rsac-report NAME ...``: the subcommands, by name.
SUBCOMMANDS: dict[str, Callable[[Sequence[str]], int]] = {"before-after": _before_after, "grid-times": _grid_times}


def _subcommand(name: str, argv: Sequence[str]) -> int:
    """Run subcommand ``name``; a missing input or a table that cannot be made is one error line, exit 2."""
    try:
        return SUBCOMMANDS[name](argv)
    except (FileNotFoundError, ValueError) as e:
        sys.stderr.write(error_line(f"rsac-report {name}: {e}"))
        return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``rsac-report``: writes the report, prints the path of ``report.md``; returns the exit
    status (2: no runs). A first argument naming one of :data:`SUBCOMMANDS` runs that instead."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in SUBCOMMANDS:
        return _subcommand(argv[0], argv[1:])
    args = _parser().parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(message)s")
    try:
        _check_dirs(args.dirs)
        from rsac_rl.analysis.report import build_report

        report = build_report(
            args.dirs, args.out, args.resamples, args.seed, args.smooth, args.ignore, by_experiment=not args.one_report
        )
    except FileNotFoundError as e:
        sys.stderr.write(error_line(f"rsac-report: {e}"))
        return 2
    print(report)  # noqa: T201 - the CLI's output
    return 0


if __name__ == "__main__":
    sys.exit(main())
