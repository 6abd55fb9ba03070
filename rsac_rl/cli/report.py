"""``rsac-report``: console script (see the README)."""

from rsac_rl.analysis.report import main

__all__ = ["main"]

if __name__ == "__main__":
    main()
