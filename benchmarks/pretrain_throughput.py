"""Expert pre-training, one core vs two: the actor's BC and the critics' MC regression one after the other
(``algo.pretrain_parallel=false``) and side by side in two threads (``true``, the default). Prints one JSON
object: seconds per round of ``--steps`` BC + ``--steps`` MC steps for each mode (median over interleaved
rounds), their ratio, and whether both modes end with the same weights bit for bit.

Setup: the R-SAC defaults (residual-like nets 3 x 256, batch 128), ``make train``'s 60k demonstration rows
(random observations and actions: the cost does not depend on the values), 1 torch thread per thread.

    python benchmarks/pretrain_throughput.py [--steps 600] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch
from tensordict import TensorDict

from rsac_rl.algorithms import make_algorithm
from rsac_rl.compose import compose_config

ROWS, OBS = 60_000, 37


def demos(seed: int = 0) -> TensorDict:
    """``[N, T]`` demonstrations of the fields pre-training reads (complete episodes, rewards, done flags)."""
    g = torch.Generator().manual_seed(seed)
    n, t = 300, ROWS // 300
    td = TensorDict(
        {
            "observation": torch.rand(n, t, OBS, generator=g) * 2 - 1,
            "action": torch.rand(n, t, 2, generator=g) * 2 - 1,
            "expert_action": torch.rand(n, t, 2, generator=g) * 2 - 1,
            "episode_complete": torch.ones(n, t, dtype=torch.bool),
            "next": {"reward": torch.rand(n, t, 1, generator=g), "done": torch.zeros(n, t, 1, dtype=torch.bool)},
        },
        batch_size=[n, t],
    )
    td["next", "done"][:, -1] = True
    return td


def one_round(parallel: bool, steps: int, data: TensorDict) -> tuple[float, dict[str, torch.Tensor]]:
    """Seconds of one pre-training (``steps`` BC and ``steps`` MC steps) and the loss module's weights."""
    cfg = compose_config([f"algo.pretrain_steps={steps}", f"algo.pretrain_parallel={parallel}"])
    torch.manual_seed(0)
    algo = make_algorithm(cfg.algo, cfg.model, OBS, _spec(), 8)
    t0 = time.perf_counter()
    algo.pretrain(data, seed=0)
    return time.perf_counter() - t0, {k: v.detach().clone() for k, v in algo.loss.state_dict().items()}


def _spec():
    from torchrl.data import Bounded

    return Bounded(-1.0, 1.0, shape=(2,))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    data = demos()
    times: dict[str, list[float]] = {"sequential": [], "parallel": []}
    weights = {}
    for _ in range(args.rounds):  # interleaved: load changes hit both modes alike
        for mode in times:
            dt, weights[mode] = one_round(mode == "parallel", args.steps, data)
            times[mode].append(dt)
    same = all(torch.equal(v, weights["parallel"][k]) for k, v in weights["sequential"].items())
    med = {k: statistics.median(v) for k, v in times.items()}
    out = {
        "benchmark": "pretrain_throughput",
        "steps_per_phase": args.steps,
        "rounds": args.rounds,
        "s_per_pretraining": {k: round(v, 2) for k, v in med.items()},
        "all_s": {k: [round(x, 2) for x in v] for k, v in times.items()},
        "parallel_over_sequential": round(med["parallel"] / med["sequential"], 3),
        "same_weights_bit_for_bit": same,
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
