"""How many intra-op threads rsac_rl's envs and deploy runtime use: one decision per process, overridable.

Why: the env steps are hundreds of small tensor ops. With torch's default of one intra-op thread per core,
an op large enough to go parallel wakes OpenMP workers that then spin; when another process keeps a core
busy, the spinning worker and the main thread fight over the cores left. Measured on a 2-core machine with
one core busy (``benchmarks/first_contact.py``): ``FieldEnv`` at 4,096 robots 10x slower than with one
thread, ``make_vec`` with 256 robots 37x, Stable-Baselines3's SAC on the gym env > 6x. One thread costs
little on an idle machine (large batches lose up to ~1.5x) and cannot fall off that cliff.

The rule (:func:`configure_torch_threads`, called where a :class:`~rsac_rl.envs.FieldEnv`, and so every gym
env, is built):

1. an explicit ``threads=N`` argument (N >= 1): ``torch.set_num_threads(N)``;
2. else the environment variable ``RSAC_THREADS``: ``N`` (>= 1) sets N, ``keep`` (or ``0``) leaves torch alone;
3. else a setting of the user's is left alone: ``OMP_NUM_THREADS`` or ``MKL_NUM_THREADS`` set, or
   ``torch.get_num_threads()`` other than torch's own default (one thread per physical core: someone
   called ``torch.set_num_threads``);
4. else 1 thread, said once in an INFO log line (logger ``rsac_rl.threads``).

Steps 2-4 run once per process (the first env built decides); ``torch.set_num_threads`` is process-global,
so this also sets the threads of the user's own networks in that process (which is what makes the README's
Stable-Baselines3 snippet run at the one-thread speed). A later ``torch.set_num_threads`` of the user's
wins: nothing here runs again without an explicit ``threads=``. Code that sets the count itself (the CLIs'
``threads`` key) should call :func:`set_threads`, which counts as the decision.

onnxruntime sessions (:func:`onnxruntime_threads`) follow the same rule with their own count (onnxruntime's
default is one spinning thread per core too); this module imports torch only when torch threads are set.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

log = logging.getLogger(__name__)

__all__ = ["ENV_VAR", "configure_torch_threads", "onnxruntime_threads", "set_threads"]

#: The environment variable that chooses the count (``N`` or ``keep``).
ENV_VAR = "RSAC_THREADS"
#: The count chosen when nothing else says (see the module docstring).
SAFE_THREADS = 1
_USER_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS")
_decided = False


def _from_env() -> int | None:
    """``RSAC_THREADS`` as a count (``0`` for ``keep``), or None when unset or empty."""
    raw = os.environ.get(ENV_VAR, "").strip().lower()
    if not raw:
        return None
    if raw == "keep":
        return 0
    try:
        n = int(raw)
    except ValueError:
        raise ValueError(f"{ENV_VAR} must be a thread count >= 1 or 'keep', got {raw!r}") from None
    if n < 0:
        raise ValueError(f"{ENV_VAR} must be a thread count >= 1 or 'keep', got {raw!r}")
    return n


def _check(threads: int) -> int:
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise ValueError(f"threads must be an integer >= 1 (or None: rsac_rl's rule), got {threads!r}")
    return threads


def physical_cores() -> int:
    """The physical core count (torch's default intra-op thread count): distinct (package, core) pairs of
    ``/proc/cpuinfo``, else ``os.cpu_count()``."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return os.cpu_count() or 1
    cores, package = set(), "0"
    for line in text.splitlines():
        key, _, value = line.partition(":")
        key = key.strip()
        if key == "physical id":
            package = value.strip()
        elif key == "core id":
            cores.add((package, value.strip()))
    return len(cores) or os.cpu_count() or 1


def _user_choice(current: int) -> str | None:
    """Why the current torch setting is the user's (None: it is torch's default)."""
    for var in _USER_VARS:
        if os.environ.get(var, "").strip():
            return f"{var} is set"
    if current != physical_cores():
        return f"torch.get_num_threads() is {current}, not torch's default"
    return None


def set_threads(threads: int) -> None:
    """``torch.set_num_threads(threads)`` as the process's decision (nothing here changes it afterwards)."""
    global _decided
    import torch

    torch.set_num_threads(_check(threads))
    _decided = True


def configure_torch_threads(threads: int | None = None) -> int:
    """Apply the module docstring's rule; returns ``torch.get_num_threads()`` afterwards.

    Args:
        threads: an explicit count (always applied), or None for the rule (applied once per process).
    """
    global _decided
    import torch

    if threads is not None:
        set_threads(threads)
        return threads
    if _decided:
        return torch.get_num_threads()
    _decided = True
    current = torch.get_num_threads()
    wanted = _from_env()
    if wanted is None and _user_choice(current) is None:
        wanted = SAFE_THREADS
        if current != wanted:
            log.info(
                "torch intra-op threads %d -> %d (small env ops; a busy core costs up to 10x with more); "
                "threads=N or %s=N choose, %s=keep keeps torch's",
                current,
                wanted,
                ENV_VAR,
                ENV_VAR,
            )
    if wanted and wanted != current:
        torch.set_num_threads(wanted)
    return torch.get_num_threads()


def onnxruntime_threads(threads: int | None = None) -> int | None:
    """The intra-op thread count for an onnxruntime session (None: onnxruntime's own default).

    ``threads`` if given; else ``RSAC_THREADS`` (``keep``: None); else ``OMP_NUM_THREADS`` if set (the
    user's count); else 1 (onnxruntime's default, one spinning thread per core, has the torch cliff).
    """
    if threads is not None:
        return _check(threads)
    wanted = _from_env()
    if wanted is not None:
        return wanted or None
    omp = os.environ.get("OMP_NUM_THREADS", "").strip()
    if omp.isdigit() and int(omp) >= 1:
        return int(omp)
    return SAFE_THREADS


def _reset_for_tests() -> None:
    """Forget the process's decision (tests only)."""
    global _decided
    _decided = False
