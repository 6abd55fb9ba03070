"""``rsac-plan``: console script (see the README)."""

from rsac_rl.planning.cli import main

__all__ = ["main"]

if __name__ == "__main__":
    main()
