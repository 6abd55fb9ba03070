"""How much learner compute ``make paper`` needs, and the least wall time that compute allows on this machine.

Composes every job of every grid in ``make paper``'s order (as ``benchmarks/paper_reuse.py`` does), drops the
copies (a config already run by an earlier grid) and counts, per grid, the gradient steps the trained runs
take: RL updates (``int(frames_per_batch * utd_ratio)`` per collector batch once ``init_random_frames`` are
collected, the trainer's rule) and pre-training steps (``algo.pretrain_steps`` per pre-training run, each one
actor BC step plus one critic MC step, and ``expert.dagger_rounds * dagger_steps`` more; a borrowing run has
none). It then prices them with measured per-step costs from two earlier benchmark JSONs and prints ONE JSON
object:

- ``floor_plain_h``: the SAC updates at a hand-written plain-torch update's cost (one thread, the same work:
  ``learner_throughput`` ``in_loop_one_thread.ms_per_update_plain_same_work``) plus the pre-training steps at
  our own measured cost (``pretrain_throughput``, one thread, batch 128: ablation_generalist's 512-batch steps
  cost more), divided over ``--cores`` jobs. DQN / D3QN
  updates, env steps, expert demos, evaluation and start-up are left out, so this is a lower bound on what any
  implementation of these budgets needs here;
- ``learner_ours_h``: the same steps at our in-loop update's cost (``ms_per_update_in_loop``).

    python benchmarks/paper_compute.py [--cores 2] [--learner benchmarks/results/learner_throughput_fb792ec.json]
        [--pretrain benchmarks/results/pretrain_throughput_c7d7415.json]
"""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter
from pathlib import Path

from omegaconf import DictConfig
from paper_reuse import PHASES, classify_jobs

RESULTS = Path(__file__).resolve().parent / "results"


def rl_updates(cfg: DictConfig) -> int:
    """Gradient updates of the RL phase: the trainer's ``int(batch * utd_ratio)`` per collector batch once
    ``init_random_frames`` frames are in (the last batch may overshoot ``total_frames``, as the collector's)."""
    c, per_batch = cfg.collector, int(cfg.collector.frames_per_batch * cfg.algo.utd_ratio)
    batches = math.ceil(c.total_frames / c.frames_per_batch)
    return sum(per_batch for b in range(1, batches + 1) if b * c.frames_per_batch >= c.init_random_frames)


def pretrain_steps(cfg: DictConfig) -> int:
    """Pre-training steps of a run that pre-trains itself (BC, plus DAgger rounds' BC; the critic's MC
    regression runs as many steps beside them)."""
    if not (cfg.algo.expert_pretrain and cfg.algo.pretrain_steps > 0):
        return 0
    rounds = cfg.expert.dagger_rounds
    return cfg.algo.pretrain_steps + rounds * (cfg.expert.dagger_steps or cfg.algo.pretrain_steps)


def count_work() -> dict[str, dict[str, int]]:
    """Per grid: trained runs, SAC updates, DQN-family updates and pre-training steps (copies excluded; a run
    that borrows its pre-training has none: :func:`paper_reuse.classify_jobs`)."""
    out: dict[str, Counter] = {}
    for grid, cfg, kind in classify_jobs():
        work = out.setdefault(grid, Counter())
        if kind not in PHASES:  # a copy of an earlier grid's run
            continue
        work["trained_runs"] += 1
        work["dqn_updates" if cfg.algo.name in ("dqn", "d3qn") else "sac_updates"] += rl_updates(cfg)
        if kind != "no_pretraining":  # a borrowing run counts 0 steps (the key is there for its grid)
            work["pretrain_steps"] += pretrain_steps(cfg) if kind == "pretrains" else 0
    return {grid: dict(work) for grid, work in out.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cores", type=int, default=2, help="jobs in parallel (make paper: 2)")
    p.add_argument("--learner", default=str(RESULTS / "learner_throughput_fb792ec.json"))
    p.add_argument("--pretrain", default=str(RESULTS / "pretrain_throughput_c7d7415.json"))
    args = p.parse_args()
    learner = json.loads(Path(args.learner).read_text())["in_loop_one_thread"]
    pre = json.loads(Path(args.pretrain).read_text())
    plain_ms, ours_ms = learner["ms_per_update_plain_same_work"], learner["ms_per_update_in_loop"]
    pre_ms = 1e3 * pre["s_per_pretraining"]["sequential"] / pre["steps_per_phase"]  # one BC + one critic step
    grids = count_work()
    total = Counter()
    for work in grids.values():
        total.update(work)

    def hours(update_ms: float) -> float:
        job_s = (total["sac_updates"] * update_ms + total["pretrain_steps"] * pre_ms) / 1e3
        return round(job_s / args.cores / 3600, 2)

    out = {
        "benchmark": "paper_compute",
        "grids": grids,
        "total": dict(total),
        "costs_ms": {
            "sac_update_plain_same_work": plain_ms,
            "sac_update_ours_in_loop": ours_ms,
            "pretrain_step": round(pre_ms, 2),
        },
        "cost_sources": {"learner": Path(args.learner).name, "pretrain": Path(args.pretrain).name},
        "cores": args.cores,
        "floor_plain_h": hours(plain_ms),
        "learner_ours_h": hours(ours_ms),
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
