"""Curves of long runs drawn from a min/max envelope: bounded points per curve, every spike still visible."""

from __future__ import annotations

import numpy as np

#: Most points a figure's curve gets. A figure is about 1000 pixels wide, so a longer run is drawn from the
#: envelope of buckets of consecutive samples (each bucket's first sample, and the samples where each plotted
#: coordinate is lowest and highest) without a visible difference, while matplotlib's memory and drawing time
#: stay bounded (a run at 1 MHz for 10 s has 10^7 samples: drawn as they are, its figures took over 20 GB).
MAX_CURVE_POINTS = 4000


def envelope_indices(*values: np.ndarray, points: int = MAX_CURVE_POINTS) -> np.ndarray:
    """Sorted sample indices that keep the extremes of every array in ``values``, at most ``points`` of them.

    Parameters
    ----------
    *values : ndarray
        Arrays of one curve sampled alike, shape (K,) each (e.g. t and y, or the two coordinates of a path).
    points : int
        The most indices returned.

    Returns
    -------
    ndarray of int, shape (k,)
        ``arange(K)`` when ``K <= points``; otherwise, per bucket of consecutive samples, its first index and the
        indices of each array's minimum and maximum (NaN and infinite values are never the extremes of a bucket
        that has finite ones), and the last index, so the curve keeps its ends and every peak and dip.
    """
    arrays = [np.asarray(v, dtype=float).ravel() for v in values]
    count = arrays[0].size if arrays else 0
    if count <= points:
        return np.arange(count)
    per_bucket = 1 + 2 * len(arrays)  # its first sample, then a minimum and a maximum per array
    buckets = max(1, (points - 1) // per_bucket)
    size = -(-count // buckets)  # ceil: the last bucket may be shorter
    buckets = -(-count // size)
    starts = np.arange(buckets) * size
    chosen = [starts, np.array([count - 1])]
    for array in arrays:
        finite = np.isfinite(array)
        padded = np.full(buckets * size, np.inf)
        padded[:count] = np.where(finite, array, np.inf)
        chosen.append(starts + np.argmin(padded.reshape(buckets, size), axis=1))
        padded[:count] = np.where(finite, array, -np.inf)
        padded[count:] = -np.inf
        chosen.append(starts + np.argmax(padded.reshape(buckets, size), axis=1))
    return np.unique(np.concatenate(chosen).clip(0, count - 1))


def envelope(*values: np.ndarray, points: int = MAX_CURVE_POINTS) -> tuple[np.ndarray, ...]:
    """``values`` (arrays of one curve, shape (K,) each) at :func:`envelope_indices`: the same arrays for short runs."""
    indices = envelope_indices(*values, points=points)
    return tuple(np.asarray(v)[indices] for v in values)
