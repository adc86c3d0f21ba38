"""Metrics over per-step seed statistics (:class:`analysis.loading.SeedStats`).

Notation: ``e_{s,k} = y^d_k - y_{s,k}`` for seed ``s`` at step ``k``; ``mean_s``
and ``std_s`` are over the finite seeds at step ``k``; a window ``W = [a, b)``.

* :func:`window_mae`: ``MAE(W) = mean_{k in W} mean_s |e_{s,k}|``
* :func:`window_rmse`: ``RMSE(W) = sqrt(mean_{k in W} mean_s e_{s,k}^2)``
* :func:`band_width`: ``B(W, x) = mean_{k in W} std_s x_{s,k}`` (the half-width of the paper's
  shaded band)
* :func:`settling_step`: the first ``k`` after which ``m_k = movavg_100(mean_s |e_{s,k}|)``
  stays below a threshold until the end (``None`` if it never does)
* :func:`recovery_steps`: :func:`settling_step` counted from a disturbance step
* :func:`feedback_share`: ``F(W) = mean_{k in W} mean_s |ū - u^f| / mean_{k in W} mean_s |ū|``
* :func:`overshoot`: ``max_{k in W} (mean_s y_{s,k} - y^d_k)``, the seed mean's largest excess over
  the reference
* :func:`signal_mean`: ``mean_{k in W} mean_s x_{s,k}`` of any derived signal
* the number of diverged seeds is :attr:`SeedStats.n_diverged`
"""

from __future__ import annotations

import numpy as np

from .loading import SeedStats

__all__ = [
    "window_mae",
    "window_rmse",
    "band_width",
    "settling_step",
    "recovery_steps",
    "feedback_share",
    "overshoot",
    "signal_mean",
    "final_window",
    "SMOOTHING",
    "INITIAL",
    "TRANSIENT",
    "CONVERGED_FROM",
]

SMOOTHING = 100
"""Window (steps) of the moving average used by :func:`settling_step`."""


INITIAL = (0, 1000)
"""The initial phase of a run (the paper's "initial transient", "first ~1,000 steps")."""
TRANSIENT = (0, 500)
"""Window for "the feedback element matters in the initial transient"."""
CONVERGED_FROM = INITIAL[1]
"""The first step after the initial phase: ESN+FB's applied inputs from here on are the Discussion's
"optimal" distribution, and its training pairs before it are the "early" ones."""


def final_window(stats: SeedStats, fraction: float = 0.2) -> tuple[int, int]:
    """The last ``fraction`` of the run, ``[steps - fraction*steps, steps)``."""
    return (int(round(stats.steps * (1 - fraction))), stats.steps)


def _window(stats: SeedStats, window: tuple[int, int] | None) -> slice:
    lo, hi = window if window is not None else (0, stats.steps)
    return slice(max(lo, 0), min(hi, stats.steps))


def window_mae(stats: SeedStats, window: tuple[int, int] | None = None) -> float:
    """Mean absolute tracking error over ``window`` (all steps if ``None``)."""
    return float(np.nanmean(stats.mean["abs_e"][_window(stats, window)]))


def window_rmse(stats: SeedStats, window: tuple[int, int] | None = None) -> float:
    """Root-mean-square tracking error over ``window``: ``sqrt(mean_k (mean_s e)^2 + (std_s
    e)^2)``."""
    w = _window(stats, window)
    second_moment = stats.mean["e"][w] ** 2 + stats.std["e"][w] ** 2
    return float(np.sqrt(np.nanmean(second_moment)))


def band_width(stats: SeedStats, signal: str = "e", window: tuple[int, int] | None = None) -> float:
    """Mean across-seed standard deviation of ``signal`` over ``window``."""
    return float(np.nanmean(stats.std[signal][_window(stats, window)]))


def _moving_average(x: np.ndarray, n: int) -> np.ndarray:
    if n <= 1 or x.size < n:
        return x.copy()
    c = np.cumsum(np.insert(np.nan_to_num(x, nan=np.inf), 0, 0.0))
    out = (c[n:] - c[:-n]) / n
    return np.concatenate([np.full(n - 1, out[0]), out])


def settling_step(
    stats: SeedStats, threshold: float, start: int = 0, smoothing: int = SMOOTHING
) -> int | None:
    """First step ``k >= start`` after which the smoothed seed-mean ``|e|`` stays below
    ``threshold``."""
    m = _moving_average(stats.mean["abs_e"], smoothing)[start:]
    above = np.flatnonzero(~(m < threshold))
    if above.size == 0:
        return start
    last = int(above[-1]) + 1
    return None if last >= m.size else start + last


def recovery_steps(
    stats: SeedStats, disturbance_step: int, threshold: float, smoothing: int = SMOOTHING
) -> int | None:
    """Steps from ``disturbance_step`` until the smoothed seed-mean ``|e|`` stays below
    ``threshold``."""
    settled = settling_step(stats, threshold, start=disturbance_step, smoothing=smoothing)
    return None if settled is None else settled - disturbance_step


def feedback_share(stats: SeedStats, window: tuple[int, int] | None = None) -> float:
    """Share of the feedback element ``ū - u^f`` in the applied input ``ū`` over ``window``."""
    w = _window(stats, window)
    denom = float(np.nanmean(stats.mean["abs_u_bar"][w]))
    return float(np.nanmean(stats.mean["abs_fb"][w])) / denom if denom > 0 else float("nan")


def overshoot(stats: SeedStats, window: tuple[int, int] | None = None) -> float:
    """Largest excess of the seed-mean output over the reference in ``window`` (all steps if
    ``None``)."""
    w = _window(stats, window)
    return float(np.nanmax(stats.mean["y"][w] - stats.mean["y_ref"][w]))


def signal_mean(stats: SeedStats, signal: str, window: tuple[int, int] | None = None) -> float:
    """Mean over ``window`` of the seed mean of a derived ``signal`` (for example ``abs_fb`` or
    ``u_f``)."""
    return float(np.nanmean(stats.mean[signal][_window(stats, window)]))
