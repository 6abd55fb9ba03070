"""Issue #8 end to end, as JSON: the paper-map generalist and the layout-general policy, trained and scored.

Steps (each a console-script call, outputs kept under ``OUT``, default a fresh temp dir):

1. ``rsac-train +experiment=generalist``: one policy for every start/target on the paper map; its eval.json
   has the 7 paper targets from (0, 0) and 500 random start/target pairs.
2. ``rsac-train +experiment=generalist_layouts``: trained on random fields; eval.json: 500 random pairs on
   held-out fields (a disjoint seed range).
3. ``rsac-eval`` of (2) on the paper map, zero-shot (7 targets + 500 random pairs); of both policies as
   they were after pre-training (``checkpoints/pretrained.pt``), on their own evaluations.
4. ``rsac-eval`` of (1) and (2) with moving obstacles: 1,000 seeded random-pair episodes each.
5. ``rsac-eval policy=expert`` on the 7 targets (the expert row of the report).
6. ``rsac-report`` over (1), (5) and any per-target R-SAC sweep dirs given with ``--per-target DIR``.

    python benchmarks/generalist.py [--out OUT] [--per-target multirun/paper/paper_static] [-- overrides]

Takes about 25 min on the 2-core reference machine (both trainings ~8-10 min each).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BIN = Path(sys.executable).parent
ENV = {**os.environ, "RL_WARNINGS": "0", "OMP_NUM_THREADS": "1"}
TARGETS = "[[500,500],[600,600],[400,400],[600,100],[200,400],[300,500],[600,300]]"


def _run(name: str, args: list[str], out: Path, timings: dict[str, float]) -> dict:
    """Run a console script with ``hydra.run.dir=out/name``; returns its eval.json (reuses a finished one)."""
    run_dir = out / name
    if not (run_dir / "eval.json").is_file():
        t0 = time.perf_counter()
        cmd = [str(BIN / args[0]), *args[1:], f"hydra.run.dir={run_dir}"]
        subprocess.run(cmd, check=True, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        timings[name] = round(time.perf_counter() - t0, 1)
    return json.loads((run_dir / "eval.json").read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=None, help="where the runs go (default: a fresh temp dir)")
    ap.add_argument("--per-target", nargs="*", default=[], help="per-target R-SAC run/sweep dirs for the report")
    ap.add_argument("overrides", nargs="*", help="extra overrides for both trainings")
    a = ap.parse_args()
    out = a.out or Path(tempfile.mkdtemp(prefix="rsac_generalist_"))
    out.mkdir(parents=True, exist_ok=True)
    t: dict[str, float] = {}
    ckpt, pre_ckpt = "checkpoints/last.pt", "checkpoints/pretrained.pt"
    gen = _run("generalist", ["rsac-train", "+experiment=generalist", *a.overrides], out, t)
    lay = _run("generalist_layouts", ["rsac-train", "+experiment=generalist_layouts", *a.overrides], out, t)
    lay_ckpt = f"checkpoint={out / 'generalist_layouts' / ckpt}"
    zero = _run(
        "layouts_on_paper_map",
        ["rsac-eval", lay_ckpt, "env.start=[0,0]", f"eval.targets={TARGETS[:-1]},random]", "eval.random_episodes=500"],
        out,
        t,
    )
    # the same evaluations of the policies before RL (BC + DAgger pre-training only)
    pre = {
        name: _run(
            f"{name}_pretrained", ["rsac-eval", f"checkpoint={out / name / pre_ckpt}", f"+experiment={name}"], out, t
        )
        for name in ("generalist", "generalist_layouts")
    }
    dyn = {}
    for name in ("generalist", "generalist_layouts"):
        c = out / name / ckpt
        layout = ["env.layout=random", "env.layout_seeds=[1000000,1010000]"] if name == "generalist_layouts" else []
        dyn[name] = _run(
            f"{name}_dynamic",
            [
                "rsac-eval",
                f"checkpoint={c}",
                "env.dynamic=true",
                "env.start=random",
                "env.target=random",
                "eval.episodes=1000",
                "eval.plots=false",
                "seed=11",
                *layout,
            ],
            out,
            t,
        )
    expert = _run("expert", ["rsac-eval", "policy=expert", f"eval.targets={TARGETS}", "eval.start=[0,0]"], out, t)
    report = out / "report"
    subprocess.run(
        [str(BIN / "rsac-report"), str(out / "generalist"), str(out / "expert"), *a.per_target, "--out", str(report)],
        check=True,
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )

    def rows(ev: dict) -> dict:
        keep = ("episodes", "success_rate", "collision_rate", "timeout_rate", "optimality_ratio", "spl")
        return {k: {m: r.get(m) for m in keep} for k, r in ev["targets"].items()}

    print(
        json.dumps(
            {
                "benchmark": "generalist",
                "out": str(out),
                "overrides": a.overrides,
                "command_wall_s": t,
                "generalist_paper_map": {"train_wall_s": gen.get("train_wall_s"), "targets": rows(gen)},
                "generalist_layouts_heldout": {
                    "train_wall_s": lay.get("train_wall_s"),
                    "layouts": lay.get("layouts"),
                    "targets": rows(lay),
                },
                "layouts_policy_on_paper_map_zero_shot": rows(zero),
                "pretraining_only": {k: rows(v) for k, v in pre.items()},
                "dynamic_1000_random_pairs": {k: rows(v) for k, v in dyn.items()},
                "expert": rows(expert),
                "report": str(report / "report.md"),
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
