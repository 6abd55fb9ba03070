"""Which runs of ``make paper`` repeat an earlier grid's config (and are copied by ``reuse_runs`` instead of
trained). Composes every job of every grid in the Makefile's order (each experiment's own sweep axes, 5 seeds),
fingerprints it as ``rsac-train`` does (:func:`rsac_rl.training.reuse.run_fingerprint`) and prints one JSON
object: per grid its runs, how many are copies and of which grid. No training.

    python benchmarks/paper_reuse.py
"""

from __future__ import annotations

import itertools
import json
import re
from collections import Counter
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from rsac_rl.configs import conf_dir, register_configs
from rsac_rl.training.reuse import run_fingerprint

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


def main() -> None:
    register_configs()
    seen: dict[str, str] = {}  # config hash -> the grid that ran it first
    out: dict = {"benchmark": "paper_reuse", "grids": {}}
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        for grid in make_paper_grids():
            sources: Counter = Counter()
            jobs = grid_jobs(grid)
            for overrides in jobs:
                key = run_fingerprint(compose("config", overrides=overrides))["config"]
                if key in seen:
                    sources[seen[key]] += 1
                else:
                    seen[key] = grid
            out["grids"][grid] = {"runs": len(jobs), "copies": sum(sources.values()), "copied_from": dict(sources)}
    grids = out["grids"].values()
    out["runs"] = sum(g["runs"] for g in grids)
    out["copies"] = sum(g["copies"] for g in grids)
    out["trained"] = out["runs"] - out["copies"]
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
