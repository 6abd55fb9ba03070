"""The run's logger: a TorchRL logger (csv / tensorboard / wandb / mlflow) in ``RUN/logs`` plus an in-memory
copy of every curve (``curves.json``, plots, tests)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from tensordict import TensorDictBase

__all__ = ["RunLogger", "episode_metrics", "shield_metrics"]


class RunLogger:
    """Logs scalars ``{name: value}`` at an env-frame ``step``; ``history[name]`` is ``[(step, value), ...]``.

    Args:
        backend: TorchRL logger name (``csv``, ``tensorboard``, ``wandb``, ``mlflow``); empty: memory only.
        run_dir: the run dir (files go to ``run_dir/logs``).
    """

    def __init__(self, backend: str, run_dir: Path) -> None:
        from torchrl.record.loggers import get_logger

        self.logger = (
            get_logger(backend, logger_name=str(Path(run_dir) / "logs"), experiment_name="train") if backend else None
        )
        self.history: dict[str, list[tuple[int, float]]] = {}

    def log(self, metrics: dict[str, float], step: int) -> None:
        """Record every metric at ``step``."""
        for k, v in metrics.items():
            v = float(v)
            self.history.setdefault(k, []).append((step, v))
            if self.logger is not None:
                self.logger.log_scalar(k, v, step=step)


def episode_metrics(data: TensorDictBase) -> dict[str, float]:
    """Reward, success and collision rates of the episodes that ended in a collector batch ``[N, T]``."""
    done = data["next", "done"].squeeze(-1)
    if not done.any():
        return {}
    nxt = data["next"]
    return {
        "train/episode_reward": float(nxt["episode_reward"].squeeze(-1)[done].mean()),
        "train/success_rate": float(nxt["success"].squeeze(-1)[done].float().mean()),
        "train/collision_rate": float(nxt["collision"].squeeze(-1)[done].float().mean()),
    }


def shield_metrics(state: Any, data: TensorDictBase) -> dict[str, float]:
    """The shield's share of replaced actions in a collector batch ``[N, T]`` and the run's cumulative counts
    (added to ``state``'s, a :class:`~rsac_rl.training.state.TrainState`)."""
    hit, unresolved = data["shield_intervention"], data["shield_unresolved"]
    state.shield_interventions += int(hit.sum())
    state.shield_unresolved += int(unresolved.sum())
    return {
        "train/shield_intervention_rate": float(hit.float().mean()),
        "train/shield_interventions": state.shield_interventions,
        "train/shield_unresolved": state.shield_unresolved,
    }
