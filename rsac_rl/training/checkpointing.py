"""The Trainer's checkpoints: the policy record every saved policy holds, the quick evaluation and the files of
:meth:`Checkpointing.checkpoint` (``last.pt``, ``best.pt``, ``state.pt``), and the restore of a resumed run.

A mixin of :class:`~rsac_rl.training.trainer.Trainer` (one concept per module: what is saved and how it comes
back); it reads the Trainer's ``cfg``, ``algo``, ``state``, ``logger``, ``run_dir`` / ``ckpt_dir``, ``base`` (the
FieldEnv), ``replay``, ``updater``, ``labels``, ``collector`` and ``resolved_cfg``.
"""

from __future__ import annotations

import logging
import time
from typing import Any

from rsac_rl.configs import env_kwargs, to_plain
from rsac_rl.evaluation.checkpoint import atomic_save
from rsac_rl.models.policy import GreedyNet
from rsac_rl.training import rollout_state
from rsac_rl.training.quick_eval import quick_eval
from rsac_rl.training.state import TrainState, rng_state, save_state, set_rng_state, truncate_history

log = logging.getLogger(__name__)

__all__ = ["Checkpointing"]


class Checkpointing:
    """Saving and restoring a :class:`~rsac_rl.training.trainer.Trainer`'s run (see the module docstring)."""

    def policy_record(self, frames: int) -> dict[str, Any]:
        """What every saved policy holds (``rsac-eval checkpoint=...`` and
        :func:`~rsac_rl.evaluation.checkpoint.load_policy` read it): the actor, the losses' networks, the
        frame count, the resolved config and the algorithm's extra state (e.g. epsilon)."""
        record = {
            "policy_meta": self.algo.meta(),
            "actor": self.algo.actor.state_dict(),
            "loss": self.algo.loss.state_dict(),
            "frames": frames,
            "cfg": self.resolved_cfg,
        }
        return {**record, **self.algo.extra_state()}

    def checkpoint(self) -> None:
        """Quick deterministic eval, then ``last.pt``, ``best.pt`` (if it improved) and ``state.pt``."""
        s, t0 = self.state, time.perf_counter()
        greedy = GreedyNet(self.algo.actor, self.algo.meta()).act  # the actor's deterministic actions, lean
        score = quick_eval(greedy, env_kwargs(self.cfg.env), to_plain(self.cfg.env.target), self.cfg.seed)
        s.quick_eval_s += time.perf_counter() - t0
        self.logger.log({f"eval/{k}": v for k, v in score.items()} | {"time/quick_eval_s": s.quick_eval_s}, s.frames)
        record = self.policy_record(s.frames)
        atomic_save(record, self.ckpt_dir / "last.pt")
        key = (score["success"], -score["path_length"])
        if s.best is None or key > s.best:
            atomic_save(record, self.ckpt_dir / "best.pt")
            s.best = key
        # everything a resumed run needs (written last: a kill before this line resumes from the previous one)
        counters = {**s.as_dict(), "elapsed_s": self._elapsed()}
        extra = {"optimizer": self.updater.optimizer.state_dict(), "replay": self.replay.state_dict()}
        extra |= {"history": self.logger.history, "rng": rng_state(self.base.rng)}
        if self.collector is not None:  # between two batches: where every robot is
            extra["rollout"] = rollout_state.capture(self.base, self.collector, self.replay, self._label_expert())
        save_state(self.run_dir, {**record, **counters, **extra})

    def _label_expert(self) -> Any | None:
        """The expert that labels online states (``algo.bc_online``), whose generator a resume restores."""
        return None if self.labels is None else self.labels.expert

    def _continue_episodes(self, saved: dict[str, Any], collector: Any) -> None:
        """After a resumed run built its ``collector``: every robot where the checkpoint left it, and the RNGs as
        they were then (whatever building the collector drew). A ``state.pt`` of older code has no rollout
        state: its robots start fresh episodes."""
        if saved.get("rollout") is None:
            return
        set_rng_state(saved["rng"], self.base.rng)
        rollout_state.restore(saved["rollout"], self.base, collector, self.replay, self._label_expert())

    def _restore(self, saved: dict[str, Any]) -> None:
        """Continue from ``state.pt``: networks, optimizer, replay, exploration, counters, curves, RNG."""
        self.algo.loss.load_state_dict(saved["loss"])
        self.updater.optimizer.load_state_dict(saved["optimizer"])
        self.replay.load_state_dict(saved["replay"])
        self.algo.load_extra_state(saved)
        self.state = TrainState.from_saved(saved)
        self.logger.history = truncate_history(saved["history"], self.state.frames)
        set_rng_state(saved["rng"], self.base.rng)
        log.info("resumed from %s at frame %d (iteration %d)", self.ckpt_dir, self.state.frames, self.state.iteration)
