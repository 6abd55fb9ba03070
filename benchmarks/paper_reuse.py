"""Which runs of ``make paper`` repeat an earlier grid's config (and are copied by ``reuse_runs`` instead of
trained), and which of the trained ones start from an earlier run's pre-training (``reuse_runs`` too:
:mod:`rsac_rl.training.shared_pretraining`). Composes every job of every grid in ``make paper``'s order (the
experiment registry's :data:`rsac_rl.experiments.PAPER_GRIDS`; each experiment's own sweep axes, 5 seeds),
fingerprints it as ``rsac-train`` does (:func:`rsac_rl.training.reuse.run_fingerprint`,
:func:`~rsac_rl.training.shared_pretraining.pretraining_fingerprint`) and prints one JSON object: per grid its
runs, how many are copies and of which grid, how many borrow a pre-training and how many pre-train. No training.

    python benchmarks/paper_reuse.py
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Iterator

from omegaconf import DictConfig

from rsac_rl.compose import composer
from rsac_rl.experiments import PAPER_GRIDS, jobs
from rsac_rl.training.reuse import run_fingerprint
from rsac_rl.training.shared_pretraining import pretraining_fingerprint


def classify_jobs() -> Iterator[tuple[str, DictConfig, str]]:
    """Every job of every grid in ``make paper``'s order as ``(grid, cfg, kind)``: ``kind`` is the earlier grid a
    copy repeats, or, for a trained run, ``"pretrains"``, ``"borrows"`` (an earlier run has its pre-training
    config) or ``"no_pretraining"``."""
    seen: dict[str, str] = {}  # config hash -> the grid that ran it first
    pretrained: set[str] = set()  # pre-training config hashes of the runs trained so far
    with composer() as compose:
        for grid in PAPER_GRIDS:
            for overrides in jobs(grid):
                cfg = compose(overrides)
                key = run_fingerprint(cfg)["config"]
                if key in seen:
                    yield grid, cfg, seen[key]
                    continue
                seen[key] = grid
                if not (cfg.algo.expert_pretrain and cfg.algo.pretrain_steps > 0):
                    yield grid, cfg, "no_pretraining"
                    continue
                pre = pretraining_fingerprint(cfg)["config"]
                yield grid, cfg, "borrows" if pre in pretrained else "pretrains"
                pretrained.add(pre)


PHASES = ("pretrains", "borrows", "no_pretraining")


def main() -> None:
    out: dict = {"benchmark": "paper_reuse", "grids": {}}
    by_grid: dict[str, list[str]] = {}
    for grid, _, kind in classify_jobs():
        by_grid.setdefault(grid, []).append(kind)
    for grid, kinds in by_grid.items():
        sources = Counter(k for k in kinds if k not in PHASES)
        phases = Counter(k for k in kinds if k in PHASES)
        out["grids"][grid] = {"runs": len(kinds), "copies": sum(sources.values()), "copied_from": dict(sources),
                              **phases}  # fmt: skip
    grids = out["grids"].values()
    out["runs"] = sum(g["runs"] for g in grids)
    out["copies"] = sum(g["copies"] for g in grids)
    out["trained"] = out["runs"] - out["copies"]
    for phase in PHASES:
        out[phase] = sum(g.get(phase, 0) for g in grids)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
