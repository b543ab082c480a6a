"""Means over runs and over time batches, series on a common time grid, and the transient.

The rules are in docs/numerics.md#errors and docs/numerics.md#transient-mser: an ensemble's value
is the mean over runs with the error std(ddof=1)/sqrt(runs); a single run's error comes from
consecutive time batches; the steady state starts where the MSER rule cuts the ensemble mean
U_sed(t).  Plain numpy on arrays; no trajectory access.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "MSER_BATCHES",
    "batch_error",
    "ensemble_mean",
    "common_time_grid",
    "ensemble_series",
    "detect_transient",
    "transient_index",
]

#: Batch means of the MSER transient rule (docs/numerics.md#transient-mser).
MSER_BATCHES = 200


def batch_error(batch_values) -> np.ndarray:
    """Standard error of the mean from batch values.

    Parameters
    ----------
    batch_values : array_like, shape (B, ...)
        One value per batch along axis 0.

    Returns
    -------
    ndarray, shape (...)
        std(ddof=1)/sqrt(B); NaN for one batch.
    """
    b = np.asarray(batch_values, dtype=np.float64)
    if b.shape[0] < 2:
        return np.full(b.shape[1:], np.nan)
    return b.std(axis=0, ddof=1) / math.sqrt(b.shape[0])


def ensemble_mean(values, single_run_error=None):
    """Mean over runs and its standard error.

    Parameters
    ----------
    values : array_like, shape (R, ...)
        One value per run along axis 0.
    single_run_error : array_like, shape (...), optional
        The error to give with one run (e.g. from time batches); None: NaN.

    Returns
    -------
    mean : ndarray, shape (...)
    se : ndarray, shape (...)
        std(ddof=1)/sqrt(R) for R >= 2.
    """
    v = np.asarray(values, dtype=np.float64)
    mean = v.mean(axis=0)
    if v.shape[0] >= 2:
        se = v.std(axis=0, ddof=1) / math.sqrt(v.shape[0])
    elif single_run_error is not None:
        se = np.asarray(single_run_error, dtype=np.float64)
    else:
        se = np.full(mean.shape, np.nan)
    return mean, se


def common_time_grid(times: list) -> np.ndarray:
    """The time grid of the run that ends first (all runs are interpolated onto it).

    Parameters
    ----------
    times : list of ndarray, each shape (T_r,)
        Frame times of each run.

    Returns
    -------
    ndarray, shape (T,)
    """
    k = int(np.argmin([t[-1] for t in times]))
    return np.asarray(times[k])


def ensemble_series(times: list, series: list):
    """Ensemble mean and standard error of time series on a common time grid.

    Runs with identical frame times are averaged frame by frame; otherwise each run is linearly
    interpolated onto the grid of the run that ends first (:func:`common_time_grid`).

    Parameters
    ----------
    times : list of ndarray, each shape (T_r,)
        Frame times of each run.
    series : list of array_like, each shape (T_r, G)
        The series of each run.

    Returns
    -------
    t : ndarray, shape (T,)
    mean, se : ndarray, shape (T, G)
        Mean over runs and std(ddof=1)/sqrt(runs) (NaN with one run).
    """
    t = common_time_grid(times)
    cols = []
    for tr, s in zip(times, series):
        s = np.asarray(s)
        if tr.shape[0] >= t.shape[0] and np.allclose(tr[: t.shape[0]], t, rtol=1e-9, atol=1e-12):
            cols.append(s[: t.shape[0]])
        else:
            cols.append(np.stack([np.interp(t, tr, s[:, g]) for g in range(s.shape[1])], axis=1))
    stack = np.stack(cols)  # (R, T, G)
    mean = stack.mean(axis=0)
    if stack.shape[0] >= 2:
        se = stack.std(axis=0, ddof=1) / math.sqrt(stack.shape[0])
    else:
        se = np.full(mean.shape, np.nan)
    return t, mean, se


def detect_transient(t, x, max_fraction: float = 0.5, n_batches: int = MSER_BATCHES) -> float:
    """Start of the steady state of a series by the MSER rule (docs/numerics.md#transient-mser).

    The series is cut into about ``n_batches`` batch means y_j; the truncation point d minimises
    MSER(d) = sum_{j>=d} (y_j - mean(y_d:))^2 / (n - d)^2 (the squared standard error of the
    remaining mean), over d up to ``max_fraction`` of the run.  Deleting the transient lowers it
    (the remaining data sit closer to their mean), deleting steady data raises it (fewer samples).

    Parameters
    ----------
    t : array_like, shape (T,)
        Times.
    x : array_like, shape (T,)
        The series (the ensemble mean U_sed(t) of the whole suspension).
    max_fraction : float
        The largest fraction of the run that may be cut.
    n_batches : int
        About this many batch means.

    Returns
    -------
    float
        The time t[d * batch], in the units of ``t`` (t[0] for fewer than 4 points).
    """
    x = np.asarray(x, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    n = x.shape[0]
    if n < 4:
        return float(t[0])
    b = max(1, n // n_batches)
    nb = n // b
    y = x[: nb * b].reshape(nb, b).mean(axis=1)
    s1 = np.cumsum(y[::-1])[::-1]  # sum_{j>=d} y_j
    s2 = np.cumsum((y * y)[::-1])[::-1]
    cnt = nb - np.arange(nb)
    sse = s2 - s1 * s1 / cnt
    mser = sse / cnt**2
    dmax = max(1, int(max_fraction * nb))
    d = int(np.argmin(mser[:dmax]))
    return float(t[d * b])


def transient_index(t, t0: float) -> int:
    """First frame at or after a time.

    Parameters
    ----------
    t : array_like, shape (T,)
        Increasing frame times.
    t0 : float
        The time (same units), with a relative slack of 1e-12 against round-off.

    Returns
    -------
    int
        The first index with t >= t0 (T if none).
    """
    return int(np.searchsorted(np.asarray(t), t0 - 1e-12 * max(1.0, abs(t0)), side="left"))
