"""``rsac-train``: console script (see the README)."""

from rsac_rl.training.trainer import main

__all__ = ["main"]

if __name__ == "__main__":
    main()
