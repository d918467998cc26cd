"""The onset feature vector: the RL state and the internal model's target (paper Eq. 7).

K bins of ``audio.bin`` seconds (default 20 ms) over the pattern window
(``pattern.window``), each holding the strength of the strongest onset that falls in
it, 0 where there is none.  Onsets outside ``[0, window)`` are dropped.  The maximum,
not the sum, keeps a bin's value a loudness (two onsets 20 ms apart land in different
bins at the default width anyway).
"""

from __future__ import annotations

import math

import numpy as np

from ..config import Config
from .onsets import Onsets


def n_bins(cfg: Config) -> int:
    """K, the length of the onset vector."""
    return int(math.ceil(cfg.pattern.window / cfg.audio.bin - 1e-9))


def onset_vector(onsets: Onsets, cfg: Config) -> np.ndarray:
    """Onsets in pattern time -> float32 vector of K bins (see the module docstring)."""
    k = n_bins(cfg)
    out = np.zeros(k, dtype=np.float32)
    if len(onsets) == 0:
        return out
    idx = np.floor(np.asarray(onsets.times) / cfg.audio.bin).astype(int)
    ok = (idx >= 0) & (idx < k)
    np.maximum.at(out, idx[ok], np.asarray(onsets.strengths, dtype=np.float32)[ok])
    return out


def vector_to_onsets(vector: np.ndarray, cfg: Config, floor: float = 0.0) -> Onsets:
    """Bins above ``floor`` back to onsets at the bin centres (to plot a model's prediction)."""
    v = np.asarray(vector, dtype=float)
    idx = np.nonzero(v > floor)[0]
    return Onsets((idx + 0.5) * cfg.audio.bin, v[idx])
