"""Algorithm-agnostic learner update shared by SAC, discrete SAC and DQN / D3QN.

One :meth:`Updater.update` call is one gradient step on one replay sample::

    out = loss(sample)                  # TorchRL loss; writes sample[priority_key] ("td_error") in place
    sum(out[k] for k in loss_keys).backward()
    clip_grad_norm_(params, max_grad_norm)   # optional (max_grad_norm=None: off)
    optimizer.step(); optimizer.zero_grad(set_to_none=True)
    target_updater.step()               # SoftUpdate / HardUpdate

and returns a detached TensorDict of the loss terms (``loss_*``), their sum (``loss``), whatever scalar the
loss reports (``alpha``, ``entropy`` for SAC), ``td_error`` = mean ``|td_error|`` over the sample (after
``td_error_fn``, e.g. :func:`~rsac_rl.algorithms.dqn.dqn_priority` for DQNLoss' squared error), and
``grad_norm`` (pre-clip total norm) when clipping is on. With ``compile=True`` the loss forward goes through
``torch.compile`` (one graph, no graph break; AOTAutograd compiles its backward too), while backward, the
fused optimizer and the target update stay eager (``Tensor.backward`` and the fused Adam kernel would break
a whole-step graph anyway); the first ``compile_warmup`` calls run eagerly so that lazily-created state (Adam moments,
SACLoss' target-entropy buffer, cached parameter views) exists before tracing. With ``parallel=True`` (continuous
SAC) the loss' forward and backward run as two halves on two threads
(:func:`~rsac_rl.algorithms.sac_parallel.parallel_forward_backward`: the same gradients, bit for bit), after
one ordinary first call.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import LossModule, SoftUpdate
from torchrl.objectives.utils import TargetNetUpdater

from rsac_rl import torchrl_compat as compat

__all__ = ["ForeachSoftUpdate", "Updater", "adam", "copy_targets", "sum_terms"]


def adam(params: Any, lr: float, *, eps: float = 1e-8, fused: bool | None = None, **kw: Any) -> torch.optim.Adam:
    """``torch.optim.Adam`` with the fused kernel (``fused=True``) or the multi-tensor (foreach)
    implementation; on CPU torch's default is a per-tensor Python loop."""
    impl = {"fused": True} if fused else {"foreach": True}
    return torch.optim.Adam(params, lr=lr, eps=eps, **impl, **kw)


def sum_terms(terms: Sequence[torch.Tensor]) -> torch.Tensor:
    """``terms[0] + terms[1] + ...`` left to right (the order fixes the float sum; at least one term)."""
    total = terms[0]
    for term in terms[1:]:
        total = total + term
    return total


def copy_targets(updater: TargetNetUpdater) -> None:
    """Start the target networks again as copies of the online ones (``init_()``'s copy, e.g. after
    pre-training) without TorchRL's "Updated already initialized." warning for a second ``init_()``."""
    updater.initialized = False
    updater.init_()


class ForeachSoftUpdate(SoftUpdate):
    """TorchRL's ``SoftUpdate`` (``target <- target + tau * (online - target)``) as one multi-tensor
    ``torch._foreach_lerp_`` over every parameter, instead of a Python loop of per-tensor ``lerp_``."""

    def step(self) -> None:
        if not self.initialized:
            raise RuntimeError(f"{type(self).__name__} must be initialized (init_()) before calling step()")
        sources, targets = compat.soft_update_pairs(self)
        compat.foreach_lerp_(targets, sources, 1 - self.eps)


class Updater:
    """Callable gradient step ``sample [B] -> metrics []`` for a TorchRL loss module.

    Args:
        loss_module: a TorchRL :class:`~torchrl.objectives.LossModule` (SACLoss, DiscreteSACLoss, DQNLoss...).
        optimizer: optimizer over the loss' trainable parameters (e.g. from ``make_optimizer``).
        target_updater: ``SoftUpdate`` / ``HardUpdate`` stepped after every optimizer step (None: none).

    Keyword Args:
        loss_keys: output entries summed into the objective; default: every output key starting with
            ``"loss"`` (fixed at the first call).
        max_grad_norm: clip the total gradient norm of the optimizer's parameters to this value
            (``None``: no clipping).
        compile: run the loss forward (and its backward) through ``torch.compile``.
        compile_mode: ``torch.compile`` mode (``None`` = "default").
        compile_warmup: number of eager calls before the compiled step is used (>= 1 recommended).
        td_error_fn: maps the loss' per-sample ``td_error`` to ``|TD error|`` for the logged metric
            (``None``: as written; DQNLoss writes ``(Q - y)**2``).
        parallel: the critics' half of each step in a second thread (continuous SAC's
            :class:`~rsac_rl.algorithms.sac_bc.BCSACLoss` only; not with ``compile``).

    Shape contract: ``sample`` is a TensorDict with batch size ``[B]`` holding the loss' in_keys (and
    ``priority_weight [B]`` when it comes from a prioritized buffer: TorchRL losses then weight the loss
    terms automatically). After the call ``sample[priority_key]`` holds the per-sample TD error (``[B]``
    for SAC, ``[B, 1]`` for DQN), ready for ``buffer.update_tensordict_priority(sample)``.
    """

    def __init__(
        self,
        loss_module: LossModule,
        optimizer: torch.optim.Optimizer,
        target_updater: TargetNetUpdater | None = None,
        *,
        loss_keys: Sequence[str] | None = None,
        max_grad_norm: float | None = None,
        compile: bool = False,
        compile_mode: str | None = None,
        compile_warmup: int = 1,
        td_error_fn: Callable[[torch.Tensor], torch.Tensor] | None = None,
        parallel: bool = False,
    ) -> None:
        self.loss_module = loss_module
        self.optimizer = optimizer
        self.target_updater = target_updater
        self.loss_keys: tuple[str, ...] | None = tuple(loss_keys) if loss_keys is not None else None
        self.max_grad_norm = max_grad_norm
        self.td_error_fn = td_error_fn
        self.priority_key = getattr(getattr(loss_module, "tensor_keys", None), "priority", "td_error")
        self._params = [p for group in optimizer.param_groups for p in group["params"]]
        # the first update starts from no gradient: pre-training's last backward leaves its gradients on the
        # same parameters, and backward() adds to them (before 2026-12-17 the first RL update carried them)
        optimizer.zero_grad(set_to_none=True)
        self.compile_mode = compile_mode
        self.compile_warmup = max(int(compile_warmup), 0)
        self._calls = 0
        self._compiled: Callable[[TensorDictBase], tuple[torch.Tensor, TensorDictBase]] | None = None
        if compile:  # the loss forward (AOTAutograd compiles its backward too); optimizer and targets stay eager
            self._compiled = torch.compile(self._objective, mode=compile_mode)
        self._pool: ThreadPoolExecutor | None = None
        if parallel:
            from rsac_rl.algorithms.sac_parallel import check_parallel_loss

            if compile:
                raise ValueError("parallel updates and compile do not go together (pick one)")
            check_parallel_loss(loss_module)
            threads = torch.get_num_threads()  # the run's intra-op threads, in the worker thread too
            self._pool = ThreadPoolExecutor(1, "sac-critics", initializer=torch.set_num_threads, initargs=(threads,))

    @property
    def compiled(self) -> bool:
        """Whether the loss forward goes through ``torch.compile``."""
        return self._compiled is not None

    def _objective(self, sample: TensorDictBase) -> tuple[torch.Tensor, TensorDictBase]:
        """The loss terms of ``sample`` and their sum (the part ``compile=True`` compiles)."""
        out = self.loss_module(sample)
        assert self.loss_keys is not None
        return sum_terms([out[k] for k in self.loss_keys]), out

    def _forward_backward_parallel(self, sample: TensorDictBase) -> tuple[torch.Tensor, TensorDictBase]:
        from rsac_rl.algorithms.sac_parallel import parallel_forward_backward

        assert self._pool is not None and self.loss_keys is not None
        out = parallel_forward_backward(self.loss_module, sample, self._pool, self.loss_keys)  # type: ignore[arg-type]
        return sum_terms([out[k] for k in self.loss_keys]), out

    def _step(self, sample: TensorDictBase, objective: Callable | None = None) -> TensorDictBase:
        try:
            if self._pool is not None and self._calls > 1:  # after one ordinary call (lazy caches exist)
                total, out = self._forward_backward_parallel(sample)
            else:
                total, out = (objective or self._objective)(sample)
                total.backward()
        except BaseException:
            self.optimizer.zero_grad(set_to_none=True)  # no half-accumulated gradients left for the next step
            raise
        metrics: dict[str, Any] = {}
        if self.max_grad_norm is not None:
            metrics["grad_norm"] = torch.nn.utils.clip_grad_norm_(self._params, self.max_grad_norm).detach()
        self.optimizer.step()
        self.optimizer.zero_grad(set_to_none=True)
        if self.target_updater is not None:
            self.target_updater.step()
        for key, value in out.items():
            metrics[key] = value.detach()
        metrics["loss"] = total.detach()
        td_error = sample.get(self.priority_key, None)
        if td_error is not None:
            td_error = td_error.detach()
            if self.td_error_fn is not None:
                td_error = self.td_error_fn(td_error)
            metrics["td_error"] = td_error.abs().mean()
        return TensorDict(metrics, batch_size=[])

    def update(self, sample: TensorDictBase) -> TensorDictBase:
        """Run one gradient step on ``sample`` and return the detached metrics (see class docstring)."""
        if self.loss_keys is None:
            self._set_loss_keys(sample)
        self._calls += 1
        if self._compiled is not None and self._calls > self.compile_warmup:
            if self.compile_mode is not None and "reduce-overhead" in self.compile_mode:
                torch.compiler.cudagraph_mark_step_begin()
            return self._step(sample, self._compiled)
        return self._step(sample)

    __call__ = update

    def close(self) -> None:
        """End the worker thread of ``parallel=True`` (a later update runs in one thread). Idempotent."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def _set_loss_keys(self, sample: TensorDictBase) -> None:
        out_keys = getattr(self.loss_module, "out_keys", None)
        keys = [k for k in (out_keys or []) if isinstance(k, str) and k.startswith("loss")]
        if not keys:
            raise ValueError("cannot infer loss_keys from the loss module's out_keys; pass loss_keys=")
        self.loss_keys = tuple(keys)
