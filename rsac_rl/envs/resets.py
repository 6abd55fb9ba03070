"""Resets by mask and TorchRL's hot paths of :class:`~rsac_rl.envs.field_env.FieldEnv`: :class:`MaskedResets`.

A collector calls ``step_and_maybe_reset`` every step, and a few robots finish each time. TorchRL's own
``maybe_reset`` resets every output and merges old and new with a masked ``where`` over all keys, and its
``step_and_maybe_reset`` checks and completes outputs that this env always gives whole; here only the finished
rows are rebuilt (:meth:`MaskedResets._reset_rows`, from the env's
:class:`~rsac_rl.envs.episodes.EpisodePool`) and, in the plain case, the step's outputs go straight under
``"next"``. The TensorDicts are TorchRL's (``tests/test_env_fast_paths.py`` compares them).

:class:`MaskedResets` is a mixin of ``FieldEnv`` (before ``EnvBase``, whose methods it falls back to) and
reads its state: ``_s``, ``_obs``, ``_pool``, ``_public``, ``robot``, ``_field``, ``_geom``, ``_with_map``.
:class:`~rsac_rl.envs.field_slots.GeneratedFieldEnv` overrides ``_reset_rows`` and ``_reset_outputs``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from rsac_rl import torchrl_compat as compat
from rsac_rl.envs.physics import observation
from rsac_rl.envs.step import STATE_KEYS

__all__ = ["MaskedResets"]

#: The keys a reset writes (the public state, the observation and the done flags).
_RESET_KEYS = (*STATE_KEYS[:-2], "observation", "done", "terminated", "truncated")


class MaskedResets:
    """``FieldEnv``'s resets of some robots and its ``maybe_reset`` / ``step_and_maybe_reset`` (module docstring)."""

    def _reset_rows(self, idx: torch.Tensor) -> torch.Tensor:
        """Start new episodes for the robots ``idx`` ``[M]`` (a new state dict; the old one is untouched);
        returns their first observations ``[M, 5 + 2R]``."""
        rows = self._pool.take(idx.numel())
        written = {*rows, "path_length", "steps", "success", "collision", "out_of_field"}
        # copy-on-write: earlier outputs share the old tensors
        s = {k: v.clone() if k in written else v for k, v in self._s.items()}
        for k, v in rows.items():
            if k != "observation":
                s[k][idx] = v
        s["path_length"][idx] = 0.0
        s["steps"][idx] = 0
        for k in ("success", "collision", "out_of_field"):
            s[k][idx] = False
        self._s = s
        if not self.robot.active:
            return self._with_map(rows["observation"])
        obs = self.robot.reset_rows(self, s, idx)
        self._obs = self._obs.clone()
        self._obs[idx] = obs
        return self._with_map(obs)

    def _reset_outputs(self) -> dict[str, torch.Tensor]:
        """The reset outputs of every robot (the public state, its observation and False done flags)."""
        s = self._s
        out = {k: s[k] for k in self._public}
        if self.robot.active:
            out["observation"] = self._obs
        else:
            out["observation"] = observation(
                s["position"], s["target"], s["lidar"], s["lidar"], self._field, self._geom
            )
        out["observation"] = self._with_map(out["observation"])
        false = torch.zeros(self.num_envs, 1, dtype=torch.bool, device=self.device)
        out["done"], out["terminated"], out["truncated"] = false, false.clone(), false.clone()
        return out

    def maybe_reset(self, tensordict: TensorDictBase) -> TensorDictBase:
        """TorchRL's ``maybe_reset`` (reset the robots whose ``done`` is set), same result, cheaper: only the
        finished rows are rebuilt, instead of a reset of every output and a masked ``where`` over all keys."""
        done = compat.td_get_str(tensordict, "done") if compat.env_simple_done(self) else None
        if done is not None and not bool(done.any()):
            return tensordict
        if done is None or any(k not in tensordict.keys() for k in _RESET_KEYS):
            return super().maybe_reset(tensordict)  # type: ignore[misc]
        idx = done.reshape(self.num_envs).nonzero().squeeze(-1)
        obs = compat.td_get_str(tensordict, "observation").clone()
        obs[idx] = self._reset_rows(idx)
        s = self._s  # once: a generated-fields env joins its slots' states to give it
        new = {k: s[k] for k in self._public} | {"observation": obs}
        new |= {k: torch.zeros(self.num_envs, 1, dtype=torch.bool, device=self.device) for k in _RESET_KEYS[-3:]}
        for k, v in new.items():
            compat.td_set_str_unchecked(tensordict, k, v)
        return tensordict

    def step_and_maybe_reset(self, tensordict: TensorDictBase) -> tuple[TensorDictBase, TensorDictBase]:
        """TorchRL's ``step_and_maybe_reset``, the same TensorDicts with less machinery around the step: its
        ``step`` checks and completes outputs this env always gives whole (reward shape, done keys), so in the
        plain case (no partial ``_step``, no preset ``"next"``, no hooks, no type checks, no TorchRL-compiled
        step) the step's outputs go straight under ``"next"``; anything else takes TorchRL's path."""
        plain = (
            tensordict.batch_size == self.batch_size
            and tensordict.device == self.device
            and not self.run_type_checks
            and not compat.env_has_post_step_hooks(self)
            and not compat.env_takes_special_step_path(self)
            and "_step" not in tensordict.keys()
            and "next" not in tensordict.keys()
        )
        if not plain:
            return super().step_and_maybe_reset(tensordict)  # type: ignore[misc]
        tensordict.set("next", self._step(tensordict))
        return tensordict, self.maybe_reset(compat.env_step_mdp(self, tensordict))
