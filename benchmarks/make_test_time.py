"""``make test`` from a fresh clone, install included, as CI runs it: prints ONE JSON object.

Clones this checkout at ``--commit`` (default HEAD) into an empty scratch dir and runs ``CI=true bash .ci/run``
there with a cold inductor cache (``TORCHINDUCTOR_CACHE_DIR`` a new empty dir: a fresh machine compiles
everything again) and no pip or uv cache (``PIP_NO_CACHE_DIR=1``, a new empty ``UV_CACHE_DIR``). Reports the
wall time of the whole command, the install's share (until pytest starts), pytest's own time, the test counts
and the slowest tests (pytest's ``--durations`` lines, which ``.ci/run`` asks for; a commit whose ``.ci/run``
does not gets them added).
``--parse LOG`` reads such a run's log instead (the command's ``time`` output must be in it).

    python benchmarks/make_test_time.py [--commit REV] [--keep] [--parse LOG --wall-s S]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def parse_log(text: str) -> dict:
    """Counts, pytest's seconds and the ``--durations`` rows of a ``make test`` log."""
    summary = re.findall(r"^=*\s*((?:\d+ \w+,? ?)+.*?) in ([\d.]+)s", text, re.M)
    words = (
        re.findall(r"(\d+) (passed|failed|skipped|errors?|deselected|xfailed|xpassed)", summary[-1][0])
        if summary
        else []
    )
    counts = {k: int(v) for v, k in words}
    slowest = [
        {"seconds": float(s), "phase": phase, "test": test}
        for s, phase, test in re.findall(r"^([\d.]+)s (call|setup|teardown)\s+(\S+)", text, re.M)
    ]
    return {"pytest_s": float(summary[-1][1]) if summary else None, "counts": counts, "slowest": slowest}


def fresh_clone(commit: str, prefix: str) -> tuple[Path, Path]:
    """A new scratch dir and this checkout cloned into it at ``commit``: ``(scratch, repo)``."""
    scratch = Path(tempfile.mkdtemp(prefix=prefix))
    repo = scratch / "repo"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(repo)], check=True)
    subprocess.run(["git", "-C", str(repo), "checkout", "-q", commit], check=True)
    return scratch, repo


def cold_env(scratch: Path) -> dict[str, str]:
    """This process's environment with no pip or uv cache (``make install``'s uv, ``.ci/uv_install.py``: a new
    empty ``UV_CACHE_DIR`` under ``scratch``), as on a fresh machine, and no active virtualenv."""
    env = {**os.environ, "PIP_NO_CACHE_DIR": "1", "UV_CACHE_DIR": str(scratch / "uv-cache")}
    env.pop("VIRTUAL_ENV", None)
    return env


def run_fresh(commit: str, keep: bool) -> dict:
    """Clone at ``commit``, run ``.ci/run`` with cold caches; the log's figures and the wall times."""
    scratch, repo = fresh_clone(commit, "rsac_fresh_")
    ci = repo / ".ci" / "run"
    if "--durations" not in ci.read_text():
        ci.write_text(re.sub(r"(?m)^make test$", 'make test ARGS="--durations=15"', ci.read_text()))
    env = {**cold_env(scratch), "CI": "true", "TORCHINDUCTOR_CACHE_DIR": str(scratch / "inductor")}
    t0 = time.perf_counter()
    proc = subprocess.Popen(["bash", str(ci)], cwd=repo, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    lines, pytest_started = [], None
    assert proc.stdout is not None
    for raw in proc.stdout:
        line = raw.decode(errors="replace")
        if pytest_started is None and "pytest" in line and "OMP_NUM_THREADS=1" in line:
            pytest_started = time.perf_counter() - t0
        lines.append(line)
    rc = proc.wait()
    wall = time.perf_counter() - t0
    out = {"exit_code": rc, "wall_s": round(wall, 1), "install_s": round(pytest_started or 0.0, 1)}
    out |= parse_log("".join(lines))
    if not keep:
        shutil.rmtree(scratch, ignore_errors=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--commit", default="HEAD")
    ap.add_argument("--keep", action="store_true", help="keep the scratch clone")
    ap.add_argument("--parse", type=Path, help="read a finished run's log instead of running one")
    ap.add_argument("--wall-s", type=float, help="with --parse: the command's wall time")
    args = ap.parse_args()
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--short", args.commit], capture_output=True, text=True, check=True
    ).stdout.strip()
    if args.parse:
        res = parse_log(args.parse.read_text()) | {"wall_s": args.wall_s, "log": str(args.parse)}
        if args.wall_s and res["pytest_s"]:  # the install and pytest's start-up: the rest of the command
            res["install_s"] = round(args.wall_s - res["pytest_s"], 1)
    else:
        res = run_fresh(commit, args.keep)
    cpu = next(
        (
            ln.split(":", 1)[1].strip()
            for ln in Path("/proc/cpuinfo").read_text().splitlines()
            if ln.startswith("model name")
        ),
        "",
    )
    print(
        json.dumps(
            {
                "benchmark": "make_test_time",
                "commit": commit,
                "cpu": cpu,
                "cores": os.cpu_count(),
                "python": sys.version.split()[0],
                **res,
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
