"""``rsac-report before-after`` under its earlier name: the before / after RL table of a grid (issue #15), JSON on
stdout; the table is :mod:`rsac_rl.analysis.before_after`, the options are the subcommand's
(``rsac-report before-after --help``). Kept so that the commands of ``benchmarks/results/`` still run::

    python benchmarks/expert_quality_grid.py SWEEP ... [--group arm --reference full] [--markdown FILE]
    # = rsac-report before-after SWEEP ... [--group arm --reference full] [--markdown FILE]
"""

from __future__ import annotations

import sys

from rsac_rl.cli.report import main as report_main


def main() -> None:
    """``rsac-report before-after`` with this script's arguments; exits with its status."""
    sys.exit(report_main(["before-after", *sys.argv[1:]]))


if __name__ == "__main__":
    main()
