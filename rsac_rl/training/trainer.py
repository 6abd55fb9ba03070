"""``rsac-train``: the Hydra entry point composing the R-SAC training graph (the paper's §3).

Read top to bottom::

    FieldEnv (+ InitTracker, RewardSum) --> actor / twin critics (residual-like) --> SACLoss | DiscreteSACLoss
    expert demos (collected or loaded) --> BC pre-training of the actor + MC pre-training of the critics
    Collector(actor) --> replay buffer (MultiStepTransform(n), prioritized) --+--> learner batch
    expert demos --> demo buffer (same n-step transform) ---- expert_ratio --+     (+ BC term)
    --> Updater (loss, Adam, grad clip, SoftUpdate) --> td_error --> priorities
    --> logger (train/*, eval/*, time/*) · checkpoints/{last,best}.pt · eval.json · plots/path_*.png

SAC, R-SAC and every ablation are this one code path; they differ only by config keys
(``model.residual``, ``algo.expert_pretrain``, ``algo.n_step``, ``algo.prioritized``).

The baselines DQN and D3QN (``algo=dqn`` / ``algo=d3qn``, discrete headings) share the same graph with the
agent swapped (:func:`make_dqn_agent`): the collector runs ``TensorDictSequential(qnet, EGreedyModule)``
(epsilon annealed by ``algo.eps_*``), the learner is ``DQNLoss`` (double-DQN target for D3QN) with its
Soft/HardUpdate, priorities are ``|TD error|``, and the greedy Q-value actor is what is checkpointed and
evaluated. Expert pre-training (optional, off by default) is DQfD's large-margin + MC regression, and there
is no BC term.
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict
from torchrl.collectors import Collector
from torchrl.envs import Compose, InitTracker, RewardSum, TransformedEnv
from tqdm.auto import tqdm

from rsac_rl.algorithms import (
    Updater,
    dqn_priority,
    make_discrete_sac_loss,
    make_dqn_exploration,
    make_dqn_loss,
    make_dqn_optimizer,
    make_optimizer,
    make_sac_loss,
    pretrain_qnet,
)
from rsac_rl.algorithms.pretrain import ExpertRegularizedLoss, pretrain_actor, pretrain_critic, with_expert_flag
from rsac_rl.configs import (
    DQN_ALGOS,
    ConfigError,
    conf_dir,
    env_kwargs,
    eval_env_config,
    eval_env_record,
    layout_seed_overlap,
    to_plain,
    validate,
)
from rsac_rl.data.expert_dataset import collect_expert_data, load_dataset, mc_returns
from rsac_rl.data.replay import anneal_beta, make_replay_buffer
from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.checkpoint import atomic_save
from rsac_rl.evaluation.evaluate import evaluate, rollout, write_eval_json
from rsac_rl.models.builders import (
    make_discrete_actor,
    make_discrete_critic,
    make_qnet,
    make_sac_actor,
    make_sac_critic,
)
from rsac_rl.models.policy import policy_meta
from rsac_rl.training.state import load_state, rng_state, save_state, set_rng_state, truncate_csv_logs, truncate_history

log = logging.getLogger(__name__)

#: The entries a learner batch needs (online and expert rows are concatenated on these).
LOSS_KEYS = (
    "observation",
    "action",
    ("next", "observation"),
    ("next", "reward"),
    ("next", "done"),
    ("next", "terminated"),
    ("next", "truncated"),
)


def make_env(cfg: DictConfig, num_envs: int, seed: int) -> TransformedEnv:
    """The training env: ``FieldEnv`` with ``InitTracker`` and ``RewardSum`` (``episode_reward``)."""
    base = FieldEnv(**env_kwargs(cfg.env, num_envs=num_envs, seed=seed))
    return TransformedEnv(base, Compose(InitTracker(), RewardSum()))


def make_agent(cfg: DictConfig, base: FieldEnv) -> tuple[Any, Any, Any]:
    """Actor, loss (SAC or discrete SAC on residual-like / plain nets) and its SoftUpdate."""
    m, a = cfg.model, cfg.algo
    spec = base.action_spec_unbatched
    net = dict(hidden=int(m.hidden), depth=int(m.depth), residual=bool(m.residual))
    common = dict(tau=float(a.target_update), alpha_init=float(a.alpha_init))
    if base.action_mode == "continuous":
        actor = make_sac_actor(base.obs_dim, spec, **net)
        critic = make_sac_critic(base.obs_dim, spec, **net)
        te = a.target_entropy if a.target_entropy == "auto" else float(a.target_entropy)
        loss, target = make_sac_loss(actor, critic, spec, float(a.gamma), target_entropy=te, **common)
    else:
        actor = make_discrete_actor(base.obs_dim, spec, **net)
        critic = make_discrete_critic(base.obs_dim, spec, **net)
        loss, target = make_discrete_sac_loss(
            actor,
            critic,
            spec,
            float(a.gamma),
            target_entropy_weight=float(a.target_entropy_weight),
            **common,
        )
    return actor, loss, target


def make_dqn_agent(cfg: DictConfig, base: FieldEnv) -> tuple[Any, Any, Any, Any, Any]:
    """DQN / D3QN: greedy Q-actor, ``DQNLoss`` and target updater, and the epsilon-greedy behaviour policy.

    Returns ``(qnet, loss, target_updater, explore, egreedy)``; ``explore`` goes to the collector and
    ``egreedy.step(frames)`` anneals epsilon.
    """
    m, a = cfg.model, cfg.algo
    if base.action_mode != "discrete":
        raise ConfigError(f"algo.name={a.name} needs env.action=discrete, got {base.action_mode!r}")
    spec = base.action_spec_unbatched
    qnet = make_qnet(base.obs_dim, spec, int(m.hidden), int(m.depth), bool(m.residual), dueling=bool(a.dueling))
    hard = a.get("hard_update_interval")
    loss, target = make_dqn_loss(
        qnet,
        float(a.gamma),
        double=bool(a.double),
        tau=float(a.target_update),
        hard_update_interval=None if hard is None else int(hard),
        loss_function=str(a.get("loss_function", "l2")),
    )
    explore, egreedy = make_dqn_exploration(
        qnet, spec, float(a.eps_init), float(a.eps_end), int(a.eps_annealing_frames)
    )
    return qnet, loss, target, explore, egreedy


def expert_demos(cfg: DictConfig, base: FieldEnv, behaviour: Any | None = None, seed_offset: int = 1000) -> TensorDict:
    """Load ``expert.dataset`` or collect demonstrations for this env config. Returns ``[N, T]``.

    With ``behaviour`` (a DAgger round), that policy acts and the expert labels; the dataset file is not used.
    """
    if cfg.expert.dataset and behaviour is None:
        return load_dataset(cfg.expert.dataset, obs_dim=base.obs_dim, action=base.action_mode).to_tensordict()
    return collect_expert_data(
        env_kwargs(cfg.env),
        frames=int(cfg.expert.frames),
        num_envs=int(cfg.expert.episodes),
        clearance=float(cfg.expert.clearance),
        noise=float(cfg.expert.noise),
        random_starts=bool(cfg.expert.random_starts),
        seed=int(cfg.seed) + seed_offset,
        behaviour=behaviour,
    )


class RunLogger:
    """TorchRL logger (csv/tensorboard/...) in the run dir, plus an in-memory copy for plots and tests."""

    def __init__(self, backend: str, run_dir: Path) -> None:
        from torchrl.record.loggers import get_logger

        self.logger = (
            get_logger(backend, logger_name=str(run_dir / "logs"), experiment_name="train") if backend else None
        )
        self.history: dict[str, list[tuple[int, float]]] = {}

    def log(self, metrics: dict[str, float], step: int) -> None:
        for k, v in metrics.items():
            v = float(v)
            self.history.setdefault(k, []).append((step, v))
            if self.logger is not None:
                self.logger.log_scalar(k, v, step=step)


def _sample(rb: Any, demo_rb: Any | None, n_online: int, n_demo: int) -> tuple[TensorDict, TensorDict | None]:
    """One learner batch: ``n_online`` replay rows (with PER index/weights) + ``n_demo`` expert rows."""
    parts, online = [], None
    if n_online:
        online = rb.sample(n_online)
        keys = [*LOSS_KEYS, *(k for k in ("steps_to_next_obs", "priority_weight") if k in online.keys())]
        parts.append(with_expert_flag(online.select(*keys), False))
    if n_demo and demo_rb is not None:
        demo = demo_rb.sample(n_demo)
        keys = [*LOSS_KEYS, "expert_action", *(k for k in ("steps_to_next_obs",) if k in demo.keys())]
        demo = with_expert_flag(demo.select(*keys), True)
        if online is not None and "priority_weight" in online.keys():
            demo.set("priority_weight", torch.ones(demo.batch_size))
        parts.append(demo)
    return torch.cat(parts, 0), online


def train(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Train one config in ``run_dir``; returns the ``eval.json`` content."""
    t_start = time.perf_counter()
    if cfg.get("threads"):
        torch.set_num_threads(int(cfg.threads))
    seed_everything(int(cfg.seed))
    a, c = cfg.algo, cfg.collector
    env = make_env(cfg, int(c.num_envs), int(cfg.seed))
    base: FieldEnv = env.base_env
    dqn = str(a.name) in DQN_ALGOS
    egreedy = None
    if dqn:  # greedy Q-actor (evaluated, checkpointed) + epsilon-greedy behaviour policy (collector)
        actor, core_loss, target_updater, behaviour, egreedy = make_dqn_agent(cfg, base)
    else:
        actor, core_loss, target_updater = make_agent(cfg, base)
        behaviour = actor
    continuous = base.action_mode == "continuous"
    resumed = load_state(run_dir) if cfg.get("resume", True) else None
    if resumed is not None:  # drop what the logger wrote after the last checkpoint: curves continue seamlessly
        truncate_csv_logs(run_dir / "logs", int(resumed["frames"]))
    logger = RunLogger(str(cfg.logger.backend or ""), run_dir)
    (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
    meta = policy_meta(
        base.obs_dim,
        base.action_mode,
        base.num_headings,
        to_plain(cfg.model),
        algo=str(a.name),
        dueling=bool(a.get("dueling", False)),
    )
    resolved_cfg = OmegaConf.to_container(cfg, resolve=True)

    def policy_record(frames: int) -> dict[str, Any]:
        """What every saved policy holds (``rsac-eval checkpoint=...`` and
        :func:`~rsac_rl.evaluation.checkpoint.load_policy` read it): the actor, the losses' networks, the frame count and the resolved config."""
        return {
            "policy_meta": meta,
            "actor": actor.state_dict(),
            "loss": core_loss.state_dict(),
            "frames": frames,
            "cfg": resolved_cfg,
        }

    # ---- offline expert experience (§3.2)
    demos = None
    demo_file = run_dir / "checkpoints" / "demos.pt"
    if resumed is not None and demo_file.is_file():
        demos = torch.load(demo_file, weights_only=False)
    elif a.expert_pretrain or float(a.expert_ratio) > 0:
        t0 = time.perf_counter()
        demos = expert_demos(cfg, base)
        atomic_save(demos, demo_file)  # a resumed run reuses them
        logger.log({"time/expert_collect_s": time.perf_counter() - t0, "expert/frames": demos.numel()}, 0)
    if resumed is not None:
        pass  # pre-trained weights come back with the rest of the state below
    elif dqn and a.expert_pretrain and demos is not None and int(a.pretrain_steps) > 0:
        t0 = time.perf_counter()
        flat = demos.reshape(-1)
        g = mc_returns(demos, float(a.gamma)).reshape(-1)
        keep = demos["episode_complete"].reshape(-1)
        steps, bs, lr = int(a.pretrain_steps), int(a.batch_size), float(a.lr)
        ql = pretrain_qnet(core_loss, flat, g, keep, steps, bs, lr, float(a.margin), seed=int(cfg.seed))
        target_updater.init_()  # the target network starts as a copy of the pre-trained one
        logger.log({"pretrain/q_loss": ql[-1], "time/pretrain_s": time.perf_counter() - t0}, 0)
    elif a.expert_pretrain and demos is not None and int(a.pretrain_steps) > 0:
        t0 = time.perf_counter()
        flat = demos.reshape(-1)
        steps, bs = int(a.pretrain_steps), int(a.get("pretrain_batch_size") or a.batch_size)
        lr = float(a.get("pretrain_lr") or a.lr)
        sup = dict(continuous=continuous, cosine=bool(a.get("pretrain_cosine", False)))
        bc = pretrain_actor(core_loss, flat, steps, bs, lr, seed=int(cfg.seed), **sup)
        rounds = int(cfg.expert.get("dagger_rounds", 0) or 0)
        dsteps = int(cfg.expert.get("dagger_steps") or steps)
        for r in range(rounds):  # DAgger: the expert labels the states the pre-trained actor visits
            extra = expert_demos(cfg, base, behaviour=actor, seed_offset=2000 + r)
            demos = torch.cat([demos, extra], 0)
            flat = demos.reshape(-1)
            bc = pretrain_actor(core_loss, flat, dsteps, bs, lr, seed=int(cfg.seed) + r + 1, **sup)
            logger.log({f"pretrain/dagger_{r}_bc_loss": bc[-1], "expert/frames": demos.numel()}, 0)
        if rounds:
            atomic_save(demos, demo_file)
        g = mc_returns(demos, float(a.gamma)).reshape(-1)
        keep = demos["episode_complete"].reshape(-1)
        qc = pretrain_critic(core_loss, flat[keep], g[keep], steps, bs, lr, seed=int(cfg.seed), **sup)
        target_updater.init_()  # target critics start as copies of the pre-trained critics
        atomic_save(policy_record(0), run_dir / "checkpoints" / "pretrained.pt")  # the policy before RL
        logger.log(
            {
                "pretrain/bc_loss": bc[-1],
                "pretrain/critic_loss": qc[-1],
                "time/pretrain_s": time.perf_counter() - t0,
            },
            0,
        )

    # ---- learner
    if dqn:  # DQNLoss' one term; demo rows (expert_ratio > 0) are plain TD rows, no BC term
        loss: Any = core_loss
        optimizer = make_dqn_optimizer(core_loss, float(a.lr))
        keys = ["loss"]
    else:
        loss = ExpertRegularizedLoss(core_loss, float(a.bc_weight) if demos is not None else 0.0, continuous)
        optimizer = make_optimizer(core_loss, float(a.lr))
        keys = ["loss_actor", "loss_qvalue", "loss_alpha"] + (["loss_bc"] if loss.bc_weight > 0 else [])
    grad_clip = None if a.grad_clip is None else float(a.grad_clip)
    updater = Updater(
        loss,
        optimizer,
        target_updater,
        loss_keys=keys,
        max_grad_norm=grad_clip,
        td_error_fn=dqn_priority if dqn else None,
    )

    # ---- data path: collector -> n-step -> (prioritized) replay; expert demos in their own buffer
    n_envs = int(c.num_envs)
    rb = make_replay_buffer(
        int(a.buffer_size),
        int(a.batch_size),
        int(a.n_step),
        float(a.gamma),
        bool(a.prioritized),
        float(a.alpha),
        float(a.beta),
        num_envs=n_envs,
    )
    demo_rb = None
    if demos is not None and float(a.expert_ratio) > 0:
        demo_rb = make_replay_buffer(
            demos.numel(), int(a.batch_size), int(a.n_step), float(a.gamma), False, num_envs=demos.shape[0]
        )
        demo_rb.extend(demos.select(*LOSS_KEYS, "expert_action"))
    n_demo = int(round(int(a.batch_size) * float(a.expert_ratio))) if demo_rb is not None else 0
    n_online = int(a.batch_size) - n_demo

    total = int(c.total_frames)
    frames, it, t_learn, elapsed0 = 0, 0, 0.0, 0.0
    best: tuple[float, float] | None = None
    if resumed is not None:
        core_loss.load_state_dict(resumed["loss"])
        optimizer.load_state_dict(resumed["optimizer"])
        rb.load_state_dict(resumed["replay"])
        if egreedy is not None and "exploration" in resumed:
            egreedy.load_state_dict(resumed["exploration"])
        frames, it, t_learn, elapsed0 = (
            resumed["frames"],
            resumed["iteration"],
            resumed["learn_s"],
            resumed["elapsed_s"],
        )
        best = tuple(resumed["best"]) if resumed["best"] is not None else None
        logger.history = truncate_history(resumed["history"], frames)
        set_rng_state(resumed["rng"], base.rng)
        log.info("resumed from %s at frame %d (iteration %d)", run_dir / "checkpoints", frames, it)
    eval_target = to_plain(cfg.env.target)
    eval_kw = env_kwargs(cfg.env)

    def checkpoint(best: tuple[float, float] | None) -> tuple[float, float]:
        """Quick deterministic eval, then checkpoints/last.pt and (if it improved) best.pt."""
        score = _quick_eval(actor, eval_kw, eval_target, int(cfg.seed))
        logger.log({f"eval/{k}": v for k, v in score.items()}, frames)
        state = policy_record(frames)
        if egreedy is not None:
            state["exploration"] = egreedy.state_dict()  # current epsilon
        atomic_save(state, run_dir / "checkpoints" / "last.pt")
        key = (score["success"], -score["path_length"])
        if best is None or key > best:
            atomic_save(state, run_dir / "checkpoints" / "best.pt")
            best = key
        # everything a resumed run needs (written last: a kill before this line resumes from the previous one)
        save_state(
            run_dir,
            {
                **state,
                "optimizer": optimizer.state_dict(),
                "replay": rb.state_dict(),
                "iteration": it,
                "learn_s": t_learn,
                "elapsed_s": elapsed0 + time.perf_counter() - t_start,
                "best": best,
                "history": logger.history,
                "rng": rng_state(base.rng),
            },
        )
        return best

    if resumed is None:
        best = checkpoint(None)  # the pre-trained (or initial) policy
    if total - frames > 0:
        collector = Collector(
            env,
            behaviour,
            frames_per_batch=int(c.frames_per_batch),
            total_frames=total - frames,
            init_random_frames=max(0, int(c.init_random_frames) - frames),
            device=cfg.device,
            storing_device="cpu",
        )
        collector.set_seed(int(cfg.seed) + frames)
        pbar = tqdm(total=total, initial=frames, desc="train", unit="frame")
        for data in collector:
            it += 1
            frames += data.numel()
            pbar.update(data.numel())
            rb.extend(data)
            done = data["next", "done"].squeeze(-1)
            metrics: dict[str, float] = {}
            if done.any():
                metrics["train/episode_reward"] = float(data["next", "episode_reward"].squeeze(-1)[done].mean())
                metrics["train/success_rate"] = float(data["next", "success"].squeeze(-1)[done].float().mean())
                metrics["train/collision_rate"] = float(data["next", "collision"].squeeze(-1)[done].float().mean())
            n_updates = int(data.numel() * float(a.utd_ratio)) if frames >= int(c.init_random_frames) else 0
            t0 = time.perf_counter()
            outs = []
            for _ in range(n_updates):
                if len(rb) < n_online:
                    break
                batch, online = _sample(rb, demo_rb, n_online, n_demo)
                outs.append(updater(batch))
                if a.prioritized and online is not None:
                    err = batch.get("td_error")[:n_online].detach()
                    # DQNLoss writes (Q - y)**2 [B, 1]; priorities are |Q - y| [B] as for SAC
                    online.set("td_error", dqn_priority(err) if dqn else err)
                    rb.update_tensordict_priority(online)
            t_learn += time.perf_counter() - t0
            if egreedy is not None:
                egreedy.step(data.numel())
                metrics["train/eps"] = float(egreedy.eps)
            anneal_beta(rb, frames / total)
            collector.update_policy_weights_()
            if outs:
                stacked = torch.stack(outs).float().mean()
                for k, v in stacked.items():
                    name = k if isinstance(k, str) else "/".join(k)
                    metrics[f"train/{name}"] = float(v)
            metrics["time/learn_s"] = t_learn
            metrics["time/elapsed_s"] = elapsed0 + time.perf_counter() - t_start
            if it % int(cfg.logger.log_interval) == 0:
                logger.log(metrics, frames)
            if it % int(cfg.checkpoint_interval) == 0 or frames >= total:
                best = checkpoint(best)
        pbar.close()
        collector.shutdown()
    train_wall = elapsed0 + time.perf_counter() - t_start
    if cfg.eval.get("use_best", False):
        actor.load_state_dict(torch.load(run_dir / "checkpoints" / "best.pt", weights_only=False)["actor"])

    # ---- evaluation with the project's evaluator (on the env with the eval.env overrides, e.g. held-out fields)
    final_kw = env_kwargs(eval_env_config(cfg))
    result = evaluate(
        actor,
        final_kw,
        targets=to_plain(cfg.eval.targets),
        episodes=int(cfg.eval.episodes),
        start=to_plain(cfg.eval.get("start")),
        random_episodes=cfg.eval.get("random_episodes"),
        seed=int(cfg.seed) + 7,
        deterministic=bool(cfg.eval.deterministic),
        max_steps=cfg.eval.max_steps,
        keep_rollouts=bool(cfg.eval.plots),
    )
    for row in result["targets"].values():
        logger.log({f"eval/final_{k}": v for k, v in row.items() if isinstance(v, int | float)}, frames)
    out = write_eval_json(
        result,
        run_dir / "eval.json",
        train_wall_s=round(train_wall, 2),
        env_frames=frames,
        algo=str(a.name),
        **eval_env_record(cfg, cfg.env),
    )
    if cfg.eval.plots:
        from rsac_rl.analysis.figures import plot_paths

        plot_paths(result["rollouts"], run_dir / "plots", FieldEnv(**{**final_kw, "num_envs": 1}))
        # the evaluated episodes (positions, obstacles, outcomes) for reports and notebooks
        torch.save({k: v.to_dict() for k, v in result["rollouts"].items()}, run_dir / "rollouts.pt")
    (run_dir / "curves.json").write_text(json.dumps(logger.history))
    return out


def seed_everything(seed: int) -> None:
    """Seed torch, numpy (TorchRL's prioritized sampler draws from numpy) and ``random``."""
    import random

    import numpy as np

    torch.manual_seed(seed)
    np.random.seed(seed % 2**32)
    random.seed(seed)


def _quick_eval(actor: Any, kw: dict[str, Any], target: Any, seed: int) -> dict[str, float]:
    """One deterministic episode at the training target (random targets: 16 episodes): for best.pt."""
    n = 16 if isinstance(target, str) else 1
    env = FieldEnv(**{**kw, "num_envs": n, "seed": seed + 99})
    res = rollout(env, actor, deterministic=True)
    s = res["success"].float().mean()
    pl = res["path_length"][res["success"]].mean() if res["success"].any() else torch.tensor(math.inf)
    return {"success": float(s), "path_length": float(pl)}


def check_eval_env(cfg: DictConfig, train_env: FieldEnv) -> None:
    """Build the evaluation env (``eval.env`` overrides) once; it must give the policy the same observation
    size and action mode as ``train_env``. Raises ConfigError / ValueError. Warns when random fields overlap."""
    ev = eval_env_config(cfg)
    probe = FieldEnv(**env_kwargs(ev, num_envs=1))
    if (probe.obs_dim, probe.action_mode) != (train_env.obs_dim, train_env.action_mode):
        raise ConfigError(
            f"eval.env gives observations of size {probe.obs_dim} / {probe.action_mode!r} actions, the policy "
            f"is trained on {train_env.obs_dim} / {train_env.action_mode!r} (keep lidar_rays and action)"
        )
    overlap = layout_seed_overlap(cfg.env, ev)
    if overlap is not None and cfg.eval.get("env"):
        log.warning("evaluation fields %s overlap the training fields: not a held-out evaluation", list(overlap))


def main() -> None:
    """Console script ``rsac-train`` (Hydra app over ``conf/``; ``-m`` for multirun sweeps)."""
    import hydra
    from hydra.core.hydra_config import HydraConfig

    @hydra.main(version_base="1.3", config_path=str(conf_dir()), config_name="config")
    def _run(cfg: DictConfig) -> None:
        run_dir = Path(HydraConfig.get().runtime.output_dir)
        try:
            validate(cfg)
            train_env = FieldEnv(**env_kwargs(cfg.env, num_envs=1))  # geometry and layout errors before any work
            check_eval_env(cfg, train_env)
            if cfg.expert.dataset:
                load_dataset(
                    cfg.expert.dataset,
                    obs_dim=FieldEnv(**env_kwargs(cfg.env)).obs_dim,
                    action=str(cfg.env.action),
                )
        except (ConfigError, ValueError) as e:
            log.error("%s", e)
            sys.exit(2)
        out = train(cfg, run_dir)
        for key, row in out["targets"].items():
            log.info(
                "eval %s: success %.2f, path %.1f, optimal %.1f, ratio %s, spl %s",
                key,
                row["success_rate"],
                row["mean_path_length"] or float("nan"),
                row["optimal_path_length"] or float("nan"),
                row["optimality_ratio"],
                row["spl"],
            )
        log.info("train_wall_s %.1f, env_frames %d -> %s", out["train_wall_s"], out["env_frames"], run_dir)

    _run()


if __name__ == "__main__":
    main()
