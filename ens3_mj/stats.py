"""Statistics the study, the figures and the reproduction share (one place, no cycle)."""

from __future__ import annotations

import math

import numpy as np


def bootstrap_median(xs: list[float], level: float = 0.90, n: int = 2000, seed: int = 0
                     ) -> tuple[float, float, float]:
    """Median of `xs` and a bootstrap `level` interval of it (seeds resampled with
    replacement `n` times, percentile interval; fixed generator, so reruns agree)."""
    x = np.array([v for v in xs if v == v], dtype=float)
    if not x.size:
        return math.nan, math.nan, math.nan
    rng = np.random.default_rng(seed)
    meds = np.median(x[rng.integers(0, x.size, size=(n, x.size))], axis=1)
    a = (1 - level) / 2
    return float(np.median(x)), float(np.quantile(meds, a)), float(np.quantile(meds, 1 - a))
