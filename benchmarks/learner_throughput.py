"""Learner throughput: our R-SAC update (TorchRL losses) vs a hand-written plain-torch update.

Prints ONE JSON object. Setup: batch 128, obs_dim 37, residual-like nets (hidden 256, depth 3), twin critics
with delayed targets, learned temperature, one Adam over (actor, critic, alpha) groups (ours: fused, the
config default; plain: torch's default), SoftUpdate(tau).
Continuous SAC (2-D Tanh-Gaussian action) and discrete SAC (8 actions). "ours" is
``rsac_rl.algorithms.Updater`` around ``make_sac_loss`` (``BCSACLoss``: SACLoss' numbers computed on plain
tensors, or DiscreteSACLoss); "plain" is the same update written in pure torch on the same ``ResidualMLP``
networks (two critic modules, one backward, critic weights detached in the actor loss,
``torch._foreach_lerp_`` target update). Both run eagerly and under ``torch.compile`` (mode default, the first
call eager and the compile warm-up timed separately). ``ours_eager_parallel`` and ``in_loop_parallel`` are
``algo.parallel_update=true`` (the critics' half of each update in a second thread, the same numbers);
``in_loop_one_thread`` is the same loop in one thread (the default config since the lean loss). The plain
reference runs in one thread. In-loop variants (``--in-loop``): see :data:`IN_LOOP`; the plain references are
timed between the loop's collector batches (``*_interleaved``, the figures to quote).

Timings interleave the variants in chunks and report medians (this box is shared and noisy). The default
is ONE intra-op thread: with two OpenMP threads on the shared 2-vCPU box, updates intermittently slow
down ~50x (OpenMP barriers waiting on a busy vCPU), so 2-thread numbers are not reproducible here.

usage: python benchmarks/learner_throughput.py [--threads 1] [--chunks 7] [--chunk-updates 20]
       [--no-compile] [--compile-plain] [--out benchmarks/results/learner_throughput_<commit>.json]
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from pathlib import Path

import torch
import torch.nn.functional as F
from tensordict import TensorDict
from torch import nn
from torchrl.data import Bounded, Categorical

from rsac_rl.algorithms import Updater, make_optimizer, make_sac_loss
from rsac_rl.models import (
    ResidualMLP,
    make_discrete_actor,
    make_discrete_critic,
    make_sac_actor,
    make_sac_critic,
)

B, OBS, ACT, N_ACT, HIDDEN, DEPTH = 128, 37, 2, 8, 256, 3
GAMMA, TAU, LR = 0.99, 0.005, 3e-4
POOL = 16  # distinct pre-generated batches cycled through (sampling cost excluded)
SCALE_BIAS = math.log(math.expm1(1.0))  # NormalParamExtractor "biased_softplus_1.0"


def make_batches(discrete: bool, seed: int = 0, training_keys: bool = False) -> list[TensorDict]:
    """``POOL`` random batches; ``training_keys`` adds what a training batch carries (read by
    ``PlainSAC(same_work=True)``): expert actions, BC labels, IS weights, n-step counts."""
    g = torch.Generator().manual_seed(seed)
    out = []
    for _ in range(POOL):
        action = torch.randint(0, N_ACT, (B,), generator=g) if discrete else torch.rand(B, ACT, generator=g) * 2 - 1
        term = torch.rand(B, 1, generator=g) < 0.05
        extra = {
            "expert_action": torch.rand(B, ACT, generator=g) * 2 - 1,
            "bc_label": torch.arange(B) >= B // 2,  # half expert rows, as algo.expert_ratio=0.5
            "priority_weight": torch.rand(B, generator=g) * 0.5 + 0.5,
            "steps_to_next_obs": torch.randint(1, 6, (B, 1), generator=g),
        }
        out.append(
            TensorDict(
                {
                    "observation": torch.randn(B, OBS, generator=g),
                    "action": action,
                    ("next", "observation"): torch.randn(B, OBS, generator=g),
                    ("next", "reward"): torch.randn(B, 1, generator=g),
                    ("next", "done"): term.clone(),
                    ("next", "terminated"): term,
                    **(extra if training_keys else {}),
                },
                batch_size=[B],
            )
        )
    return out


# ----------------------------------------------------------------------------------------------------------
# ours: TorchRL losses + rsac_rl.algorithms.Updater
def make_ours(discrete: bool, compile: bool, parallel: bool = False) -> Updater:
    torch.manual_seed(0)
    if discrete:
        spec = Categorical(N_ACT)
        actor = make_discrete_actor(OBS, spec, HIDDEN, DEPTH, True)
        critic = make_discrete_critic(OBS, spec, HIDDEN, DEPTH, True)
        loss, target = make_sac_loss(actor, critic, spec, GAMMA, tau=TAU)
    else:
        spec = Bounded(-1.0, 1.0, shape=(ACT,))
        actor = make_sac_actor(OBS, spec, HIDDEN, DEPTH, True)
        critic = make_sac_critic(OBS, spec, HIDDEN, DEPTH, True)
        loss, target = make_sac_loss(actor, critic, spec, GAMMA, tau=TAU)
    optimizer = make_optimizer(loss, LR, fused=True)  # as the config default algo.fused=true
    return Updater(loss, optimizer, target, compile=compile, compile_warmup=1, parallel=parallel)


# ----------------------------------------------------------------------------------------------------------
# plain torch reference on the same networks
class PlainSAC:
    """Hand-written SAC / discrete SAC update (no TorchRL): same nets, losses, optimizer and target rule.

    ``same_work=True`` (continuous only) adds what the training loop's update also does: importance weights
    of prioritized replay on both losses, n-step discounts ``gamma ** steps_to_next_obs``, the BC term on
    labelled rows at the TD3+BC scale (``algo.bc_weight`` 0.4) and gradient-norm clipping (``algo.grad_clip``
    10), with the fused Adam of the config."""

    def __init__(self, discrete: bool, same_work: bool = False) -> None:
        torch.manual_seed(0)
        if same_work and discrete:
            raise ValueError("same_work is for continuous SAC")
        self.discrete, self.same_work = discrete, same_work
        q_in, q_out = (OBS, N_ACT) if discrete else (OBS + ACT, 1)
        self.actor = ResidualMLP(OBS, N_ACT if discrete else 2 * ACT, HIDDEN, DEPTH, True)
        self.q1, self.q2 = (ResidualMLP(q_in, q_out, HIDDEN, DEPTH, True) for _ in range(2))
        self.q1_t, self.q2_t = (ResidualMLP(q_in, q_out, HIDDEN, DEPTH, True) for _ in range(2))
        for tgt, src in ((self.q1_t, self.q1), (self.q2_t, self.q2)):
            tgt.load_state_dict(src.state_dict())
            tgt.requires_grad_(False)
        self.log_alpha = nn.Parameter(torch.zeros(()))
        self.target_entropy = 0.6 * math.log(N_ACT) if discrete else -float(ACT)
        self.critic_params = list(self.q1.parameters()) + list(self.q2.parameters())
        self.target_params = list(self.q1_t.parameters()) + list(self.q2_t.parameters())
        self.opt = torch.optim.Adam(
            [
                {"params": list(self.actor.parameters())},
                {"params": self.critic_params},
                {"params": [self.log_alpha]},
            ],
            lr=LR,
            **({"fused": True} if same_work else {}),
        )
        self.params = [p for g in self.opt.param_groups for p in g["params"]]

    def _pi(self, obs: torch.Tensor, with_mean: bool = False) -> tuple[torch.Tensor, ...]:
        loc, raw = self.actor(obs).chunk(2, -1)
        scale = F.softplus(raw + SCALE_BIAS).clamp_min(1e-4)
        u = loc + scale * torch.randn_like(loc)
        normal_lp = -0.5 * ((u - loc) / scale) ** 2 - scale.log() - 0.5 * math.log(2 * math.pi)
        log_det = 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))  # log(1 - tanh(u)^2)
        out = (torch.tanh(u), (normal_lp - log_det).sum(-1))
        return (*out, torch.tanh(loc)) if with_mean else out

    @staticmethod
    def _detached_call(net: nn.Module, *args: torch.Tensor) -> torch.Tensor:
        params = {k: v.detach() for k, v in net.named_parameters()}
        return torch.func.functional_call(net, params, args)

    def update(self, obs, action, next_obs, reward, terminated, extra=None) -> torch.Tensor:
        if self.same_work:
            return self._update_same_work(obs, action, next_obs, reward, terminated, *extra)
        alpha = self.log_alpha.detach().exp()
        not_term = (~terminated).float()
        if self.discrete:
            with torch.no_grad():
                next_logp = torch.log_softmax(self.actor(next_obs), -1)
                next_q = torch.minimum(self.q1_t(next_obs), self.q2_t(next_obs))
                v_next = (next_logp.exp() * (next_q - alpha * next_logp)).sum(-1, keepdim=True)
                y = (reward + GAMMA * not_term * v_next).squeeze(-1)
            q1_all, q2_all = self.q1(obs), self.q2(obs)
            idx = action.unsqueeze(-1)
            q1, q2 = q1_all.gather(-1, idx).squeeze(-1), q2_all.gather(-1, idx).squeeze(-1)
            logp = torch.log_softmax(self.actor(obs), -1)
            p = logp.exp()
            min_q = torch.minimum(q1_all, q2_all).detach()
            loss_actor = (p * (alpha * logp - min_q)).sum(-1).mean()
            entropy_term = (p * logp).sum(-1).detach()
        else:
            with torch.no_grad():
                a_next, logp_next = self._pi(next_obs)
                q_next = torch.minimum(self.q1_t(next_obs, a_next), self.q2_t(next_obs, a_next)).squeeze(-1)
                y = reward.squeeze(-1) + GAMMA * not_term.squeeze(-1) * (q_next - alpha * logp_next)
            q1, q2 = self.q1(obs, action).squeeze(-1), self.q2(obs, action).squeeze(-1)
            a_new, logp = self._pi(obs)
            q_pi = torch.minimum(
                self._detached_call(self.q1, obs, a_new), self._detached_call(self.q2, obs, a_new)
            ).squeeze(-1)
            loss_actor = (alpha * logp - q_pi).mean()
            entropy_term = logp.detach()
        loss_q = ((q1 - y) ** 2 + (q2 - y) ** 2).mean()
        loss_alpha = (-self.log_alpha * (entropy_term + self.target_entropy)).mean()
        self._step(loss_q + loss_actor + loss_alpha)
        td_error = torch.maximum((q1 - y).abs(), (q2 - y).abs()).detach()
        return torch.stack([loss_q.detach(), loss_actor.detach(), loss_alpha.detach(), td_error.mean()])

    def _step(self, total: torch.Tensor, max_grad_norm: float | None = None) -> None:
        """Backward, optional gradient clipping, one optimizer step, the soft target update."""
        total.backward()
        if max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(self.params, max_grad_norm)
        self.opt.step()
        self.opt.zero_grad(set_to_none=True)
        with torch.no_grad():
            torch._foreach_lerp_(self.target_params, self.critic_params, TAU)

    def _update_same_work(self, obs, action, next_obs, reward, terminated, expert_action, label, w, k):
        alpha = self.log_alpha.detach().exp()
        with torch.no_grad():
            a_next, logp_next = self._pi(next_obs)
            q_next = torch.minimum(self.q1_t(next_obs, a_next), self.q2_t(next_obs, a_next)).squeeze(-1)
            discount = (GAMMA ** k.float()).squeeze(-1) * (~terminated).float().squeeze(-1)
            y = reward.squeeze(-1) + discount * (q_next - alpha * logp_next)
        q1, q2 = self.q1(obs, action).squeeze(-1), self.q2(obs, action).squeeze(-1)
        a_new, logp, mean = self._pi(obs, with_mean=True)
        q_pi = torch.minimum(
            self._detached_call(self.q1, obs, a_new), self._detached_call(self.q2, obs, a_new)
        ).squeeze(-1)
        loss_actor = (w * (alpha * logp - q_pi)).mean()
        mask = label.float()
        bc = 0.4 * q_pi.detach().abs().mean() * (((mean - expert_action) ** 2).sum(-1) * mask).sum() / mask.sum()
        loss_q = (w * ((q1 - y) ** 2 + (q2 - y) ** 2)).mean()
        loss_alpha = (-self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        self._step(loss_q + loss_actor + loss_alpha + bc, max_grad_norm=10.0)
        td_error = torch.maximum((q1 - y).abs(), (q2 - y).abs()).detach()
        return torch.stack([loss_q.detach(), loss_actor.detach(), bc.detach(), td_error.mean()])


def plain_fn(plain: PlainSAC, compile: bool) -> Callable[[TensorDict], torch.Tensor]:
    step = torch.compile(plain.update) if compile else plain.update
    calls = [0]

    def run(td: TensorDict) -> torch.Tensor:
        calls[0] += 1
        fn = step if calls[0] > 1 else plain.update  # first call eager, like Updater(compile_warmup=1)
        extra = None
        if plain.same_work:
            extra = tuple(td[k] for k in ("expert_action", "bc_label", "priority_weight", "steps_to_next_obs"))
        return fn(td["observation"], td["action"], td["next", "observation"], td["next", "reward"],
                  td["next", "terminated"], extra)  # fmt: skip

    return run


# ----------------------------------------------------------------------------------------------------------
def timed(fn: Callable[[TensorDict], object], batches: list[TensorDict], n: int, start: int = 0) -> float:
    """Wall time of ``n`` updates cycling through ``batches``."""
    t0 = time.perf_counter()
    for i in range(start, start + n):
        fn(batches[i % len(batches)])
    return time.perf_counter() - t0


def in_loop(frames: int, *overrides: str) -> dict[str, object]:
    """Seconds per update inside a real ``Trainer`` learner loop (R-SAC defaults: batch 128, 3x256 residual
    nets, n-step 5, prioritized replay, 50 % expert rows, BC term; sampling, loss, backward, optimizer,
    priorities and target update all counted) vs the plain-torch update of the same networks, same process.

    The plain references run interleaved with the loop: after each collector batch's updates, as many plain
    updates and as many plain same-work updates; ``*_interleaved`` are medians over those batches (the first,
    warm-up, batch left out) and ``ratio_*_interleaved`` the median of the per-batch ratios (until 2026-12-24
    the plain chunks ran after the loop, minutes later on this shared box: 15.6 vs 23.9 ms within one run)."""
    from rsac_rl.compose import compose_config
    from rsac_rl.training.trainer import Trainer

    fast = ["expert.frames=8192", "expert.num_envs=64", "algo.pretrain_steps=100", "eval.plots=false"]
    fast += [f"collector.total_frames={frames}", "logger.backend=''", "checkpoint_interval=100000", *overrides]
    cfg = compose_config(fast)
    trainer = Trainer(cfg, tempfile.mkdtemp(prefix="bench_loop_"))
    trainer.expert_data()
    trainer.pretrain()
    plain, batches = plain_fn(PlainSAC(False), False), make_batches(False)
    same, same_batches = plain_fn(PlainSAC(False, same_work=True), False), make_batches(False, training_keys=True)
    timed(plain, batches, 5)
    timed(same, same_batches, 5)
    pairs: list[tuple[float, float, float]] = []  # per collector batch: loop, plain, same-work (s per update)
    iteration = trainer._learner_iteration

    def interleaved(data: object) -> None:
        calls, learn_s = trainer.updater._calls, trainer.state.learn_s
        iteration(data)
        n = trainer.updater._calls - calls
        if n:
            loop = (trainer.state.learn_s - learn_s) / n
            pairs.append((loop, timed(plain, batches, n) / n, timed(same, same_batches, n) / n))

    trainer._learner_iteration = interleaved  # type: ignore[method-assign]
    trainer.learn()
    updates = trainer.updater._calls
    loop_s = trainer.state.learn_s / max(updates, 1)
    learn = [v for _, v in trainer.logger.history["time/learn_s"]]  # cumulative, one entry per collector batch
    per_batch = updates / len(learn)
    steady_s = (learn[-1] - learn[1]) / (per_batch * (len(learn) - 2))  # without the first two (warm-up, compile)
    steady = pairs[1:]
    med = [statistics.median(col) for col in zip(*steady, strict=True)]
    return {
        "overrides": list(overrides),
        "updates": updates,
        "ms_per_update_in_loop_interleaved": round(1e3 * med[0], 2),
        "ms_per_update_plain_interleaved": round(1e3 * med[1], 2),
        # the same work in plain torch: IS weights, n-step discounts, BC term, grad clipping, fused Adam
        "ms_per_update_plain_same_work_interleaved": round(1e3 * med[2], 2),
        "ratio_in_loop_over_plain_interleaved": round(statistics.median(a / b for a, b, _ in steady), 3),
        "ratio_in_loop_over_plain_same_work_interleaved": round(statistics.median(a / c for a, _, c in steady), 3),
        "interleaved_batches": len(steady),
        "ms_per_update_in_loop": round(1e3 * loop_s, 2),  # the whole run, warm-up included
        "ms_per_update_in_loop_steady": round(1e3 * steady_s, 2),
        "warmup_s": round(learn[1] - 2 * per_batch * steady_s, 2),
    }


#: in-loop variants: their overrides of the default config
IN_LOOP: dict[str, tuple[str, ...]] = {
    "in_loop_one_thread": ("algo.parallel_update=false",),
    "in_loop_parallel": ("algo.parallel_update=true",),
    "in_loop_multi_tensor_adam": ("algo.fused=false", "algo.parallel_update=false"),
    "in_loop_compiled": ("algo.compile=true",),
    "in_loop": (),  # the default config as it is (not run unless asked for)
}


def isolated(discrete: bool, modes: list[str], args: argparse.Namespace) -> dict[str, object]:
    """The isolated update (no loop around it): ours and plain, eager (and compiled), in interleaved chunks."""
    batches = make_batches(discrete)
    variants: dict[str, Callable[[TensorDict], object]] = {}
    warm: dict[str, dict[str, float]] = {}
    for mode in modes:
        compile = mode == "compile"
        variants[f"ours_{mode}"] = make_ours(discrete, compile)
        if not discrete and not compile:  # algo.parallel_update: the critics' half in a second thread
            variants["ours_eager_parallel"] = make_ours(discrete, False, parallel=True)
        if not compile or args.compile_plain:
            variants[f"plain_{mode}"] = plain_fn(PlainSAC(discrete), compile)
    for name, fn in variants.items():  # warm-up (includes the compile of compiled variants)
        first = timed(fn, batches, 1)
        second = timed(fn, batches, 1, start=1)  # compiles here for compiled variants
        rest = timed(fn, batches, args.warmup, start=2)
        warm[name] = {"first_call_s": round(first, 3), "second_call_s": round(second, 3),
                      "warmup_updates_s": round(rest, 3)}  # fmt: skip
    per_update: dict[str, list[float]] = {name: [] for name in variants}
    for _ in range(args.chunks):
        for name, fn in variants.items():
            per_update[name].append(timed(fn, batches, args.chunk_updates) / args.chunk_updates)
    med = {name: statistics.median(v) for name, v in per_update.items()}
    entry: dict[str, object] = {
        name: {"updates_per_s": round(1.0 / med[name], 1), "ms_per_update": round(1e3 * med[name], 2),
               "ms_per_update_chunks": [round(1e3 * x, 2) for x in per_update[name]], **warm[name]}
        for name in variants
    }  # fmt: skip
    for mode in modes:
        if f"plain_{mode}" in med:
            entry[f"ratio_time_ours_over_plain_{mode}"] = round(med[f"ours_{mode}"] / med[f"plain_{mode}"], 3)
    if "ours_eager_parallel" in med:
        entry["ratio_time_ours_parallel_over_plain_eager"] = round(med["ours_eager_parallel"] / med["plain_eager"], 3)
    if "compile" in modes:
        entry["ratio_time_ours_compile_over_plain_eager"] = round(med["ours_compile"] / med["plain_eager"], 3)
        entry["compile_warmup_s"] = {k: warm[k]["second_call_s"] for k in variants if k.endswith("_compile")}
    return entry


def _parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads (0: leave default)")
    parser.add_argument("--chunks", type=int, default=7)
    parser.add_argument("--chunk-updates", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=10, help="post-compile warm-up updates per variant")
    parser.add_argument("--no-compile", action="store_true", help="eager variants only")
    parser.add_argument("--compile-plain", action="store_true", help="also compile the plain reference (+~1 min)")
    parser.add_argument("--warm-cache", action="store_true", help="reuse the inductor cache (default: cold compile)")
    parser.add_argument("--out", type=Path, default=None, help="also write the JSON to this file")
    parser.add_argument("--in-loop-frames", type=int, default=4096, help="RL frames of the in-loop measurement")
    variants = ", ".join(IN_LOOP)
    parser.add_argument("--in-loop", default=",".join(list(IN_LOOP)[:-1]), help=f"in-loop variants (of {variants})")
    parser.add_argument("--in-loop-only", action="store_true", help="only the in-loop measurement")
    return parser.parse_args()


def main() -> None:
    args = _parse_args()
    if not args.warm_cache:  # time a cold compile, as a fresh training run pays it
        os.environ["TORCHINDUCTOR_CACHE_DIR"] = tempfile.mkdtemp(prefix="inductor_bench_")
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    warnings.filterwarnings("ignore")
    logging.getLogger("torchrl").setLevel(logging.WARNING)  # its INFO lines go to stdout: ONE JSON object there
    t_start = time.perf_counter()
    modes = ["eager"] if args.no_compile else ["eager", "compile"]
    result: dict[str, object] = {
        "benchmark": "learner_throughput",
        "commit": _git("rev-parse", "--short", "HEAD"),
        "dirty": bool(_git("status", "--porcelain", "--untracked-files=no")),
        "torch": torch.__version__, "torchrl": _version("torchrl"), "tensordict": _version("tensordict"),
        "python": platform.python_version(), "device": "cpu", "cpu": platform.processor() or platform.machine(),
        "threads": torch.get_num_threads(), "inductor_cache": "warm" if args.warm_cache else "cold",
        "config": {"batch": B, "obs_dim": OBS, "hidden": HIDDEN, "depth": DEPTH, "residual": True,
                   "twin_critics": True, "discrete_actions": N_ACT, "chunks": args.chunks,
                   "chunk_updates": args.chunk_updates, "in_loop_frames": args.in_loop_frames},
        "unit": "updates/s (median over interleaved chunks)",
    }  # fmt: skip
    for name in args.in_loop.split(","):
        if name and (name != "in_loop_compiled" or not args.no_compile):
            result[name] = in_loop(args.in_loop_frames, *IN_LOOP[name])
    for algo in () if args.in_loop_only else ("sac", "discrete_sac"):
        result[algo] = isolated(algo == "discrete_sac", modes, args)
    result["total_wall_s"] = round(time.perf_counter() - t_start, 1)
    text = json.dumps(result, indent=1)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")


def _git(*cmd: str) -> str:
    try:
        return subprocess.run(["git", *cmd], capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def _version(pkg: str) -> str:
    try:
        return __import__(pkg).__version__
    except ImportError:
        return "missing"


if __name__ == "__main__":
    sys.exit(main())
