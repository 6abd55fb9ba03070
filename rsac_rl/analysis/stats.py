"""Statistics over runs with rliable (Agarwal et al., 2021): stratified-bootstrap 95 % CIs of the mean or the
interquartile mean (IQM), mean curves with per-point bands, and performance profiles.

The rule, one place for every table and curve (:func:`statistic_for`): an aggregate of fewer than
:data:`IQM_MIN_RUNS` runs is the mean (``rliable.metrics.aggregate_mean``), one of ``IQM_MIN_RUNS`` or more is
the IQM (``rliable.metrics.aggregate_iqm``, the mean of the middle 50 % of the pooled scores). Intervals are
rliable's percentile intervals from ``rliable.library.get_interval_estimates``: runs are resampled with
replacement *within* each task (target), i.e. the bootstrap is stratified by task.

rliable draws its resampling indices from numpy's *global* RNG (``np.random.choice``); every call here
seeds it with ``seed`` for that call only and then puts the caller's global RNG state back, so results are
deterministic for a given seed and the caller's random stream is untouched.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any, Literal

import numpy as np

__all__ = [
    "IQM_MIN_RUNS",
    "Statistic",
    "iqm",
    "aggregate_ci",
    "bootstrap_ci",
    "curve_band",
    "performance_profile",
    "statistic_for",
]

#: Aggregates of at least this many runs (pooled over tasks) use the IQM, smaller ones the mean.
IQM_MIN_RUNS = 5
Statistic = Literal["mean", "iqm"]


def _rliable() -> tuple[Any, Any]:
    """``(rliable.library, rliable.metrics)``, imported on first use: rliable imports arch, statsmodels and
    pandas (about 2 s), which the modules importing :func:`statistic_for` should not pay."""
    from rliable import library, metrics

    return library, metrics


def iqm(scores: np.ndarray, axis: int | None = None) -> np.ndarray:
    """rliable's ``aggregate_iqm`` (``scipy.stats.trim_mean(scores, 0.25, axis=None)``: the mean of the middle
    50 % of all scores) or, with ``axis=0``, the 25 %-trimmed mean of each column, computed as scipy computes
    it (``np.partition`` at the two cut points, then the mean of the slice between them) without scipy's
    argument-handling wrapper, which inside 2000 bootstrap resamples per cell cost ~30x the arithmetic and
    most of a report's time. The same numbers, bit for bit (``tests/test_report.py``)."""
    if axis not in (None, 0):
        raise ValueError(f"axis must be None or 0, got {axis!r}")
    a = np.asarray(scores, dtype=float)
    a = a.ravel() if axis is None else a
    n = a.shape[0]
    lo = int(0.25 * n)
    return np.mean(np.partition(a, (lo, n - lo - 1), axis=0)[lo : n - lo], axis=0)


def statistic_for(n_runs: int) -> Statistic:
    """``"iqm"`` for ``n_runs >= IQM_MIN_RUNS`` (pooled over tasks), else ``"mean"``."""
    return "iqm" if n_runs >= IQM_MIN_RUNS else "mean"


@contextlib.contextmanager
def _seeded(seed: int) -> Iterator[None]:
    """numpy's global RNG seeded with ``seed`` inside the block (rliable samples from it), restored after."""
    saved = np.random.get_state()
    np.random.seed(int(seed))
    try:
        yield
    finally:
        np.random.set_state(saved)


def _finite(values: Iterable[float | None]) -> np.ndarray:
    x = np.asarray([np.nan if v is None else float(v) for v in values], dtype=float).ravel()
    return x[np.isfinite(x)]


def _resolve(stat: Statistic | Literal["auto"], n: int) -> Statistic:
    if stat == "auto":
        return statistic_for(n)
    if stat not in ("mean", "iqm"):
        raise ValueError(f"statistic must be 'auto', 'mean' or 'iqm', got {stat!r}")
    return stat


def bootstrap_ci(
    values: Iterable[float | None],
    n_resamples: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
    statistic: Statistic | Literal["auto"] = "auto",
) -> tuple[float, float, float]:
    """Point estimate and stratified-bootstrap ``1 - alpha`` CI of one sample of runs: ``(point, lo, hi)``.

    Non-finite values (None, NaN, inf) are dropped first; ``statistic="auto"`` applies
    :func:`statistic_for` to the number of values left. The sample is rliable's ``[runs, 1]`` score matrix
    (one task), passed to ``get_interval_estimates`` with ``aggregate_mean`` / ``aggregate_iqm`` and
    ``reps=n_resamples``. One value gives ``lo = hi = point``; none gives ``(nan, nan, nan)``.
    """
    x = _finite(values)
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    stat = _resolve(statistic, x.size)
    rly, rlm = _rliable()
    fn = iqm if stat == "iqm" else rlm.aggregate_mean
    if x.size == 1 or np.all(x == x[0]):
        m = float(fn(x[:, None]))
        return (m, m, m)
    with _seeded(seed):
        point, ci = rly.get_interval_estimates(
            {"x": x[:, None]},
            lambda s: np.array([fn(s)]),
            reps=int(n_resamples),
            confidence_interval_size=1 - alpha,
        )
    return (float(point["x"][0]), float(ci["x"][0, 0]), float(ci["x"][1, 0]))


def _pooled(stat: Statistic) -> Callable[..., np.ndarray]:
    """rliable's aggregate of ragged per-task samples: mean of the task means, or IQM of the pooled runs."""
    _, rlm = _rliable()
    if stat == "iqm":
        return lambda *tasks: np.array([iqm(np.concatenate(tasks))])
    return lambda *tasks: np.array([np.mean([rlm.aggregate_mean(t[:, None]) for t in tasks])])


def aggregate_ci(
    tasks: Sequence[Iterable[float | None]],
    n_resamples: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
    statistic: Statistic | Literal["auto"] = "auto",
) -> tuple[float, float, float, Statistic, int]:
    """An aggregate over tasks (e.g. an arm over its evaluation targets): ``(point, lo, hi, statistic, n)``.

    ``tasks``: one sample of runs per task (tasks may hold different numbers of runs; non-finite values
    dropped, empty tasks skipped); ``n``: the pooled number of runs, which picks the statistic under
    ``"auto"``. The mean is the mean of the task means (``aggregate_mean``), the IQM is over the pooled
    runs (``aggregate_iqm``). The CI is rliable's stratified bootstrap: each task's runs are resampled
    independently (``get_interval_estimates`` with a list of per-task arrays).
    """
    cols = [c for c in (_finite(t) for t in tasks) if c.size]
    n = int(sum(c.size for c in cols))
    if not cols:
        return (math.nan, math.nan, math.nan, "mean", 0)
    stat = _resolve(statistic, n)
    fn = _pooled(stat)
    rly, _ = _rliable()
    m = float(fn(*cols)[0])
    if all(np.all(c == cols[0][0]) for c in cols):  # every resample is the same
        return (m, m, m, stat, n)
    with _seeded(seed):
        _, ci = rly.get_interval_estimates({"x": cols}, fn, reps=int(n_resamples), confidence_interval_size=1 - alpha)
    return (m, float(ci["x"][0, 0]), float(ci["x"][1, 0]), stat, n)


def performance_profile(
    tasks: Sequence[Iterable[float | None]],
    taus: np.ndarray,
    lower_is_better: bool = False,
    n_resamples: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """rliable's run-score performance profile of one arm: the fraction of (run, task) scores ``> tau``
    (``lower_is_better``: ``<= tau``) at each of ``taus`` ``[T]``, pooled over tasks, with a stratified-
    bootstrap ``1 - alpha`` band (``get_interval_estimates`` over per-task samples, like
    ``rliable.library.create_performance_profile``, which only takes one rectangular ``[runs, tasks]``
    array and the ``> tau`` direction).

    ``tasks``: one sample of runs per task. ``None`` / NaN count as the worst score (e.g. a run with no
    successful episode has no path ratio: it is never ``<= tau``), so every run stays in the denominator.
    Returns ``{"tau", "profile", "lo", "hi"}`` ``[T]`` and ``"n"``: the number of scores.
    """
    rly, _ = _rliable()
    worst = np.inf if lower_is_better else -np.inf
    cols = [np.asarray([worst if v is None or math.isnan(float(v)) else float(v) for v in t], float) for t in tasks]
    cols = [c for c in cols if c.size]
    taus = np.asarray(taus, dtype=float).ravel()
    if not cols:
        nan = np.full(taus.size, np.nan)
        return {"tau": taus, "profile": nan, "lo": nan, "hi": nan, "n": np.array(0)}

    def profile(*ts: np.ndarray) -> np.ndarray:
        # rliable's run_score_deviation, np.mean(scores > tau), for all taus at once (its np.vectorize
        # over taus costs ~100x more inside 2000 resamples)
        s = np.concatenate(ts)[:, None]
        return (s <= taus).mean(axis=0) if lower_is_better else (s > taus).mean(axis=0)

    with _seeded(seed):
        point, ci = rly.get_interval_estimates(
            {"x": cols}, profile, reps=int(n_resamples), confidence_interval_size=1 - alpha
        )
    p = np.asarray(point["x"], dtype=float)
    return {"tau": taus, "profile": p, "lo": ci["x"][0], "hi": ci["x"][1], "n": np.array(sum(c.size for c in cols))}


def _rolling_mean(y: np.ndarray, window: int) -> np.ndarray:
    """Trailing moving average (the first points average what is there)."""
    if window <= 1 or y.size == 0:
        return y
    c = np.cumsum(np.insert(y, 0, 0.0))
    i = np.arange(1, y.size + 1)
    lo = np.maximum(i - window, 0)
    return (c[i] - c[lo]) / (i - lo)


def _clean(curves: Sequence[np.ndarray], smooth: int) -> list[np.ndarray]:
    """Curves as ``[n, 2]`` float arrays sorted by step, non-finite rows dropped, values smoothed."""
    out = []
    for c in curves:
        c = np.asarray(c, dtype=float).reshape(-1, 2)
        c = c[np.isfinite(c).all(axis=1)]
        if len(c):
            c = c[np.argsort(c[:, 0], kind="stable")]
            out.append(np.column_stack([c[:, 0], _rolling_mean(c[:, 1], smooth)]))
    return out


def _columnwise(stat: Statistic) -> Callable[[np.ndarray], np.ndarray]:
    """rliable's aggregate per column of ``[runs, points]``: ``aggregate_mean`` of ``[runs, 1, points]``
    (the mean over runs per point), or the 25 %-trimmed mean per column (what ``aggregate_iqm`` computes
    on one column, vectorised)."""
    _, rlm = _rliable()
    if stat == "iqm":
        return lambda s: iqm(s, axis=0)
    return lambda s: np.asarray(rlm.aggregate_mean(s[:, None, :]))


def _band_of(y: np.ndarray, n_resamples: int, alpha: float, seed: int) -> np.ndarray:
    """``[4, points]`` (point, lo, hi, is_iqm) of ``y`` ``[runs, points]`` (NaN: a run does not cover a point):
    points covered by the same runs are bootstrapped together (runs resampled independently per point)."""
    rly, _ = _rliable()
    out = np.full((4, y.shape[1]), np.nan)
    covered = np.isfinite(y)
    masks, inverse = np.unique(covered.T, axis=0, return_inverse=True)
    for g, mask in enumerate(masks):
        cols = np.flatnonzero(inverse.ravel() == g)
        k = int(mask.sum())
        if k == 0:
            continue
        stat = statistic_for(k)
        sub = y[np.ix_(mask, cols)]
        fn = _columnwise(stat)
        point = fn(sub)
        if k == 1:
            lo = hi = point
        else:
            with _seeded(seed):
                _, ci = rly.get_interval_estimates(
                    {"x": sub}, fn, reps=int(n_resamples), confidence_interval_size=1 - alpha
                )
            lo, hi = ci["x"][0], ci["x"][1]
        out[:, cols] = np.vstack([point, lo, hi, np.full(cols.size, stat == "iqm")])
    return out


def curve_band(
    curves: Sequence[np.ndarray],
    n_points: int = 200,
    smooth: int = 1,
    n_resamples: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """Point estimate and per-point stratified-bootstrap band of several ``[n, 2]`` ``(step, value)`` curves.

    Each curve (one per run; non-finite rows dropped, optionally smoothed by a trailing ``smooth``-point
    moving average) is linearly interpolated onto a common grid of at most ``n_points`` steps spanning all
    curves; outside its own step range a curve is missing. Each grid point is one rliable task: its runs are
    resampled with replacement, the statistic follows :func:`statistic_for` on the runs covering it.

    Returns ``{"x", "mean", "lo", "hi", "n", "iqm"}``, 1-D arrays of one length (``mean``: the point
    estimate, the IQM where ``iqm`` is True; ``n``: runs per point); empty arrays when no curve has a
    finite point.
    """
    cs = _clean(curves, smooth)
    empty = np.zeros(0)
    if not cs:
        return {"x": empty, "mean": empty, "lo": empty, "hi": empty, "n": empty.astype(int), "iqm": empty > 0}
    x0, x1 = min(c[0, 0] for c in cs), max(c[-1, 0] for c in cs)
    g = max(2, min(int(n_points), max(len(c) for c in cs)))
    grid = np.linspace(x0, x1, g) if x1 > x0 else np.array([x0])
    y = np.full((len(cs), grid.size), np.nan)
    for i, c in enumerate(cs):
        inside = (grid >= c[0, 0] - 1e-9) & (grid <= c[-1, 0] + 1e-9)
        y[i, inside] = np.interp(grid[inside], c[:, 0], c[:, 1])
    band = _band_of(y, n_resamples, alpha, seed)
    keep = np.isfinite(band[0])
    return {
        "x": grid[keep],
        "mean": band[0, keep],
        "lo": band[1, keep],
        "hi": band[2, keep],
        "n": np.isfinite(y).sum(axis=0)[keep],
        "iqm": band[3, keep] > 0,
    }
