"""The one error style of every console script: ``[rsac_rl] ERROR: <what is wrong>`` as one line on stderr,
exit status 2. Imports nothing heavy, so a script reports a bad argument before torch loads.
"""

from __future__ import annotations

import argparse
import sys
from typing import NoReturn

__all__ = ["PREFIX", "OneLineParser", "error_line", "usage_error"]

#: What every error line of a console script starts with.
PREFIX = "[rsac_rl] ERROR: "


def error_line(message: str) -> str:
    """``message`` as the one line a console script writes to stderr (whitespace runs joined)."""
    return PREFIX + " ".join(str(message).split()) + "\n"


def usage_error(message: str) -> NoReturn:
    """Write ``message`` as one error line to stderr and exit with status 2."""
    sys.stderr.write(error_line(message))
    sys.stderr.flush()
    sys.exit(2)


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line in the project's style (argparse writes the usage
    and ``prog: error: ...`` on two), pointing at ``--help``; still exit status 2."""

    def error(self, message: str) -> NoReturn:
        """Report a bad command line (argparse's hook) as one line, exit 2."""
        usage_error(f"{self.prog}: {message} (see {self.prog} --help)")
