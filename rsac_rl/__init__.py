"""rsac_rl: Residual-like Soft Actor-Critic path planning for agricultural robots (TorchRL + Hydra)."""

__version__ = "0.1.0"
