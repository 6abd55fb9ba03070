"""First contact: what a new user meets with default arguments and no thread flags. Prints one JSON object.

    python benchmarks/first_contact.py [--quick] [--skip SECTION ...] [--merge NAME=PATH ...] [--out FILE]

Sections (:data:`SECTIONS`, in this order; ``--skip`` leaves one out and the JSON lists it under ``skipped``):

- ``gym_one_robot``: steps/s of ``gymnasium.make("rsac_rl/AgriField-v0", dynamic=True, start="random",
  target="random")`` with default arguments (the numpy step) against ``benchmarks/numpy_field_env.py`` (a
  plain numpy env of the same field) and the torch step (``backend="torch"``, the default before), measured
  interleaved in this process (median of rounds); ``ratio_default_over_numpy_env`` wants >= 1. Plus a
  cProfile split of each backend's step (share of the step's time per function).
- ``busy_core``: while a second process (``python -c 'while True: pass'``) keeps one core busy, the rate of
  ``FieldEnv`` at 4,096 robots (``step_and_maybe_reset``, dynamic, random starts and targets) and of the
  README's ``make_vec`` with 256 robots, each in a fresh process with no thread variable set (the library's
  default) and with ``OMP_NUM_THREADS=1``, alternated (``--rounds``), each run the median of 10 windows,
  medians of the runs; ``ratio_default_over_one_thread`` wants >= 0.8. ``torch_default``
  (``RSAC_THREADS=keep``: torch's own thread count, what the library did before) is measured once each,
  unless ``--no-cliff``.
- ``sb3_snippet``: the README's Stable-Baselines3 snippet (``SAC("MlpPolicy", env).learn(...)`` on
  ``gymnasium.make("rsac_rl/AgriField-v0", dynamic=True, target=[500, 500])``) for 2,000 steps in a fresh
  process, default threads, one core busy: wall seconds (and the same with ``OMP_NUM_THREADS=1``, alternated,
  ``--sb3-rounds`` pairs).
- ``cli``: seconds to the answer of ``rsac-plan --help`` and of ``rsac-eval`` given a missing checkpoint
  (median of 3 runs each, in a scratch directory, no busy core).

Figures that other scripts measure are merged, not re-measured: ``--merge learner=FILE`` (the JSON of
``benchmarks/learner_throughput.py --in-loop-only``) and ``--merge make_train=FILE`` (``benchmarks/
train_main.py``) go under ``merged``; those neither measured nor merged are named under ``not_measured``
with the command that measures them (:data:`MERGEABLE`). Compare ratios within one run: absolute rates
move with the load of a shared machine.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import platform
import pstats
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
GYM_KW = dict(dynamic=True, start="random", target="random")
#: The README's one-robot env and vector env (``## From gymnasium and Stable-Baselines3``).
README_ENV = dict(dynamic=True, target=[500, 500])
README_VEC = dict(num_envs=256, vectorization_mode="vector_entry_point", start="random", target="random")
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "RSAC_THREADS")
#: Thread settings of the busy-core runs: extra environment variables of the child process.
VARIANTS = {"default": {}, "one_thread": {"OMP_NUM_THREADS": "1"}, "torch_default": {"RSAC_THREADS": "keep"}}
SECTIONS = ("gym_one_robot", "busy_core", "sb3_snippet", "cli")
MERGEABLE = {
    "learner": "python benchmarks/learner_throughput.py --in-loop-only (in-loop / plain torch, one thread)",
    "make_train": "python benchmarks/train_main.py (make train's wall time and eval.json)",
}


# ------------------------------------------------------------------ child measurements (fresh processes)
def child_field_env(seconds: float) -> dict:
    """Robot-steps/s of ``FieldEnv(num_envs=4096)``'s ``step_and_maybe_reset`` (random actions)."""
    import torch

    from rsac_rl.envs import FieldEnv

    env = FieldEnv(num_envs=4096, **GYM_KW)
    td = env.reset()
    g = torch.Generator().manual_seed(0)
    actions = [torch.rand(4096, 2, generator=g) * 2 - 1 for _ in range(8)]
    box = [td]

    def step(i: int) -> None:
        box[0]["action"] = actions[i % 8]
        box[0] = env.step_and_maybe_reset(box[0])[1]

    rate = _windowed(step, seconds)
    return {"robot_steps_per_s": rate * 4096, "threads": torch.get_num_threads()}


def _windowed(step: Callable[[int], None], seconds: float, windows: int = 10) -> float:
    """Calls/s of ``step(i)``: the median over ``windows`` windows of ``seconds / windows`` (after 3 warm-up
    calls), so that a burst of another process's load moves one window, not the figure."""
    for i in range(3):
        step(i)
    rates, i = [], 0
    for _ in range(windows):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds / windows:
            step(i)
            n, i = n + 1, i + 1
        rates.append(n / (time.perf_counter() - t0))
    return statistics.median(rates)


def child_make_vec(seconds: float) -> dict:
    """Vec-steps/s of the README's ``gymnasium.make_vec`` with 256 robots (random actions)."""
    import gymnasium
    import numpy as np
    import torch

    import rsac_rl  # noqa: F401

    venv = gymnasium.make_vec("rsac_rl/AgriField-v0", **README_VEC)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = [rng.uniform(-1, 1, (256, 2)).astype(np.float32) for _ in range(8)]
    rate = _windowed(lambda i: venv.step(actions[i % 8]), seconds)
    return {"vec_steps_per_s": rate, "threads": torch.get_num_threads()}


def child_sb3(steps: int) -> dict:
    """The README's Stable-Baselines3 snippet with ``learn(steps)``: seconds of ``learn``."""
    import gymnasium
    import torch
    from stable_baselines3 import SAC

    import rsac_rl  # noqa: F401

    env = gymnasium.make("rsac_rl/AgriField-v0", **README_ENV)  # one robot
    t0 = time.perf_counter()
    SAC("MlpPolicy", env).learn(steps)
    return {"learn_s": time.perf_counter() - t0, "threads": torch.get_num_threads()}


CHILDREN: dict[str, Callable[[float], dict]] = {
    "field_env": child_field_env,
    "make_vec": child_make_vec,
    "sb3": lambda n: child_sb3(int(n)),
}


def run_child(name: str, arg: float, extra_env: dict[str, str], timeout: float) -> dict:
    """One child measurement in a fresh process (no thread variable but ``extra_env``): its JSON, plus the
    process's wall seconds; ``{"timed_out": True}`` past ``timeout``."""
    env = {k: v for k, v in os.environ.items() if k not in THREAD_VARS} | extra_env
    env |= {"RL_WARNINGS": "0", "PYTHONWARNINGS": "ignore"}
    cmd = [sys.executable, __file__, "--child", name, "--arg", str(arg)]
    t0 = time.perf_counter()
    try:
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    except subprocess.TimeoutExpired:
        return {"timed_out": True, "timeout_s": timeout}
    if done.returncode:
        raise RuntimeError(f"child {name} {extra_env} failed:\n{done.stderr[-3000:]}")
    out = json.loads(done.stdout.strip().splitlines()[-1])
    return out | {"process_wall_s": time.perf_counter() - t0}


class BusyCore:
    """A second process spinning on one core while the block runs (``python -c 'while True: pass'``)."""

    def __enter__(self) -> BusyCore:
        self.proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        return self

    def __exit__(self, *exc: object) -> None:
        self.proc.kill()
        self.proc.wait()


# ------------------------------------------------------------------ sections
def gym_one_robot(seconds: float, rounds: int) -> dict:
    """The default one-robot gym env, its torch step and the numpy env, interleaved (module docstring)."""
    import gymnasium
    import numpy as np

    import rsac_rl  # noqa: F401

    sys.path.insert(0, str(ROOT / "benchmarks"))
    from numpy_field_env import NumpyFieldEnv

    t0 = time.perf_counter()
    default = gymnasium.make("rsac_rl/AgriField-v0", **GYM_KW)
    build_s = time.perf_counter() - t0
    envs = {"default": default, "torch_step": gymnasium.make("rsac_rl/AgriField-v0", backend="torch", **GYM_KW)}
    envs["numpy_env"] = NumpyFieldEnv()
    actions = np.random.default_rng(0).uniform(-1, 1, (64, 2)).astype(np.float32)
    rates: dict[str, list[float]] = {k: [] for k in envs}
    for env in envs.values():
        env.reset(seed=0)
        _steps(env, actions, 0.1 * seconds)
    for _ in range(rounds):
        for name, env in envs.items():
            rates[name].append(_steps(env, actions, seconds / rounds))
    med = {k: statistics.median(v) for k, v in rates.items()}
    return {
        "steps_per_s": {k: round(v) for k, v in med.items()},
        "ratio_default_over_numpy_env": round(med["default"] / med["numpy_env"], 2),
        "ratio_default_over_numpy_env_per_round": [
            round(a / b, 2) for a, b in zip(rates["default"], rates["numpy_env"], strict=True)
        ],
        "ratio_torch_step_over_numpy_env": round(med["torch_step"] / med["numpy_env"], 2),
        "us_per_step": {k: round(1e6 / v, 1) for k, v in med.items()},
        "default_backend": default.unwrapped.backend,
        "default_build_s": round(build_s, 3),
        "rounds": rounds,
        "profile_share_of_step": {k: _profile(envs[k], actions) for k in ("default", "torch_step")},
    }


def _steps(env: object, actions: object, seconds: float) -> float:
    """Steps/s of ``env`` under ``actions`` for ``seconds`` (reset at episode ends)."""
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        _, _, term, trunc, _ = env.step(actions[n % 64])
        if term or trunc:
            env.reset()
        n += 1
    return n / (time.perf_counter() - t0)


def _profile(env: object, actions: object, steps: int = 1500) -> dict[str, float]:
    """cProfile of ``steps`` steps: each rsac_rl function's cumulative share of the step (> 3 %)."""
    env.reset(seed=1)
    prof = cProfile.Profile()
    prof.enable()
    for i in range(steps):
        _, _, term, trunc, _ = env.step(actions[i % 64])
        if term or trunc:
            env.reset()
    prof.disable()
    stats = pstats.Stats(prof).stats  # {(file, line, name): (cc, nc, tt, ct, callers)}
    total = sum(tt for _, _, tt, _, _ in stats.values())
    shares = {}
    for (file, _, name), (_, _, _, ct, _) in stats.items():
        if "rsac_rl" in file and ct / total > 0.03:
            shares[f"{Path(file).stem}.{name}"] = round(ct / total, 3)
    return dict(sorted(shares.items(), key=lambda kv: -kv[1]))


def busy_core(seconds: float, rounds: int, cliff: bool) -> dict:
    """FieldEnv at 4,096 robots and make_vec at 256, default threads vs one, beside a busy core."""
    out: dict = {"busy": "python -c 'while True: pass' (one core)", "cores": os.cpu_count(), "rounds": rounds}
    with BusyCore():
        for name, key in (("field_env_4096", "robot_steps_per_s"), ("make_vec_256", "vec_steps_per_s")):
            child = "field_env" if name.startswith("field") else "make_vec"
            runs: dict[str, list[dict]] = {"default": [], "one_thread": []}
            for r in range(rounds):  # alternated A B, B A, ...
                for variant in ("default", "one_thread") if r % 2 == 0 else ("one_thread", "default"):
                    runs[variant].append(run_child(child, seconds, VARIANTS[variant], timeout=300))
            med = {v: statistics.median(r[key] for r in rs) for v, rs in runs.items()}
            res = {f"{key}_{v}": round(m) for v, m in med.items()} | {
                "runs": {v: [round(r[key]) for r in rs] for v, rs in runs.items()},
                "threads": {v: rs[0]["threads"] for v, rs in runs.items()},
            }
            res["ratio_default_over_one_thread"] = round(med["default"] / med["one_thread"], 3)
            if cliff:
                before = run_child(child, seconds, VARIANTS["torch_default"], timeout=300)
                res[f"{key}_torch_default"] = round(before[key]) if key in before else before
                res["threads"]["torch_default"] = before.get("threads")
                if key in before:
                    res["ratio_torch_default_over_one_thread"] = round(before[key] / med["one_thread"], 3)
            out[name] = res
    return out


def sb3_snippet(steps: int, rounds: int) -> dict:
    """The README's SB3 snippet, default threads, one core busy; with ``rounds`` > 0 also alternated with
    ``OMP_NUM_THREADS=1`` runs (A B, B A, ...: the default first), medians and every run's seconds."""
    try:
        import stable_baselines3
    except ImportError:
        return {"error": "stable_baselines3 is not installed"}
    out: dict = {"steps": steps, "stable_baselines3": stable_baselines3.__version__, "env": README_ENV}
    runs: dict[str, list[dict]] = {"default": [], "one_thread": []}
    with BusyCore():
        order = [("default", "one_thread") if r % 2 == 0 else ("one_thread", "default") for r in range(rounds)]
        for v in [v for pair in order for v in pair] or ["default"]:
            runs[v].append(run_child("sb3", steps, VARIANTS[v], timeout=600))
    for v, rs in runs.items():
        if rs and not any(r.get("timed_out") for r in rs):
            out[v] = {"learn_s": round(statistics.median(r["learn_s"] for r in rs), 1), "threads": rs[0]["threads"]}
            out[v] |= {"process_wall_s": round(statistics.median(r["process_wall_s"] for r in rs), 1)}
            out[v]["runs_learn_s"] = [round(r["learn_s"], 1) for r in rs]
        elif rs:
            out[v] = {"timed_out": True, "runs": rs}
    return out


def cli(repeats: int = 3) -> dict:
    """Seconds to the answer of ``rsac-plan --help`` and of ``rsac-eval`` with a missing checkpoint."""
    scratch = Path(tempfile.mkdtemp(prefix="rsac_first_contact_"))
    cmds = {
        "rsac_plan_help": [str(BIN / "rsac-plan"), "--help"],
        "rsac_eval_missing_checkpoint": [str(BIN / "rsac-eval"), f"checkpoint={scratch / 'missing.pt'}"],
    }
    out: dict = {}
    for name, cmd in cmds.items():
        times, last = [], None
        for _ in range(repeats):
            t0 = time.perf_counter()
            last = subprocess.run(cmd, capture_output=True, text=True, cwd=scratch, timeout=300)
            times.append(time.perf_counter() - t0)
        err = [line for line in last.stderr.splitlines() if line.strip()]
        out[name] = {"seconds": round(statistics.median(times), 2), "runs_s": [round(t, 2) for t in times]}
        out[name] |= {"exit": last.returncode, "stderr_lines": len(err), "stderr_first": err[0] if err else None}
    out["scratch_left"] = sorted(p.name for p in scratch.iterdir())  # what a failed command left behind
    return out


# ------------------------------------------------------------------ main
def _commit() -> dict:
    """The commit measured and which package files differ from it."""
    git = ["git", "-C", str(ROOT)]
    head = subprocess.run([*git, "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    dirty = subprocess.run([*git, "status", "--porcelain", "rsac_rl"], capture_output=True, text=True).stdout
    return {"commit": head, "uncommitted_package_files": sorted(line[3:] for line in dirty.splitlines())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="short runs (a smoke test of the script)")
    ap.add_argument("--skip", nargs="*", default=[], choices=SECTIONS, help="sections to leave out")
    ap.add_argument("--merge", nargs="*", default=[], metavar="NAME=PATH", help=f"merge {sorted(MERGEABLE)}")
    ap.add_argument("--no-cliff", action="store_true", help="no busy-core run at torch's own thread count")
    ap.add_argument("--rounds", type=int, default=5, help="busy-core rounds per variant (alternated)")
    ap.add_argument("--sb3-rounds", type=int, default=1, help="SB3 rounds of (default, one thread); 0: default only")
    ap.add_argument("--out", type=Path, help="also write the JSON here")
    ap.add_argument("--child", choices=sorted(CHILDREN), help=argparse.SUPPRESS)
    ap.add_argument("--arg", type=float, default=3.0, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(CHILDREN[a.child](a.arg)))
        return
    secs, rounds = (1.0, 1) if a.quick else (3.0, a.rounds)
    out: dict = {"benchmark": "first_contact", **_commit(), "machine": platform.processor() or platform.machine()}
    out |= {"python": platform.python_version(), "cores": os.cpu_count(), "skipped": list(a.skip), "sections": {}}
    runs = {
        "gym_one_robot": lambda: gym_one_robot(3 * secs, 3 * rounds),
        "busy_core": lambda: busy_core(secs, rounds, cliff=not a.no_cliff),
        "sb3_snippet": lambda: sb3_snippet(200 if a.quick else 2000, 0 if a.quick else a.sb3_rounds),
        "cli": lambda: cli(1 if a.quick else 3),
    }
    for name in SECTIONS:
        if name not in a.skip:
            t0 = time.perf_counter()
            out["sections"][name] = runs[name]() | {"section_s": round(time.perf_counter() - t0, 1)}
    merged = dict(m.split("=", 1) for m in a.merge)
    unknown = set(merged) - set(MERGEABLE)
    if unknown:
        raise SystemExit(f"--merge takes {sorted(MERGEABLE)}, got {sorted(unknown)}")
    out["merged"] = {k: {"from": p, "data": json.loads(Path(p).read_text())} for k, p in merged.items()}
    out["not_measured"] = {k: how for k, how in MERGEABLE.items() if k not in merged}
    text = json.dumps(out, indent=1)
    print(text)
    if a.out:
        a.out.write_text(text + "\n")


if __name__ == "__main__":
    main()
