"""``rsac-report grid-times`` under its earlier name: how long each grid took, JSON on stdout; the figures are
:mod:`rsac_rl.analysis.grid_times`. Kept so that the commands of ``benchmarks/results/`` (and ``make bench``)
still run::

    python benchmarks/grid_times.py [SWEEP_DIR ...]   # = rsac-report grid-times [SWEEP_DIR ...]
                                                      # (default: every multirun/paper/* of make paper)
"""

from __future__ import annotations

import sys

from rsac_rl.cli.report import main as report_main


def main() -> None:
    """``rsac-report grid-times`` with this script's arguments; exits with its status."""
    sys.exit(report_main(["grid-times", *sys.argv[1:]]))


if __name__ == "__main__":
    main()
