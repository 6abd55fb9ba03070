"""``rsac-report DIR [DIR ...] [--out OUT]``: the paper-style report (:func:`rsac_rl.analysis.report.build_report`)
of run dirs and multirun sweeps.

The arguments and the dirs' presence are checked before the analysis stack (torch, matplotlib, rliable) loads;
an error is one line ``[rsac_rl] ERROR: rsac-report: ...``, exit status 2.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path

from rsac_rl.cli.errors import OneLineParser, error_line

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    ap = OneLineParser(
        prog="rsac-report",
        description="Tables (like the paper's Tables 3-7) and figures (paths, performance profiles, reward and "
        "TD-error curves, raw and per step of the n-step return) from rsac-train run dirs and multirun sweeps; "
        "runs are grouped by their experiment/arm tags. 95 % CIs are rliable's stratified bootstrap of the mean "
        "(the IQM from 5 runs on).",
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


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``rsac-report``: writes the report, prints the path of ``report.md``; returns the exit
    status (2: no runs)."""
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
