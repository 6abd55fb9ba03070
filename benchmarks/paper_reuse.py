"""Which runs of ``make paper`` repeat an earlier grid's config (and are copied by ``reuse_runs`` instead of
trained), and which of the trained ones start from an earlier run's pre-training (``reuse_runs`` too:
:mod:`rsac_rl.training.shared_pretraining`). Composes every job of every grid in the Makefile's order (each
experiment's own sweep axes, 5 seeds), fingerprints it as ``rsac-train`` does
(:func:`rsac_rl.training.reuse.run_fingerprint`, :func:`~rsac_rl.training.shared_pretraining.pretraining_fingerprint`)
and prints one JSON object: per grid its runs, how many are copies and of which grid, how many borrow a
pre-training and how many pre-train. No training.

    python benchmarks/paper_reuse.py
"""

from __future__ import annotations

import itertools
import json
import re
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import DictConfig, OmegaConf

from rsac_rl.configs import conf_dir, register_configs
from rsac_rl.training.reuse import run_fingerprint
from rsac_rl.training.shared_pretraining import pretraining_fingerprint

ROOT = Path(__file__).resolve().parents[1]


def make_paper_grids() -> list[str]:
    """The ``GRIDS`` of the Makefile, in order."""
    text = (ROOT / "Makefile").read_text().replace("\\\n", " ")
    return re.search(r"^GRIDS := (.*)$", text, re.M).group(1).split()  # type: ignore[union-attr]


def grid_jobs(grid: str) -> list[list[str]]:
    """The override lists of a grid's jobs (the cartesian product of its ``hydra.sweeper.params``)."""
    params = OmegaConf.load(conf_dir() / "experiment" / f"{grid}.yaml").hydra.sweeper.params
    parser = OverridesParser.create()
    axes = []
    for key, values in params.items():
        override = parser.parse_overrides([f"{key}={values}"])[0]
        axes.append([f"{key}={v}" for v in override.sweep_string_iterator()])
    return [[f"+experiment={grid}", *combo] for combo in itertools.product(*axes)]


def classify_jobs() -> Iterator[tuple[str, DictConfig, str]]:
    """Every job of every grid in the Makefile's order as ``(grid, cfg, kind)``: ``kind`` is the earlier grid a
    copy repeats, or, for a trained run, ``"pretrains"``, ``"borrows"`` (an earlier run has its pre-training
    config) or ``"no_pretraining"``."""
    register_configs()
    seen: dict[str, str] = {}  # config hash -> the grid that ran it first
    pretrained: set[str] = set()  # pre-training config hashes of the runs trained so far
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        for grid in make_paper_grids():
            for overrides in grid_jobs(grid):
                cfg = compose("config", overrides=overrides)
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
    jobs: dict[str, list[str]] = {}
    for grid, _, kind in classify_jobs():
        jobs.setdefault(grid, []).append(kind)
    for grid, kinds in jobs.items():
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
