"""``rsac-eval``: console script (see the README)."""

from rsac_rl.evaluation.evaluate import main

__all__ = ["main"]

if __name__ == "__main__":
    main()
