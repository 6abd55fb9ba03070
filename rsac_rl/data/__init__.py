"""Data: replay buffer construction (and expert demonstration datasets)."""

from rsac_rl.data.replay import anneal_beta, make_replay_buffer

__all__ = ["anneal_beta", "make_replay_buffer"]
