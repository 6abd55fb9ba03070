"""What ``eval.json`` records about the evaluated env: the ``eval.env`` overrides, and for random fields the
seed ranges trained on and evaluated on and their overlap (None = a held-out evaluation)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from omegaconf import DictConfig

from rsac_rl.configs import eval_env_config, to_plain

__all__ = ["eval_env_record", "layout_seed_overlap"]


def layout_seed_overlap(train_env: Mapping[str, Any], eval_env: Mapping[str, Any]) -> tuple[int, int] | None:
    """The ``[low, high)`` range of field seeds both envs draw from when both use ``layout=random``, else None.

    A held-out evaluation (``+experiment=generalist_layouts``) must give None: no evaluated field was trained on.
    """
    if train_env.get("layout") != "random" or eval_env.get("layout") != "random":
        return None
    (a, b), (c, d) = (tuple(int(v) for v in e.get("layout_seeds", (0, 10_000))) for e in (train_env, eval_env))
    lo, hi = max(a, c), min(b, d)
    return (lo, hi) if lo < hi else None


def eval_env_record(cfg: DictConfig, train_env: Mapping[str, Any] | None) -> dict[str, Any]:
    """What ``eval.json`` says about the evaluated env: the ``eval.env`` overrides and, when the policy's
    training env is known (``train_env``: ``cfg.env`` in ``rsac-train``, the checkpoint's in ``rsac-eval``, None
    for the expert) and either side uses random fields, the fields trained on and evaluated on and the
    overlap of their seed ranges (None for a held-out evaluation)."""
    rec: dict[str, Any] = {"eval_env": to_plain(cfg.eval.get("env")) or {}}
    if train_env is None:
        return rec
    ev, tr = eval_env_config(cfg), train_env

    def fields(e: Mapping[str, Any]) -> Any:
        return to_plain(e.get("layout_seeds", [0, 10_000])) if e.get("layout") == "random" else e.get("layout")

    if tr.get("layout") == "random" or ev.get("layout") == "random":
        overlap = layout_seed_overlap(tr, ev)
        rec["layouts"] = {"train": fields(tr), "eval": fields(ev), "overlap": list(overlap) if overlap else None}
    return rec
