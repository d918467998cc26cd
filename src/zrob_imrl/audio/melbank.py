"""The mel filter bank of onset detection: librosa's, computed without importing librosa.

``librosa.filters.mel(sr=..., n_fft=..., n_mels=..., fmin=..., fmax=..., norm=None)``
(the Slaney mel scale, ``htk=False``) is what the detector has always used.  Importing
librosa's modules behind it costs about 1.1 s of CPU a process (its compiled helpers read
from their caches, its audio back ends), about half of what ``zrob onsets FILE`` takes and
the largest part of a training run's first take, for a (64, 513) array that numpy computes
in a millisecond.  This module does librosa 0.11's arithmetic step for step (the same numpy
operations on the same operands in the same order), so the bank is the same to the bit:
``tests/test_onsets.py`` compares the two over sample rates, FFT sizes, band counts and
band edges.  librosa is ISC licensed; the algorithm is Slaney's Auditory Toolbox mel scale.
"""

from __future__ import annotations

import numpy as np

# the Slaney mel scale: linear below 1 kHz (200/3 Hz a mel), logarithmic above
_F_SP = 200.0 / 3
_MIN_LOG_HZ = 1000.0
_MIN_LOG_MEL = (_MIN_LOG_HZ - 0.0) / _F_SP
_LOGSTEP = np.log(6.4) / 27.0


def hz_to_mel(hz: float) -> np.ndarray:
    """One frequency (Hz) on the Slaney mel scale, as ``librosa.hz_to_mel`` computes a scalar."""
    f = np.asanyarray(hz)
    mels = (f - 0.0) / _F_SP
    if f >= _MIN_LOG_HZ:
        mels = _MIN_LOG_MEL + np.log(f / _MIN_LOG_HZ) / _LOGSTEP
    return mels


def mel_to_hz(mels: np.ndarray) -> np.ndarray:
    """Slaney mels (an array) back to Hz, as ``librosa.mel_to_hz`` computes an array."""
    mels = np.asanyarray(mels)
    freqs = 0.0 + _F_SP * mels
    log_t = mels >= _MIN_LOG_MEL
    freqs[log_t] = _MIN_LOG_HZ * np.exp(_LOGSTEP * (mels[log_t] - _MIN_LOG_MEL))
    return freqs


def mel_filters(sr: float, n_fft: int, n_mels: int, fmin: float, fmax: float) -> np.ndarray:
    """Triangular mel filters, (n_mels, 1 + n_fft // 2) float32, unnormalised (librosa's
    ``norm=None``): band i rises from mel edge i to i + 1 and falls to i + 2."""
    n_mels = int(n_mels)
    weights = np.zeros((n_mels, int(1 + n_fft // 2)), dtype=np.float32)
    fftfreqs = np.fft.rfftfreq(n=n_fft, d=1.0 / sr)
    mel_f = mel_to_hz(np.linspace(hz_to_mel(fmin), hz_to_mel(fmax), n_mels + 2))
    fdiff = np.diff(mel_f)
    ramps = np.subtract.outer(mel_f, fftfreqs)
    for i in range(n_mels):
        lower = -ramps[i] / fdiff[i]
        upper = ramps[i + 2] / fdiff[i + 1]
        weights[i] = np.maximum(0, np.minimum(lower, upper))
    return weights
