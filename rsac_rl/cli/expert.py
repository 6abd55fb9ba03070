"""``rsac-expert``: console script (see the README)."""

from rsac_rl.data.expert_dataset import main

__all__ = ["main"]

if __name__ == "__main__":
    main()
