"""Field environment, layouts and geometry."""

from rsac_rl.envs.field_env import FieldEnv
from rsac_rl.envs.generators import GENERATORS
from rsac_rl.envs.layouts import (
    Layout,
    RandomLayoutSpec,
    layout_from_yaml,
    load_layout,
    paper_layout,
    random_layout,
)
from rsac_rl.envs.reward import RewardConfig

__all__ = [
    "GENERATORS",
    "FieldEnv",
    "Layout",
    "RandomLayoutSpec",
    "RewardConfig",
    "layout_from_yaml",
    "load_layout",
    "paper_layout",
    "random_layout",
]
