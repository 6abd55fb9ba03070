"""Statistics over seeds: the percentile-bootstrap CI of a mean and mean curves with bootstrap bands."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np

__all__ = ["bootstrap_ci", "curve_band"]


def bootstrap_ci(
    values: Iterable[float | None], n_resamples: int = 2000, alpha: float = 0.05, seed: int = 0
) -> tuple[float, float, float]:
    """Mean and percentile-bootstrap ``1 - alpha`` confidence interval of the mean: ``(mean, lo, hi)``.

    Non-finite values (None, NaN, inf) are dropped first. One value gives ``lo = hi = mean``; no value gives
    ``(nan, nan, nan)``. The interval is widened to contain the mean if resampling round-off puts it outside.
    Deterministic for a given ``seed``.
    """
    x = np.asarray([np.nan if v is None else float(v) for v in values], dtype=float).ravel()
    x = x[np.isfinite(x)]
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    m = float(x.mean())
    if x.size == 1 or np.all(x == x[0]):
        return (m, m, m)
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, x.size, size=(int(n_resamples), x.size))].mean(axis=1)
    lo, hi = np.quantile(means, [alpha / 2, 1 - alpha / 2])
    return (m, min(float(lo), m), max(float(hi), m))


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


def curve_band(
    curves: Sequence[np.ndarray],
    n_points: int = 200,
    smooth: int = 1,
    n_resamples: int = 2000,
    alpha: float = 0.05,
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """Mean and bootstrap band of several ``[n, 2]`` ``(step, value)`` curves (one per seed).

    Each curve (non-finite rows dropped, optionally smoothed by a trailing ``smooth``-point moving average)
    is linearly interpolated onto a common grid of at most ``n_points`` steps spanning all curves; outside
    its own step range a curve is missing, so each grid point averages the seeds that cover it.

    Returns ``{"x", "mean", "lo", "hi", "n"}``, 1-D arrays of one length (``n``: seeds per point); empty
    arrays when no curve has a finite point.
    """
    cs = _clean(curves, smooth)
    empty = np.zeros(0)
    if not cs:
        return {"x": empty, "mean": empty, "lo": empty, "hi": empty, "n": empty.astype(int)}
    x0, x1 = min(c[0, 0] for c in cs), max(c[-1, 0] for c in cs)
    g = max(2, min(int(n_points), max(len(c) for c in cs)))
    grid = np.linspace(x0, x1, g) if x1 > x0 else np.array([x0])
    y = np.full((len(cs), grid.size), np.nan)
    for i, c in enumerate(cs):
        inside = (grid >= c[0, 0] - 1e-9) & (grid <= c[-1, 0] + 1e-9)
        y[i, inside] = np.interp(grid[inside], c[:, 0], c[:, 1])
    stats = [bootstrap_ci(y[:, j], n_resamples, alpha, seed) for j in range(grid.size)]
    keep = np.array([math.isfinite(s[0]) for s in stats])
    arr = np.array(stats, dtype=float).reshape(-1, 3)
    return {
        "x": grid[keep],
        "mean": arr[keep, 0],
        "lo": arr[keep, 1],
        "hi": arr[keep, 2],
        "n": np.isfinite(y).sum(axis=0)[keep],
    }
