"""The Trainer: one training run of any algorithm, in explicit phases (the paper's §3 as a pipeline).

Read top to bottom::

    expert_data()   expert demos (collected by the exact planner's expert, or loaded)        -> demos.pt
    pretrain()      Algorithm.pretrain: BC (+ DAgger) and MC critics / DQfD margin         -> pretrained.pt
    learn()         Collector(behaviour, shielded with algo.shield) -> replay (n-step, prioritized)
                    + expert rows -> MixedBatches
                    -> Updater (loss, Adam, clipping, target update) -> priorities         -> last/best/state.pt
    final_eval()    the project's evaluator on the eval env                 -> eval.json, plots/, rollouts.pt

SAC, R-SAC, every ablation and the DQN / D3QN baselines are this one code path; what differs is the
:class:`~rsac_rl.algorithms.Algorithm` that ``algo.name`` selects and config keys. The counters live in
one :class:`~rsac_rl.training.state.TrainState`; ``checkpoints/state.pt`` holds them with the networks,
optimizer, replay and RNG states and where every robot is (:mod:`~rsac_rl.training.rollout_state`), and a re-run
in the same run dir resumes from it, bit for bit (``rsac-train`` returns a run
that finished with the same config and code without building a Trainer: :mod:`rsac_rl.training.reuse`).
"""

from __future__ import annotations

import json
import logging
import time
import warnings
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.collectors import Collector
from torchrl.envs import Compose, InitTracker, RewardSum, TransformedEnv

from rsac_rl.algorithms import make_algorithm
from rsac_rl.configs import demo_env_kwargs, env_kwargs, eval_env_config, expert_options, to_plain
from rsac_rl.data.batches import LABEL_KEYS, LOSS_KEYS, MixedBatches
from rsac_rl.data.expert_dataset import collect_expert_data, load_dataset
from rsac_rl.data.replay import anneal_beta, make_replay_buffer
from rsac_rl.envs import FieldEnv
from rsac_rl.evaluation.checkpoint import atomic_save, load_policy
from rsac_rl.evaluation.env_record import eval_env_record
from rsac_rl.evaluation.evaluate import evaluate, write_eval_json
from rsac_rl.progress import progress_bar
from rsac_rl.threads import set_threads
from rsac_rl.training import shared_pretraining as shared
from rsac_rl.training.checkpointing import Checkpointing
from rsac_rl.training.logger import RunLogger, episode_metrics, shield_metrics
from rsac_rl.training.online_labels import OnlineExpertLabels
from rsac_rl.training.state import (
    TrainState,
    load_state,
    rng_state,
    seed_everything,
    set_rng_state,
    truncate_csv_logs,
)

log = logging.getLogger(__name__)

__all__ = ["Trainer", "make_env"]

# Known noise, filtered by message and module: TorchRL 0.14.1's PrioritizedSampler (``mark_update`` when the
# replay is extended, ``update_priority`` when the learner writes priorities) hands a torch index to
# ``np.ravel_multi_index`` for our ``ndim=2`` storage; numpy 2 asks ``Tensor.__array__`` for ``copy=False``,
# which torch's does not take, and warns once per process before it falls back to a copy (same numbers)
warnings.filterwarnings(
    "ignore",
    message=r"__array__ implementation doesn't accept a copy keyword",
    category=DeprecationWarning,
    module=r"torchrl\.data\.replay_buffers\.samplers\.prioritized",
)


def make_env(env_cfg: DictConfig, num_envs: int, seed: int, device: str = "cpu") -> TransformedEnv:
    """The training env: ``FieldEnv`` with ``InitTracker`` and ``RewardSum`` (``episode_reward``)."""
    base = FieldEnv(**env_kwargs(env_cfg, num_envs=num_envs, seed=seed, device=device))
    return TransformedEnv(base, Compose(InitTracker(), RewardSum()))


def model_for(model: DictConfig, env: FieldEnv) -> DictConfig:
    """``model`` with ``model.target_bearing`` resolved for ``env``'s observation: ``bearing_at``, where its
    vector to the target starts (:class:`~rsac_rl.models.residual.ResidualMLP`)."""
    if not model.get("target_bearing", False):
        return model
    return OmegaConf.create({**OmegaConf.to_container(model, resolve=True), "bearing_at": env.robot.target_at})


class Trainer(Checkpointing):
    """Trains one config in ``run_dir`` (:meth:`run` returns the ``eval.json`` content).

    Args:
        cfg: the composed, validated config (``conf/config.yaml``; see :mod:`rsac_rl.configs`).
        run_dir: where checkpoints, logs, ``eval.json``, plots and ``rollouts.pt`` go. A ``state.pt`` there
            (and ``resume: true``) continues the run where it stopped.

    Attributes: ``env`` (the TransformedEnv the collector steps, ``[collector.num_envs]`` robots), ``algo``
    (the :class:`~rsac_rl.algorithms.Algorithm`), ``state`` (:class:`TrainState`), ``logger``
    (:class:`RunLogger`), ``demos`` (expert demos ``[N, T]`` or None).
    """

    def __init__(self, cfg: DictConfig, run_dir: str | Path) -> None:
        self.t_start = time.perf_counter()
        if cfg.threads:
            set_threads(cfg.threads)  # the process's decision: the envs' thread rule keeps it (rsac_rl.threads)
        seed_everything(cfg.seed)
        self.cfg, self.run_dir = cfg, Path(run_dir)
        self.env = make_env(cfg.env, cfg.collector.num_envs, cfg.seed, cfg.device)
        base: FieldEnv = self.env.base_env
        self.base = base
        self.algo = make_algorithm(cfg.algo, model_for(cfg.model, base), base.obs_dim, base.action_spec_unbatched,
                                   base.num_headings)  # fmt: skip
        self.algo.to(cfg.device)
        self.resumed = load_state(self.run_dir) if cfg.resume else None
        if self.resumed is not None:  # drop what the logger wrote after the last checkpoint
            truncate_csv_logs(self.run_dir / "logs", int(self.resumed["frames"]))
        self.logger = RunLogger(cfg.logger.backend or "", self.run_dir)
        self.ckpt_dir = self.run_dir / "checkpoints"
        self.ckpt_dir.mkdir(parents=True, exist_ok=True)
        self.resolved_cfg = OmegaConf.to_container(cfg, resolve=True)
        self.state = TrainState()
        self.demos: TensorDictBase | None = None
        self.phase_metrics: list[dict[str, float]] = []  # what phase 1 logged besides its time
        self.collector: Collector | None = None  # while learn() runs: its rollout state goes into state.pt

    # ------------------------------------------------------------------------------------------ phases
    def run(self) -> dict[str, Any]:
        """All phases in order; returns the ``eval.json`` content."""
        if not self.borrow_pretraining():
            self.expert_data()
            self.pretrain()
        self.learn()
        return self.final_eval()

    def expert_data(self) -> None:
        """Phase 1: the offline expert experience (§3.2): reloaded on resume, else collected or loaded."""
        a = self.cfg.algo
        demo_file = self.ckpt_dir / "demos.pt"
        if self.resumed is not None and demo_file.is_file():
            self.demos = torch.load(demo_file, weights_only=False)
        elif a.expert_pretrain or a.expert_ratio > 0:
            t0 = time.perf_counter()
            shared.forget_pretraining(self.run_dir)  # an earlier pre-training in this run dir is no source any more
            self.demos = self.collect_demos()
            atomic_save(self.demos, demo_file)  # a resumed run reuses them
            self.phase_metrics = [{"expert/frames": self.demos.numel()}]
            self.logger.log({"time/expert_collect_s": time.perf_counter() - t0, **self.phase_metrics[0]}, 0)

    def collect_demos(self, behaviour: Any | None = None, seed_offset: int = 1000) -> TensorDictBase:
        """Load ``expert.dataset`` or collect demonstrations for this env config. Returns ``[N, T]``.

        With ``behaviour`` (a DAgger round), that policy acts and the expert labels; the dataset file is not used.
        """
        e = self.cfg.expert
        if e.dataset and behaviour is None:
            return load_dataset(e.dataset, obs_dim=self.base.obs_dim, action=self.base.action_mode).to_tensordict()
        return collect_expert_data(
            demo_env_kwargs(self.cfg.env, e),
            frames=e.frames,
            num_envs=e.num_envs,
            clearance=e.clearance,
            noise=e.noise,
            random_starts=e.random_starts,
            seed=self.cfg.seed + seed_offset,
            behaviour=behaviour,
            kind=e.kind,
            **expert_options(e),
        )

    def pretrain(self) -> None:
        """Phase 2: supervised pre-training on the demos (skipped on resume: the weights come back with the
        rest of the state); writes ``checkpoints/pretrained.pt`` (the policy before RL)."""
        a, e = self.cfg.algo, self.cfg.expert
        if self.resumed is not None or not a.expert_pretrain or self.demos is None or a.pretrain_steps <= 0:
            return
        t0 = time.perf_counter()

        def relabel(actor: Any, r: int) -> TensorDictBase:
            return self.collect_demos(behaviour=actor, seed_offset=2000 + r)

        rounds = e.dagger_rounds
        self.demos, logs = self.algo.pretrain(self.demos, self.cfg.seed, relabel, rounds, e.dagger_steps or 0)
        for metrics in logs[:-1]:
            self.logger.log(metrics, 0)
        if rounds and len(logs) > 1:
            atomic_save(self.demos, self.ckpt_dir / "demos.pt")
        atomic_save(self.policy_record(0), self.ckpt_dir / "pretrained.pt")
        self.logger.log({**logs[-1], "time/pretrain_s": time.perf_counter() - t0}, 0)
        if shared.shares_pretraining(self.cfg):  # a source for runs that differ only in the RL phase
            shared.lend_pretraining(self.run_dir, self.cfg, [*self.phase_metrics, *logs], rng_state(self.base.rng))

    def borrow_pretraining(self) -> bool:
        """Phases 1-2 from a run below ``reuse_runs`` with the same pre-training config and code
        (:mod:`~rsac_rl.training.shared_pretraining`): its demos, pre-trained networks and RNG states, the
        metrics it logged. False (nothing done) when there is none or this run resumes."""
        t0 = time.perf_counter()
        lent = None if self.resumed is not None else shared.borrow_pretraining(self.cfg, self.run_dir)
        if lent is None:
            return False
        self.demos = lent.demos
        self.algo.loss.load_state_dict(lent.record["loss"])
        self.algo.load_extra_state(lent.record)
        atomic_save({**lent.record, "cfg": self.resolved_cfg}, self.ckpt_dir / "pretrained.pt")
        set_rng_state(lent.rng, self.base.rng)
        first, *rest, last = lent.metrics
        self.logger.log({"time/expert_collect_s": time.perf_counter() - t0, **first}, 0)
        for metrics in rest:
            self.logger.log(metrics, 0)
        self.logger.log({**last, "time/pretrain_s": time.perf_counter() - t0}, 0)
        return True

    def learn(self) -> None:
        """Phase 3: the RL learner loop (collector -> replay -> updates), checkpointing as it goes."""
        self._build_learner()
        if self.resumed is not None:
            self._restore(self.resumed)
        else:
            self.checkpoint()  # the pre-trained (or initial) policy
        c, total = self.cfg.collector, self.cfg.collector.total_frames
        if total - self.state.frames <= 0:
            return
        policy, init_random = self._collection_policy()
        collector = Collector(
            self.env,
            policy,
            frames_per_batch=c.frames_per_batch,
            total_frames=total - self.state.frames,
            init_random_frames=init_random,
            device=self.cfg.device,
            storing_device="cpu",
        )
        collector.set_seed(self.cfg.seed + self.state.frames)
        if self.resumed is not None:
            self._continue_episodes(self.resumed, collector)
        self.collector = collector
        pbar = progress_bar(total=total, initial=self.state.frames, desc="train", unit="frame", leave=True)
        batches = iter(collector)
        try:
            while True:
                t0 = time.perf_counter()
                data = next(batches, None)
                self.state.collect_s += time.perf_counter() - t0
                if data is None:
                    break
                self._learner_iteration(data)
                pbar.update(data.numel())
                collector.update_policy_weights_()
        finally:
            self.collector = None
            pbar.close()
            collector.shutdown()
            self.updater.close()  # algo.parallel_update's worker thread

    def final_eval(self) -> dict[str, Any]:
        """Phase 4: the evaluator on the eval env (``eval.env`` overrides); writes eval.json, plots, rollouts
        (and, with ``eval.pretrained``, eval_pretrained.json: the same evaluation of the policy before RL)."""
        cfg, ev = self.cfg, self.cfg.eval
        train_wall = self.state.elapsed_s + time.perf_counter() - self.t_start
        if ev.use_best:
            best = torch.load(self.ckpt_dir / "best.pt", weights_only=False)["actor"]
            self.algo.actor.load_state_dict(best)
        result = self._evaluate(self.algo.actor, keep_rollouts=ev.plots)
        for row in result["targets"].values():
            metrics = {f"eval/final_{k}": v for k, v in row.items() if isinstance(v, int | float)}
            self.logger.log(metrics, self.state.frames)
        from rsac_rl.safety import safety_record

        record = {"env_frames": self.state.frames, "algo": self.algo.name, **safety_record(ev)}
        record |= eval_env_record(cfg, cfg.env)
        out = write_eval_json(result, self.run_dir / "eval.json", train_wall_s=round(train_wall, 2), **record)
        if ev.pretrained and (self.ckpt_dir / "pretrained.pt").is_file():
            before = self._evaluate(load_policy(self.ckpt_dir / "pretrained.pt")[0], keep_rollouts=False)
            write_eval_json(before, self.run_dir / "eval_pretrained.json", **{**record, "env_frames": 0})
        if ev.plots:
            from rsac_rl.evaluation.figures import plot_paths

            final_kw = env_kwargs(eval_env_config(cfg))
            plot_paths(result["rollouts"], self.run_dir / "plots", FieldEnv(**{**final_kw, "num_envs": 1}))
            # the evaluated episodes (positions, obstacles, outcomes) for reports and notebooks
            torch.save({k: v.to_dict() for k, v in result["rollouts"].items()}, self.run_dir / "rollouts.pt")
        (self.run_dir / "curves.json").write_text(json.dumps(self.logger.history))
        return out

    def _evaluate(self, policy: Any, keep_rollouts: bool) -> dict[str, Any]:
        """The final evaluation of ``policy`` (wearing ``eval.shield`` / ``eval.recovery``) on the eval env."""
        ev = self.cfg.eval
        from rsac_rl.safety import wear

        policy = wear(policy, ev.shield, ev.recovery, ev.recovery_by)
        return evaluate(
            policy,
            env_kwargs(eval_env_config(self.cfg)),
            targets=to_plain(ev.targets),
            episodes=ev.episodes,
            start=to_plain(ev.start),
            random_episodes=ev.random_episodes,
            seed=self.cfg.seed + 7,
            deterministic=ev.deterministic,
            max_steps=ev.max_steps,
            keep_rollouts=keep_rollouts,
        )

    # ------------------------------------------------------------------------------------ learner loop
    def _collection_policy(self) -> tuple[Any, int]:
        """The collector's policy and ``init_random_frames``: the behaviour, or with ``algo.shield`` the
        behaviour (after random warm-up frames, drawn by the policy instead of the collector) wearing a
        :class:`~rsac_rl.safety.shield.SafetyShield` bound to the training env.

        The replay then holds the shielded action, the one executed: for off-policy learning the transition
        ``(s, a_exec, r, s')`` is what happened (``r`` and ``s'`` came from ``a_exec``); storing the proposal
        would pair it with another action's outcome and bias the critic, while a behaviour that differs from
        the learner's policy is what off-policy methods are built for.
        """
        c = self.cfg.collector
        init_random = max(0, c.init_random_frames - self.state.frames)
        if not self.cfg.algo.shield:
            return self.algo.behaviour, init_random
        from rsac_rl.safety.shield import RandomWarmup, SafetyShield

        policy = self.algo.behaviour
        if c.init_random_frames:  # also after the warm-up (it then passes through): a resumed run's policy and
            # its outputs are the uninterrupted run's
            policy = RandomWarmup(policy, self.env.action_spec, lambda: self.state.frames < c.init_random_frames)
        shield = SafetyShield(policy)
        shield.bind_env(self.base)
        return shield, 0

    def _build_learner(self) -> None:
        """The updater, the online replay and the expert replay (same n-step transform) and their mixing."""
        a, n_envs = self.cfg.algo, self.cfg.collector.num_envs
        self.updater = self.algo.make_updater(with_demos=self.demos is not None)
        # MixedBatches samples every buffer with an explicit size (the chunk of a collector batch's updates):
        # a buffer batch size would only be overridden (TorchRL warns), except that prefetch needs one
        self.replay = make_replay_buffer(
            a.buffer_size,
            a.batch_size if a.prefetch else None,
            a.n_step,
            a.gamma,
            a.prioritized,
            a.per_alpha,
            a.per_beta,
            num_envs=n_envs,
            prefetch=a.prefetch,
        )
        demo_rb = None
        if self.demos is not None and a.expert_ratio > 0:
            demo_rb = make_replay_buffer(
                self.demos.numel(), None, a.n_step, a.gamma, False, num_envs=self.demos.shape[0]
            )
            demo_rb.extend(self.demos.select(*LOSS_KEYS, "expert_action"))
        self.batches = MixedBatches(self.replay, demo_rb, a.batch_size, a.expert_ratio, device=self.cfg.device)
        online = a.get("bc_online", False)  # SAC family only (the BC term): DAgger during RL
        progress = a.get("progress_reward", "euclidean")  # the online rows' progress term: straight or planned
        self.labels = OnlineExpertLabels(self.cfg.expert, self.base, self.cfg.seed + 3000, progress) if online else None

    def _learner_iteration(self, data: TensorDictBase) -> None:
        """One collector batch ``[N, T]``: store it, run ``utd_ratio`` updates per frame, log, checkpoint."""
        cfg, s, a = self.cfg, self.state, self.cfg.algo
        s.iteration += 1
        s.frames += data.numel()
        metrics = episode_metrics(data)
        if "shield_intervention" in data.keys():  # algo.shield: count, log, and keep the replay's layout
            metrics |= shield_metrics(self.state, data)
            data = data.exclude("shield_intervention", "shield_unresolved")
        data = data if self.labels is None else self.labels(data)
        # what the learner reads (and the n-step transform holds back): the same layout whatever the policy
        # writes beside it (a resumed run's collector may add the actor's loc / scale), and no obstacles per row
        labels = [k for k in LABEL_KEYS if k in data.keys()]
        self.replay.extend(data.select(*LOSS_KEYS, *labels))
        n_updates = int(data.numel() * a.utd_ratio) if s.frames >= cfg.collector.init_random_frames else 0
        t0 = time.perf_counter()
        outs = []
        if n_updates and self.batches.ready():
            chunk = self.batches.sample(n_updates)  # [n_updates, B]: two buffer samples per collector batch
            for i in range(n_updates):
                batch = chunk[i]
                outs.append(self.updater(batch))
                self.batches.update_priorities(i, batch, self.algo.priority)
            self.batches.flush_priorities()  # one write of the chunk's priorities
        s.learn_s += time.perf_counter() - t0
        metrics |= self.algo.on_batch(data.numel())
        anneal_beta(self.replay, s.frames / cfg.collector.total_frames)
        if outs:
            for k, v in torch.stack(outs).float().mean().items():
                metrics[f"train/{k if isinstance(k, str) else '/'.join(k)}"] = float(v)
        metrics["time/learn_s"] = s.learn_s
        metrics["time/collect_s"] = s.collect_s
        metrics["time/elapsed_s"] = self._elapsed()
        if s.iteration % cfg.logger.log_interval == 0:
            self.logger.log(metrics, s.frames)
        if s.iteration % cfg.checkpoint_interval == 0 or s.frames >= cfg.collector.total_frames:
            self.checkpoint()

    def _elapsed(self) -> float:
        return self.state.elapsed_s + time.perf_counter() - self.t_start
