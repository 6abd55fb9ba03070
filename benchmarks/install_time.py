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
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def fresh_install(commit: str) -> float:
    """Seconds of ``make install`` in a new clone at ``commit`` with cold caches (it must succeed)."""
    scratch = Path(tempfile.mkdtemp(prefix="rsac_install_"))
    try:
        repo = scratch / "repo"
        subprocess.run(["git", "clone", "-q", str(ROOT), str(repo)], check=True)
        subprocess.run(["git", "-C", str(repo), "checkout", "-q", commit], check=True)
        env = {**os.environ, "PIP_NO_CACHE_DIR": "1", "UV_CACHE_DIR": str(scratch / "uv-cache")}
        env.pop("VIRTUAL_ENV", None)
        t0 = time.perf_counter()
        subprocess.run(["make", "install"], cwd=repo, env=env, check=True, capture_output=True)
        return round(time.perf_counter() - t0, 1)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True)
    ap.add_argument("--head", required=True)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    base = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.base], capture_output=True, text=True)
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", args.head], capture_output=True, text=True)
    times: dict[str, list[float]] = {"base": [], "head": []}
    for r in range(args.rounds):
        order = ("base", "head") if r % 2 == 0 else ("head", "base")
        for which in order:
            times[which].append(fresh_install(getattr(args, which)))
    ratios = [round(h / b, 3) for h, b in zip(times["head"], times["base"], strict=True)]
    out = {
        "benchmark": "install_time",
        "base": base.stdout.strip(),
        "head": head.stdout.strip(),
        "commit": head.stdout.strip(),
        "cores": os.cpu_count(),
        "make_install_s": times,
        "head_over_base": ratios,
        "median_ratio": statistics.median(ratios),
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
