"""``make install`` from a fresh clone at two commits, alternated, with cold caches: prints ONE JSON object.

The install's share of ``make test`` moves with the machine's hour by a factor of two (47-124 s with the same
pip install), so two ways of installing are compared side by side: each round clones ``--base`` and ``--head``
into empty scratch dirs and runs ``make install`` in each (no pip or uv cache: ``PIP_NO_CACHE_DIR=1``, a new
empty ``UV_CACHE_DIR``), alternating which goes first. Reports every wall time and the head / base ratio of each
round.

    python benchmarks/install_time.py --base REV --head REV [--rounds 2]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from make_test_time import ROOT, cold_env, fresh_clone  # noqa: E402


def fresh_install(commit: str) -> float:
    """Seconds of ``make install`` in a new clone at ``commit`` with cold caches (it must succeed)."""
    scratch, repo = fresh_clone(commit, "rsac_install_")
    try:
        t0 = time.perf_counter()
        subprocess.run(["make", "install"], cwd=repo, env=cold_env(scratch), check=True, capture_output=True)
        return round(time.perf_counter() - t0, 1)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def short(rev: str) -> str:
    """``rev``'s short commit hash."""
    out = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", rev], capture_output=True, text=True)
    return out.stdout.strip()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True)
    ap.add_argument("--head", required=True)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    times: dict[str, list[float]] = {"base": [], "head": []}
    for r in range(args.rounds):
        order = ("base", "head") if r % 2 == 0 else ("head", "base")
        for which in order:
            times[which].append(fresh_install(getattr(args, which)))
    ratios = [round(h / b, 3) for h, b in zip(times["head"], times["base"], strict=True)]
    out = {
        "benchmark": "install_time",
        "base": short(args.base),
        "head": short(args.head),
        "commit": short(args.head),
        "cores": os.cpu_count(),
        "make_install_s": times,
        "head_over_base": ratios,
        "median_ratio": statistics.median(ratios),
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
