"""Paired statistics between two settings run on the same (pattern, seed) pairs.

The tests of docs/experiments.md, on plain arrays (one entry per pair, in the same
order for both settings):

- :func:`mcnemar`: the exact McNemar test on a yes/no outcome per pair, a two-sided
  exact binomial test on the discordant pairs (yes in one setting only);
- :func:`sign_test`: the exact sign test on the per-pair differences, ties dropped;
- :func:`bootstrap_ci`: a percentile bootstrap confidence interval on the difference of
  the means, resampling pairs (seeded, so a report is reproducible);
- :func:`holm`: Holm's step-down adjustment of a family of p-values.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

#: resamples of the pairs in :func:`bootstrap_ci`
RESAMPLES = 10_000


@dataclass(frozen=True)
class McNemar:
    """``b``: pairs with yes in the first setting only, ``c``: in the second only; ``p``: two-sided."""

    b: int
    c: int
    p: float


def _binom_p(k: int, n: int) -> float:
    from scipy.stats import binomtest

    return 1.0 if n == 0 else float(binomtest(k, n, 0.5, alternative="two-sided").pvalue)


def mcnemar(x: Sequence[bool], y: Sequence[bool]) -> McNemar:
    """Exact McNemar test of the paired yes/no outcomes ``x`` and ``y`` (p = 1 without discordant pairs)."""
    x, y = np.asarray(x, bool), np.asarray(y, bool)
    if x.shape != y.shape:
        raise ValueError(f"paired outcomes of different lengths: {len(x)} and {len(y)}")
    b, c = int(np.sum(x & ~y)), int(np.sum(~x & y))
    return McNemar(b, c, _binom_p(b, b + c))


def sign_test(d: Sequence[float]) -> tuple[int, int, float]:
    """Exact two-sided sign test of the per-pair differences ``d`` (zeros dropped):
    (positive differences, negative differences, p)."""
    d = np.asarray(d, float)
    pos, neg = int(np.sum(d > 0)), int(np.sum(d < 0))
    return pos, neg, _binom_p(pos, pos + neg)


def bootstrap_ci(d: Sequence[float], level: float = 0.95, resamples: int = RESAMPLES,
                 seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap CI on the mean of the per-pair differences ``d``, resampling
    the pairs ``resamples`` times with a generator seeded by ``seed``; (nan, nan) without pairs."""
    d = np.asarray(d, float)
    if len(d) == 0:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    means = d[rng.integers(0, len(d), size=(resamples, len(d)))].mean(axis=1)
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(means, [tail, 100 - tail])
    return float(lo), float(hi)


def holm(p: Sequence[float]) -> list[float]:
    """Holm-adjusted p-values, in the order given: the i-th smallest of m is multiplied by
    m - i (i from 0), made non-decreasing in that order, and capped at 1."""
    p = np.asarray(p, float)
    m = len(p)
    order = np.argsort(p, kind="stable")
    adjusted = np.minimum(np.maximum.accumulate((m - np.arange(m)) * p[order]), 1.0)
    out = np.empty(m)
    out[order] = adjusted
    return [float(x) for x in out]
