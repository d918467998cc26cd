"""Onset detection tuned for robot drumming (the paper's Fig. 8 pipeline, made finer).

The paper's pipeline is: percussive component -> onset strength envelope -> peak
picking.  librosa's defaults for it (HPSS on a 2048-point STFT, 23 ms frames, a 30 ms
wait) merge or miss rebound strokes 35-80 ms apart and quantise time to 23 ms, so:

1. **Spectrogram**: a mel power spectrogram with ~12 ms windows and a ~3 ms hop.
2. **Percussive component**: each band's stationary background (a running minimum over
   ``onsets.background`` seconds) is removed, which takes out motor hum and whine and
   the slowly decaying body of earlier hits, and keeps what rises quickly.
3. **Onset strength**: SuperFlux-style spectral flux of the log (dB) percussive
   spectrogram, ``lag`` frames back against a 3-band maximum filter, averaged over
   bands: the mean rise in dB.
4. **Peak picking**: local maxima at least ``min_gap`` apart whose rise exceeds an
   absolute ``threshold`` and ``spread`` robust deviations (MAD) above the envelope's
   median (so silence and steady noise give nothing) and a fraction
   ``relative`` of the loudest onset's strength (so reverb tails and small clicks
   next to loud hits are ignored).
5. **Timing**: each peak is refined on the waveform: the attack is where the
   high-passed signal's envelope first climbs past 20 % of its rise, searched backwards
   from the local maximum; this times onsets to about a millisecond instead of a frame.
6. **Strength**: the square root of the percussive band power the onset added (its
   frame power times ``1 - 10^(-rise/10)``), so it grows linearly with the hit's
   amplitude and leaves out the tail of the hit before.

``docs/onsets.md`` gives the reasoning and the benchmark figures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from ..config import OnsetConfig
from ..errors import AudioError


@dataclass(frozen=True)
class Onsets:
    """Detected onsets: times (s from the start of the signal) and strengths (amplitude units)."""

    times: np.ndarray
    strengths: np.ndarray

    def __len__(self) -> int:
        return len(self.times)

    def shifted(self, dt: float) -> "Onsets":
        """The same onsets with ``dt`` added to every time (to move into pattern time)."""
        return Onsets(self.times + dt, self.strengths)

    def to_list(self) -> list[dict]:
        return [{"time": float(t), "strength": float(s)} for t, s in zip(self.times, self.strengths)]


EMPTY = Onsets(np.zeros(0), np.zeros(0))


def to_mono(y: np.ndarray) -> np.ndarray:
    """Mix to mono.  Accepts ``(n,)``, librosa's ``(channels, n)`` or sounddevice's ``(n, channels)``."""
    y = np.asarray(y)
    if y.ndim == 1:
        out = y
    elif y.ndim == 2:
        axis = 0 if y.shape[0] <= y.shape[1] else 1
        out = y.mean(axis=axis)
    else:
        raise AudioError(f"audio must be 1-D or 2-D (channels), got shape {y.shape}")
    if not np.issubdtype(out.dtype, np.number):
        raise AudioError(f"audio must be numeric, got {out.dtype}")
    out = out.astype(np.float32, copy=False)
    if not np.all(np.isfinite(out)):
        raise AudioError("audio contains NaN or infinite samples")
    return out


@lru_cache(maxsize=16)
def _frame_setup(sr: int, frame: float, hop: float, n_mels: int, fmin: float, fmax: float):
    import librosa

    n_fft = 1 << max(6, int(round(math.log2(sr * frame))))
    hop_length = max(1, int(round(sr * hop)))
    fb = librosa.filters.mel(sr=sr, n_fft=n_fft, n_mels=n_mels, fmin=fmin,
                             fmax=min(fmax, sr / 2.0), norm=None).astype(np.float32)
    window = np.hanning(n_fft + 1)[:-1].astype(np.float32)
    import scipy.sparse

    return n_fft, hop_length, scipy.sparse.csr_matrix(fb), window


def _mel_power(y: np.ndarray, n_fft: int, hop: int, fb: np.ndarray, window: np.ndarray) -> np.ndarray:
    """Centred-frame mel power spectrogram, (n_mels, frames); frame i is centred at i * hop."""
    pad = n_fft // 2
    # reflect, not zeros: a recording that starts in the middle of a noise or a whine
    # must not "rise" out of silence at its first sample
    yp = np.pad(y, (pad, pad), mode="reflect") if len(y) > pad else np.pad(y, (pad, pad))
    n_frames = 1 + (len(yp) - n_fft) // hop
    frames = np.lib.stride_tricks.as_strided(
        yp, shape=(n_frames, n_fft), strides=(yp.strides[0] * hop, yp.strides[0]))
    import scipy.fft

    spec = scipy.fft.rfft(frames * window, axis=1, workers=1)  # float32 stays complex64
    power = spec.real ** 2 + spec.imag ** 2
    # the mel filter bank is sparse: no BLAS call (whose threads only cost time here)
    return np.asarray(fb @ power.T)


class Envelope(NamedTuple):
    """The onset strength per frame and what it was computed from."""

    env: np.ndarray        # mean dB rise of the most rising bands, per frame
    power: np.ndarray      # percussive mel power, (bands, frames)
    background: np.ndarray  # stationary background power, (bands, frames or 1)
    n_fft: int
    hop: int


def onset_envelope(y: np.ndarray, sr: int, p: OnsetConfig) -> Envelope:
    """Onset strength (mean dB rise per frame), the percussive mel power and its background."""
    import scipy.ndimage as ndi

    n_fft, hop, fb, window = _frame_setup(int(sr), p.frame, p.hop, p.n_mels, p.fmin, p.fmax)
    S = _mel_power(y, n_fft, hop, fb, window)
    # stationary part of each band: running minimum, smoothed, over `background` seconds
    width = max(3, int(round(p.background * sr / hop)) | 1)
    floor = ndi.minimum_filter1d(S, width, axis=1, mode="nearest")
    floor = ndi.uniform_filter1d(floor, width, axis=1, mode="nearest")
    P = np.maximum(S - floor, 0.0)
    # dB over the background (what stays steady rises by nothing), with an absolute
    # floor far below any audible signal (full scale = 0 dB)
    L = 10.0 * np.log10(P + floor + 1e-10 * n_fft)
    Lmax = ndi.maximum_filter1d(L, 3, axis=0, mode="nearest")
    lag = p.lag
    env = np.zeros(S.shape[1], dtype=np.float32)
    if S.shape[1] > lag:
        rise = np.maximum(L[:, lag:] - Lmax[:, :-lag], 0.0)
        k = max(1, int(round(p.top * rise.shape[0])))
        env[lag:] = np.partition(rise, rise.shape[0] - k, axis=0)[-k:].mean(axis=0)
    # the level the stationary background sits at (a running minimum sits below the
    # mean of a fluctuating noise): each band's median over the whole signal
    level = np.median(S, axis=1, keepdims=True)
    return Envelope(env, P, np.maximum(floor, level), n_fft, hop)


def _snr(P: np.ndarray, background: np.ndarray, idx: np.ndarray, p: OnsetConfig) -> np.ndarray:
    """Per onset: mean over the ``top`` bands of the percussive power over the background, dB."""
    after = np.stack([P[:, i:i + p.lag + 2].max(axis=1) for i in idx], axis=1)
    ratio = 10.0 * np.log10((after + 1e-20) / (background[:, idx] + 1e-20))
    k = max(1, int(round(p.top * ratio.shape[0])))
    return np.partition(ratio, ratio.shape[0] - k, axis=0)[-k:].mean(axis=0)


def _threshold(env: np.ndarray, p: OnsetConfig) -> float:
    """The rise a peak needs: the absolute ``threshold``, or more where the envelope is noisy.

    ``median + spread * 1.4826 * MAD`` of the envelope: in steady noise the envelope
    fluctuates around its median, and only rises far outside that spread are onsets.
    """
    if len(env) == 0:
        return p.threshold
    med = float(np.median(env))
    mad = float(np.median(np.abs(env - med)))
    return max(p.threshold, med + p.spread * 1.4826 * mad)


def _peaks(env: np.ndarray, min_frames: int, threshold: float) -> np.ndarray:
    """Indices of local maxima above ``threshold``, greedily kept ``min_frames`` apart by height."""
    if len(env) < 3:
        return np.zeros(0, dtype=int)
    core = env[1:-1]
    cand = np.nonzero((core > threshold) & (core >= env[:-2]) & (core > env[2:]))[0] + 1
    if len(cand) == 0 or min_frames <= 1:
        return cand
    order = cand[np.argsort(-env[cand], kind="stable")]
    taken = np.zeros(len(env), dtype=bool)
    keep = []
    for i in order:
        lo, hi = max(0, i - min_frames + 1), i + min_frames
        if not taken[lo:hi].any():
            keep.append(i)
            taken[i] = True
    return np.sort(np.array(keep, dtype=int))


def _refine(y_hp: np.ndarray, centre: int, n_fft: int, hop: int, lag: int) -> int:
    """Sample where the attack starts, near the frame centred at sample ``centre``."""
    a = max(0, centre - n_fft // 2 - lag * hop)
    b = min(len(y_hp), centre + n_fft // 2)
    if b - a < 8:
        return centre
    seg = y_hp[a:b]
    k = int(np.argmax(seg))
    peak = seg[k]
    base = float(np.min(seg[: k + 1]))
    level = base + 0.2 * (peak - base)
    below = np.nonzero(seg[: k + 1] < level)[0]
    return a + (int(below[-1]) + 1 if len(below) else 0)


def detect_onsets(y: np.ndarray, sr: int, cfg=None) -> Onsets:
    """Detect drum onsets in ``y`` (mono or multichannel) sampled at ``sr`` Hz.

    ``cfg`` may be a full :class:`~zrob_imrl.config.Config`, an
    :class:`~zrob_imrl.config.OnsetConfig` or None (defaults).  Returns
    :class:`Onsets` with times in seconds from the first sample.
    """
    if cfg is None:
        p = OnsetConfig()  # the defaults, without building a whole config per call
    elif isinstance(cfg, OnsetConfig):
        p = cfg
    else:
        p = cfg.onsets
    if not isinstance(sr, (int, np.integer)) or sr < 4000:
        raise AudioError(f"sample rate must be an integer of at least 4000 Hz, got {sr!r}")
    y = to_mono(y)
    if len(y) == 0:
        return EMPTY
    env, P, background, n_fft, hop = onset_envelope(y, int(sr), p)
    min_frames = max(1, int(round(p.min_gap * sr / hop)))
    idx = _peaks(env, min_frames, _threshold(env, p))
    if len(idx) == 0:
        return EMPTY
    # the power the onset added: its frame power less what a rise of env dB implies was
    # there before (the tail of an earlier hit, noise)
    total = P.sum(axis=0)
    after = np.array([total[i:i + p.lag + 2].max() for i in idx])
    added = after * (1.0 - 10.0 ** (-env[idx] / 10.0))
    strengths = np.sqrt(np.maximum(added, 0.0) / (n_fft * n_fft / 8.0))
    # an onset stands out of the stationary background (noise, hum) by min_snr dB in the
    # bands where it stands out most (a hit under a whine is still clear in the others)
    keep = (strengths >= p.relative * strengths.max()) & (_snr(P, background, idx, p) >= p.min_snr)
    idx, strengths = idx[keep], strengths[keep]
    if p.refine:
        import scipy.ndimage as ndi

        y_hp = np.abs(np.diff(y, prepend=y[:1]))
        smooth = max(1, int(round(0.0005 * sr)))
        y_hp = ndi.maximum_filter1d(y_hp, smooth, mode="nearest")
        samples = np.array([_refine(y_hp, int(i) * hop, n_fft, hop, p.lag) for i in idx])
    else:
        samples = idx * hop
    return Onsets(samples.astype(float) / sr, strengths.astype(float))
