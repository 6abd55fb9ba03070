"""Progress bars: one at a time, and none where nobody watches them.

Every progress bar of the library is a :func:`progress_bar` (``grep -rn progress_bar rsac_rl``). A bar
shows only

- when the process's stderr is a terminal (or a Jupyter kernel draws tqdm's widgets): captured output, a
  log file or a pipe gets no bar and none of tqdm's carriage returns and cursor-up (``ESC [A``) codes;
- in the main thread (expert pre-training fits the critics in a second thread while the actor's bar shows);
- while no other bar is open: a bar opened inside another one (or while another thread's bar is open)
  runs silently, so two bars never redraw over each other's line.

``RSAC_PROGRESS=0`` turns every bar off, ``RSAC_PROGRESS=1`` shows them even when stderr is no terminal
(the rules on threads and one bar at a time still hold).
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Iterable
from typing import Any

from tqdm.auto import tqdm as _auto_tqdm
from tqdm.std import tqdm as _std_tqdm

__all__ = ["ENV_VAR", "bars_wanted", "progress_bar"]

#: Environment variable: ``0`` no bars, ``1`` bars even when stderr is not a terminal, unset: on a terminal.
ENV_VAR = "RSAC_PROGRESS"

#: ``tqdm.auto`` draws widgets (a Jupyter kernel with ipywidgets), not text on stderr.
_NOTEBOOK = any(c.__module__ == "tqdm.notebook" for c in _auto_tqdm.__mro__)
_lock = threading.Lock()
_open: list[Any] = []  # the one bar drawing now (at most one)


def bars_wanted() -> bool:
    """Whether progress bars may draw in this process now: ``RSAC_PROGRESS`` if set, else whether stderr is a
    terminal or tqdm draws notebook widgets (``tqdm.auto`` picked its notebook class)."""
    env = os.environ.get(ENV_VAR, "").strip().lower()
    if env in ("0", "false", "no", "off"):
        return False
    if env in ("1", "true", "yes", "on"):
        return True
    if _NOTEBOOK:  # a Jupyter kernel: widgets, no escape codes in any stream
        return True
    isatty = getattr(sys.stderr, "isatty", None)
    try:
        return bool(isatty()) if callable(isatty) else False
    except ValueError:  # a closed stream
        return False


class _Bar(_auto_tqdm):  # type: ignore[misc, valid-type]
    """tqdm that frees the one-bar slot when it closes."""

    def close(self) -> None:
        """Close the bar and let the next one draw."""
        try:
            super().close()
        finally:
            with _lock:  # by identity: tqdm compares bars by screen position, and a bar closes twice (end, GC)
                _open[:] = [bar for bar in _open if bar is not self]


def progress_bar(
    iterable: Iterable[Any] | None = None,
    *,
    desc: str,
    total: float | None = None,
    initial: float = 0,
    unit: str = "it",
    leave: bool = False,
    enabled: bool = True,
) -> Any:
    """A tqdm bar over ``iterable`` (or a manual one: ``total`` and ``update``) that draws only as the
    module docstring says, else a silent tqdm (same interface: iterating, ``update``, ``close``).

    Args:
        iterable: what to iterate over (None: update by hand).
        desc, total, initial, unit, leave: tqdm's.
        enabled: the caller's own switch (e.g. a ``progress=False`` argument): False never draws.
    """
    with _lock:
        show = enabled and not _open and threading.current_thread() is threading.main_thread() and bars_wanted()
        if not show:
            return _std_tqdm(iterable, desc=desc, total=total, initial=initial, unit=unit, leave=leave, disable=True)
        bar = _Bar(iterable, desc=desc, total=total, initial=initial, unit=unit, leave=leave)
        _open.append(bar)
    return bar
