"""Ahead-of-time compiled steps: AOTInductor packages of a step module, built once and kept on disk.

A ``torch.compile``'d function pays dynamo's entry and guards on every call (~0.3 ms for the batched step's ~25
tensors, ~35 us for one robot); an AOTInductor package is called through its C++ runner with a flat list of
tensors. Packages live in inductor's cache folder (``rsac_rl_aoti/``) under a name that hashes the key, the
constant tables baked into them, torch's version and the source of the modules that define the step, so an
edit compiles a new one and later processes load it in a fraction of a second.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import torch

from rsac_rl.envs.polygon_dense import dense_tables
from rsac_rl.envs.step import COMPILE_OPTIONS, OUTPUT_KEYS, StepConfig, StepTables, env_step, state_keys

log = logging.getLogger(__name__)

__all__ = ["BatchedStep", "aot_compiled", "batched_step", "package_path"]

#: Inductor options of a polygon field's compiled step: buffers read more than once are written out (not
#: recomputed inside the lidar's and the pieces' loops; 4,096 robots ~7.4 -> ~6.0 ms a step here).
POLY_COMPILE_OPTIONS: dict[str, Any] = {**COMPILE_OPTIONS, "realize_reads_threshold": 1}

# one runner per key and process
_COMPILED: dict[tuple, Callable[[list[torch.Tensor]], list[torch.Tensor]]] = {}


def package_path(name: str, key: tuple, tables: StepTables, sources: Iterable[str] = ()) -> Path:
    """Where the package ``name`` of ``key`` is kept (see the module docstring): the hash covers ``tables``
    (baked into the package) and, besides the step's own modules, the modules named in ``sources``."""
    from torch._inductor.runtime.cache_dir_utils import cache_dir

    from rsac_rl.envs import (
        ego_lidar,
        geometry,
        kinematics,
        noise,
        physics,
        polygon_dense,
        polygon_geometry,
        polygon_physics,
        reward,
        robot_step,
        step,
    )

    h = hashlib.sha256(f"{key!r} {torch.__version__}".encode())
    for t in (*tables.rays, tables.field, tables.headings, *(tables.poly or ())):
        h.update(t.cpu().numpy().tobytes() if isinstance(t, torch.Tensor) else repr(t).encode())
    mods = (geometry, physics, polygon_dense, polygon_geometry, polygon_physics, reward, step, sys.modules[__name__])
    mods += (ego_lidar, kinematics, noise, robot_step)
    for mod in (*mods, *(sys.modules[m] for m in sources)):
        h.update(Path(mod.__file__ or "").read_bytes())
    return Path(cache_dir()) / "rsac_rl_aoti" / f"{name}_{h.hexdigest()[:24]}.pt2"


def aot_compiled(
    module: torch.nn.Module,
    args: tuple[torch.Tensor, ...],
    key: tuple,
    path: Path,
    options: dict[str, Any] | None = None,
) -> Callable[[list[torch.Tensor]], list[torch.Tensor]]:
    """``module`` exported with ``args`` and compiled by AOTInductor (inductor ``options``): a boxed
    ``list -> list`` call, cached per process (``key``) and on disk (``path``)."""
    if key in _COMPILED:
        return _COMPILED[key]
    runner = None
    if path.is_file():  # torch's loader logs "Loading outdated pt2 file" for a missing file too: ask first
        try:
            runner = torch._inductor.aoti_load_package(str(path))
        except Exception:  # partial or from an incompatible build: compile it again
            runner = None
    if runner is None:
        log.info("compiling %s with AOTInductor into %s (~15-30 s, once)", type(module).__name__, path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with torch.no_grad():
            program = torch.export.export(module, args)
            tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.pt2")
            torch._inductor.aoti_compile_and_package(
                program, package_path=str(tmp), inductor_configs=dict(options or {})
            )
        os.replace(tmp, path)  # atomic: a concurrent process reads a whole package or none
        runner = torch._inductor.aoti_load_package(str(path))
    # the loader's boxed_run skips the package wrapper's per-call pytree (de)serialisation (~20 us); it is
    # not public API, so a torch without it gets the package's own call (same outputs, slower)
    boxed = getattr(getattr(runner, "loader", None), "boxed_run", None)
    _COMPILED[key] = boxed if boxed is not None else functools.partial(_call_package, runner)
    return _COMPILED[key]


def _call_package(runner: Callable, xs: list[torch.Tensor]) -> list[torch.Tensor]:
    """The boxed call through the package's public ``__call__`` (a tensor or a tuple of them)."""
    out = runner(*xs)
    return list(out) if isinstance(out, list | tuple) else [out]


class BatchedStep(torch.nn.Module):
    """:func:`~rsac_rl.envs.step.env_step` of ``N`` robots on flat positional tensors, for export:
    ``forward(*state_keys(cfg) tensors, action[, theta][, noise])`` returns the new state's tensors, then the
    step's :data:`OUTPUT_KEYS` (``theta`` only for moving obstacles, ``noise`` only with ``cfg.noise``)."""

    def __init__(self, tables: StepTables, cfg: StepConfig) -> None:
        super().__init__()
        self.tables, self.cfg, self.keys = tables, cfg, state_keys(cfg)

    def forward(self, *xs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        n = len(self.keys)
        rest = list(xs[n + 1 :])
        theta = rest.pop(0) if self.cfg.moving else None
        noise = rest.pop(0) if self.cfg.noise is not None else None
        state = dict(zip(self.keys, xs[:n], strict=True))
        new, out = env_step(state, xs[n], theta, self.tables, self.cfg, noise)
        return (*(new[k] for k in self.keys), *(out[k] for k in OUTPUT_KEYS))


def batched_step(
    state: dict[str, torch.Tensor],
    action: torch.Tensor,
    theta: torch.Tensor | None,
    tables: StepTables,
    cfg: StepConfig,
    noise: torch.Tensor | None = None,
) -> Callable[..., tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]]:
    """An AOTInductor-compiled :func:`~rsac_rl.envs.step.env_step` for the shapes of ``state`` / ``action`` /
    ``theta`` (examples), with ``env_step``'s signature; the same numbers as ``torch.compile(env_step,
    options=COMPILE_OPTIONS)``, without dynamo's per-call entry and guards."""
    keys = state_keys(cfg)
    extra = (*(() if theta is None else (theta,)), *(() if noise is None else (noise,)))
    args = (*(state[k] for k in keys), action, *extra)
    if cfg.poly is not None and tables.poly is not None and tables.dense is None and action.device.type == "cpu":
        # the CPU step's grid-culled, unpadded lists (derived from tables.poly and cfg: the path's hash holds)
        tables = tables._replace(dense=dense_tables(tables.poly, cfg.geometry, cfg.poly))
    shapes = tuple((tuple(a.shape), a.dtype) for a in args)
    # a polygon field's step has its own options (in the key: the package's path does not hash options)
    options = COMPILE_OPTIONS if cfg.poly is None else POLY_COMPILE_OPTIONS
    key = ("batched_step", cfg, shapes, str(action.device)) + (() if cfg.poly is None else (repr(options),))
    # inductor writes the intra-op thread count into the package's OpenMP loops: a package built under one
    # thread stays serial under two (and the other way round), so the count is part of the key (1: as before)
    threads = torch.get_num_threads()
    key += (("threads", threads),) if threads > 1 else ()
    run = aot_compiled(BatchedStep(tables, cfg), args, key, package_path("batched_step", key, tables), options)
    n, dtype = len(keys), action.dtype

    def step(state, action, theta, tables=None, cfg=None, noise=None):  # noqa: ANN001, ANN202  (env_step's)
        xs = [*(state[k] for k in keys), action.to(dtype).reshape(args[n].shape)]
        ys = run(xs + ([] if theta is None else [theta]) + ([] if noise is None else [noise]))
        return dict(zip(keys, ys[:n], strict=True)), dict(zip(OUTPUT_KEYS, ys[n:], strict=True))

    return step
