"""Onset detection tuned for robot drumming (the paper's Fig. 8 pipeline, made finer).

The paper's pipeline is: percussive component -> onset strength envelope -> peak
picking.  librosa's defaults for it (HPSS on a 2048-point STFT, 23 ms frames, a 30 ms
wait) merge or miss rebound strokes 35-80 ms apart and quantise time to 23 ms, so:

1. **Spectrogram**: a mel power spectrogram with ~23 ms windows and a ~3 ms hop (the
   longer window averages out the snare wires' fluctuation, against which a rebound's
   slow 10-15 ms energy buildup is measured).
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
   next to loud hits are ignored).  Or, with ``method: learned``, every peak over
   ``candidate_threshold`` goes to the onset model (``onset_model.py``), which keeps
   the strokes' peaks and predicts each stroke's onset; the peaks' votes within 8 ms
   are one onset.  A take in digital silence is heard by it over a noise floor
   (:func:`with_noise_floor`).
5. **Timing**: each peak is placed within its frame by a fine flux (the same measure
   on half-frame windows every millisecond), then, where the attack is visible in the
   waveform, at the sample where the high-passed envelope first climbs past 20 % of
   its rise; a quiet rebound on a tail, invisible there, is put ``soft_lead`` before
   the fine flux peak.  Onsets that refining moved within ``min_gap`` of a stronger
   one are dropped.
6. **Strength**: the square root of the percussive band power the onset added (its
   frame power times ``1 - 10^(-rise/10)``), so it grows linearly with the hit's
   amplitude and leaves out the tail of the hit before.

``docs/onsets.md`` gives the reasoning and the benchmark figures.  The pieces that work
on small arrays run as compiled kernels (``kernels.py``) that do the same floating-point
operations in the same order as their numpy/scipy forms, which ``plain=True`` runs
instead (``docs/performance.md``).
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


#: Digital silence (docs/onsets.md, "Digital silence"): a run of at least ``DIGITAL_SILENCE``
#: seconds at or under one step of 24-bit audio.  No microphone gives it (its own and the
#: room's noise are always there); a rendered, trimmed or gated file does.  Between exact
#: zeros the learned model's features (dB against the level before a peak) sit at the
#: absolute floor, where a model can take a sharp stroke for a servo click or a click for a
#: stroke (both have been shipped: recipe 7 and recipe 8); over a noise floor every model
#: shipped tells them apart.  So the learned detector hears such a take over a white noise
#: floor ``NOISE_FLOOR_DB`` under its peak sample (fixed seed: the same take, the same
#: onsets), and a take without digital silence exactly as it is.
DIGITAL_SILENCE = 0.010
SILENT_LEVEL = 2.0 ** -23
NOISE_FLOOR_DB = 50.0
_FLOOR_SEED = 0x5111E


def has_digital_silence(y: np.ndarray, sr: int) -> bool:
    """Whether mono ``y`` holds ``DIGITAL_SILENCE`` seconds in a row at or under ``SILENT_LEVEL``."""
    return _silent_run(np.abs(y), sr)


def _silent_run(magnitude: np.ndarray, sr: int) -> bool:
    n = max(1, int(round(DIGITAL_SILENCE * sr)))
    quiet = magnitude <= SILENT_LEVEL
    if np.count_nonzero(quiet) < n:   # a take with a floor of its own: one pass, no more
        return False
    loud = np.flatnonzero(~quiet)
    gaps = np.diff(np.concatenate(([-1], loud, [len(magnitude)]))) - 1   # quiet samples between loud ones
    return bool(gaps.max() >= n)


def with_noise_floor(y: np.ndarray, sr: int) -> np.ndarray:
    """Mono float32 ``y`` as the learned detector hears it: over a white noise floor
    ``NOISE_FLOOR_DB`` under its peak sample if it holds digital silence (and something louder:
    silence alone stays silence), else ``y`` itself, the very array."""
    if len(y) == 0:
        return y
    magnitude = np.abs(y)
    peak = float(magnitude.max())
    if peak <= SILENT_LEVEL or not _silent_run(magnitude, sr):
        return y
    noise = np.random.default_rng(_FLOOR_SEED).standard_normal(len(y), dtype=np.float32)
    return y + noise * np.float32(peak * 10.0 ** (-NOISE_FLOOR_DB / 20.0))


@lru_cache(maxsize=16)
def _frame_setup(sr: int, frame: float, hop: float, n_mels: int, fmin: float, fmax: float):
    from .melbank import mel_filters  # librosa's bank, bit for bit, without importing librosa

    n_fft = 1 << max(6, int(round(math.log2(sr * frame))))
    hop_length = max(1, int(round(sr * hop)))
    fb = mel_filters(sr, n_fft, n_mels, fmin, min(fmax, sr / 2.0))
    window = np.hanning(n_fft + 1)[:-1].astype(np.float32)
    import scipy.sparse

    return n_fft, hop_length, scipy.sparse.csr_matrix(fb), window


# frames per block of the compiled STFT: a block's frames and spectrum (2 x 256 kB at
# 1024 points) stay in the cache from the windowing to the filter bank
STFT_BLOCK = 64


def _mel_power(y: np.ndarray, n_fft: int, hop: int, fb, window: np.ndarray, plain: bool = False,
               keep: list | None = None) -> np.ndarray:
    """Centred-frame mel power spectrogram, (n_mels, frames); frame i is centred at i * hop.

    ``plain=False`` windows, transforms and filters ``STFT_BLOCK`` frames at a time, with
    the power and the filter bank in one compiled pass (``kernels.mel_power``): each
    frame's spectrum is computed on its own either way, and the kernels do the plain
    form's operations in its order, so the values are the same.  ``keep``: a list that the
    spectra's bins the filter bank reads (frames x bins, ``Spectra``) are appended to, for
    :func:`phase_deviation`.
    """
    import scipy.fft

    pad = n_fft // 2
    # reflect, not zeros: a recording that starts in the middle of a noise or a whine
    # must not "rise" out of silence at its first sample
    yp = np.pad(y, (pad, pad), mode="reflect") if len(y) > pad else np.pad(y, (pad, pad))
    n_frames = 1 + (len(yp) - n_fft) // hop
    if keep is not None:
        lo, hi = int(fb.indices.min()), int(fb.indices.max()) + 1
        Z = None
    if not plain:
        from .kernels import mel_power, windowed_frames

        S = np.empty((fb.shape[0], n_frames), dtype=np.float32)
        block = np.empty((min(STFT_BLOCK, n_frames), n_fft), dtype=np.float32)
        for first in range(0, n_frames, STFT_BLOCK):
            count = min(STFT_BLOCK, n_frames - first)
            windowed_frames(yp, first, count, n_fft, hop, window, block)
            spec = scipy.fft.rfft(block[:count], axis=1, workers=1)
            mel_power(spec, fb.indptr, fb.indices, fb.data, S, first)
            if keep is not None:
                if Z is None:
                    Z = np.empty((n_frames, hi - lo), dtype=spec.dtype)
                Z[first:first + count] = spec[:, lo:hi]
        if keep is not None:
            keep.append(Spectra(Z, lo, fb, n_fft))
        return S
    frames = np.lib.stride_tricks.as_strided(
        yp, shape=(n_frames, n_fft), strides=(yp.strides[0] * hop, yp.strides[0]))
    spec = scipy.fft.rfft(frames * window, axis=1, workers=1)  # float32 stays complex64
    if keep is not None:
        keep.append(Spectra(np.ascontiguousarray(spec[:, lo:hi]), lo, fb, n_fft))
    power = spec.real ** 2 + spec.imag ** 2
    # the mel filter bank is sparse: no BLAS call (whose threads only cost time here)
    return np.asarray(fb @ power.T)


def phase_deviation(y: np.ndarray, sr: int, p: OnsetConfig, plain: bool = False) -> np.ndarray:
    """Per mel band and frame, how much of the spectrum its phase and level did not predict,
    in dB against the frame before: ``10 log10(sum |X_n - X^_n|^2 / sum |X_{n-1}|^2)``, with
    ``X^_n = |X_{n-1}| exp(j (2 phi_{n-1} - phi_{n-2}))`` (the complex-domain onset measure of
    Duxbury, Bello and others), summed through the detector's mel filter bank.

    A ringing mode advances its phase by the same step every frame and is predicted (under
    -20 dB, whether its level beats by a few dB or not); noise much less well (about -7 dB:
    the frames overlap by seven eighths); a new stroke starts the drum's modes again at a
    phase of their own, a rebound too when it is under the tail's level (feature version 4,
    docs/onsets.md, "The phase of the tail").  The same frames as ``onset_envelope``'s, from
    the same float32 spectra (``kernels.phase_deviation_mel``; ``plain=True``: numpy's
    reference form, the same bits); only version-4 models read it."""
    n_fft, hop, fb, window = _frame_setup(int(sr), p.frame, p.hop, p.n_mels, p.fmin, p.fmax)
    keep: list = []
    _mel_power(y, n_fft, hop, fb, window, plain, keep=keep)
    return deviation_db(keep[0], plain=plain)


class Spectra(NamedTuple):
    """A signal's STFT kept for :func:`phase_deviation`: the bins ``lo ..`` that the mel bank reads."""

    Z: np.ndarray   # frames x bins, complex
    lo: int
    fb: object      # the mel filter bank (CSR)
    n_fft: int


def deviation_db(sp: Spectra, needed: np.ndarray | None = None, plain: bool = False) -> np.ndarray:
    """:func:`phase_deviation` (mel bands x frames, dB) from kept spectra, on the frames ``needed``
    (bool per frame; every frame if None; the others are 0): a version-4 model reads only the
    frames of its candidates' patches (``onset_model.patch_frames``), about half of a take's.
    ``plain=True``: the sums by :func:`_deviation_sums_plain` instead of the compiled kernel."""
    n = sp.Z.shape[0]
    needed = np.ones(n, dtype=bool) if needed is None else needed
    eps = np.float32(1e-10 * sp.n_fft)
    if plain:
        dev, prev = _deviation_sums_plain(sp.Z, needed, sp.lo, sp.fb)
        # on every frame at once: a frame not needed has dev = prev = 0, so its ratio is
        # exactly 1 and its value 0; cheaper than gathering and scattering the needed ones
        return 10.0 * np.log10((dev + eps) / (prev + eps))
    from .kernels import phase_deviation_mel

    # the kernel writes the same ratio, on the needed frames only (a contiguous array, as the
    # plain form's); numpy's log10 of it, as there, and 0 on the other frames
    ratio = np.empty((sp.fb.shape[0], int(np.count_nonzero(needed))), dtype=np.float32)
    phase_deviation_mel(sp.Z, needed, sp.lo, sp.fb.indptr, sp.fb.indices, sp.fb.data, eps, ratio)
    np.log10(ratio, out=ratio)
    np.multiply(ratio, 10.0, out=ratio)
    if ratio.shape[1] == n:
        return ratio
    out = np.zeros((sp.fb.shape[0], n), dtype=np.float32)
    out[:, needed] = ratio
    return out


def _deviation_sums_plain(Z: np.ndarray, needed: np.ndarray, lo: int, fb) -> tuple[np.ndarray, np.ndarray]:
    """The reference form of ``kernels.phase_deviation_mel`` in numpy: frame by frame over each
    run of needed frames (started two frames early), every bin at once in float32, then the
    run's bins through the filter bank (scipy's CSR product, which adds each band's terms in CSR
    order from zero).  Returns ``(dev, prev)``, bands x frames, 0 on the frames not needed."""
    n, nb = Z.shape
    dev = np.zeros((fb.shape[0], n), dtype=np.float32)
    prev = np.zeros_like(dev)
    xr_all, xi_all = np.ascontiguousarray(Z.real), np.ascontiguousarray(Z.imag)
    zero, one = np.float32(0.0), np.float32(1.0)
    runs = np.flatnonzero(np.diff(np.concatenate([[0], needed.astype(np.int8), [0]])))
    for f, end in zip(runs[::2], runs[1::2]):
        a_r = a_i = p_r = p_i = u_r = u_i = np.zeros(nb, dtype=np.float32)
        D = np.zeros((end - f, fb.shape[1]), dtype=np.float32)
        R = np.zeros_like(D)
        for g in range(max(0, f - 2), end):
            xr, xi = xr_all[g], xi_all[g]
            m0 = xr * xr + xi * xi
            if g >= f:
                if g >= 2:
                    er = xr - (a_r * p_r - a_i * p_i)
                    ei = xi - (a_r * p_i + a_i * p_r)
                    D[g - f, lo:lo + nb] = er * er + ei * ei
                else:
                    D[g - f, lo:lo + nb] = m0
                R[g - f, lo:lo + nb] = m0 if g == 0 else a_r * a_r + a_i * a_i
            pos = m0 > zero
            with np.errstate(divide="ignore", invalid="ignore"):
                inv = np.where(pos, one / np.sqrt(m0), zero)
                vr, vi = np.where(pos, xr * inv, zero), np.where(pos, xi * inv, zero)
            p_r, p_i = vr * u_r + vi * u_i, vi * u_r - vr * u_i
            u_r, u_i, a_r, a_i = vr, vi, xr, xi
        dev[:, f:end] = np.asarray(fb @ D.T)
        prev[:, f:end] = np.asarray(fb @ R.T)
    return dev, prev


def _flux(L: np.ndarray, lag: int, top: float, plain: bool = False) -> np.ndarray:
    """Per frame from ``lag`` on: the mean rise (dB) of the ``top`` fraction of bands rising
    most, each band against the 3-band maximum ``lag`` frames before (SuperFlux)."""
    if plain:
        import scipy.ndimage as ndi

        Lmax = ndi.maximum_filter1d(L, 3, axis=0, mode="nearest")
        rise = np.maximum(L[:, lag:] - Lmax[:, :-lag], 0.0)
    else:
        from .kernels import band_rise

        rise = band_rise(L, lag)
    k = max(1, int(round(top * rise.shape[0])))
    return np.partition(rise, rise.shape[0] - k, axis=0)[-k:].mean(axis=0)


class Envelope(NamedTuple):
    """The onset strength per frame and what it was computed from."""

    env: np.ndarray        # mean dB rise of the most rising bands, per frame
    power: np.ndarray      # percussive mel power, (bands, frames)
    background: np.ndarray  # stationary background power, (bands, frames or 1)
    n_fft: int
    hop: int


def onset_envelope(y: np.ndarray, sr: int, p: OnsetConfig, plain: bool = False) -> Envelope:
    """Onset strength (mean dB rise per frame), the percussive mel power and its background.

    ``plain=True`` computes it with numpy and scipy only (the reference); the default
    runs the STFT's power and filter bank, the running minimum, the percussive level,
    the band flux and the band medians as compiled kernels (``kernels.py``) that give
    the same bits.
    """
    return _envelope(y, sr, p, plain)[0]


def _envelope(y: np.ndarray, sr: int, p: OnsetConfig, plain: bool = False,
              deviation: bool = False) -> tuple[Envelope, Spectra | None]:
    """:func:`onset_envelope` and, with ``deviation``, the spectra :func:`phase_deviation` is
    computed from (``Spectra``: the same STFT)."""
    import scipy.ndimage as ndi

    n_fft, hop, fb, window = _frame_setup(int(sr), p.frame, p.hop, p.n_mels, p.fmin, p.fmax)
    keep: list | None = [] if deviation else None
    S = _mel_power(y, n_fft, hop, fb, window, plain, keep)
    dev = keep[0] if keep else None
    # stationary part of each band: running minimum, smoothed, over `background` seconds
    width = max(3, int(round(p.background * sr / hop)) | 1)
    if plain:
        floor = ndi.minimum_filter1d(S, width, axis=1, mode="nearest")
    else:
        from .kernels import running_min

        floor = running_min(S, width)
    floor = ndi.uniform_filter1d(floor, width, axis=1, mode="nearest")
    # dB over the background (what stays steady rises by nothing), with an absolute
    # floor far below any audible signal (full scale = 0 dB)
    if plain:
        P = np.maximum(S - floor, 0.0)
        L = 10.0 * np.log10(P + floor + 1e-10 * n_fft)
    else:
        from .kernels import percussive

        P, L = percussive(S, floor, 1e-10 * n_fft)
        L = 10.0 * np.log10(L, out=L)
    env = np.zeros(S.shape[1], dtype=np.float32)
    if S.shape[1] > p.lag:
        env[p.lag:] = _flux(L, p.lag, p.top, plain)
    # the level the stationary background sits at (a running minimum sits below the
    # mean of a fluctuating noise): each band's median over the whole signal
    level = np.median(S, axis=1, keepdims=True) if plain else _band_medians(S)
    return Envelope(env, P, np.maximum(floor, level), n_fft, hop), dev


def _band_medians(x: np.ndarray) -> np.ndarray:
    """``np.median(x, axis=1, keepdims=True)`` for a 2-D array without NaN, by one
    ``np.partition`` (numpy 2's vectorised selection: a quarter of the time of a compiled
    quickselect, and of ``np.median``'s checks around the same partition).  The middle
    order statistic is exact; it is then averaged as ``np.median`` does (``np.mean`` of the
    middle one or two, a sum from zero: ``(0 + a + b) / 2`` in the array's precision, so
    even a -0.0 comes out as numpy's +0.0)."""
    h = x.shape[1] // 2
    zero = x.dtype.type(0)
    if x.shape[1] % 2:
        return zero + np.partition(x, h, axis=1)[:, h:h + 1]
    part = np.partition(x, (h - 1, h), axis=1)
    return (zero + part[:, h - 1:h] + part[:, h:h + 1]) / x.dtype.type(2)


def _window_max(x: np.ndarray, idx: np.ndarray, width: int, plain: bool = False) -> np.ndarray:
    """``x[..., i:i + width].max(axis=-1)`` for every ``i`` in ``idx`` (the window cut at the
    end of ``x``), as one vectorised gather (or a compiled loop): the same values as the
    loop over ``idx``."""
    if not plain:
        from .kernels import window_max

        x2 = x.reshape(-1, x.shape[-1])
        return window_max(x2, np.asarray(idx, dtype=np.int64), width).reshape(*x.shape[:-1], len(idx))
    pad = np.full((*x.shape[:-1], width - 1), -np.inf, dtype=x.dtype)
    windows = np.lib.stride_tricks.sliding_window_view(np.concatenate([x, pad], axis=-1), width, axis=-1)
    return windows[..., idx, :].max(axis=-1)


def _snr(P: np.ndarray, background: np.ndarray, idx: np.ndarray, p: OnsetConfig,
         plain: bool = False) -> np.ndarray:
    """Per onset: mean over the ``top`` bands of the percussive power over the background, dB."""
    after = _window_max(P, idx, p.lag + 2, plain)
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


def _inside(idx: np.ndarray, hop: int, n_fft: int, n: int) -> np.ndarray:
    """Mask of the frames whose window ends inside the signal (or the signal is shorter than one).

    Past the last sample the frame sees the reflected padding, where a steady whine's
    waveform has a kink: a broadband click that is not an onset.
    """
    if n <= n_fft:
        return np.ones(len(idx), dtype=bool)
    return idx * hop + n_fft // 2 <= n + hop


# the fine flux that places an onset within its frame: windows of half the frame, a
# 1 ms hop, each compared with the one FINE_LAG before it (like the coarse envelope,
# but on a millisecond grid)
FINE_HOP = 0.001
FINE_LAG = 0.005
# where the waveform's attack is looked for around the fine flux peak
ATTACK_SEARCH = 0.004
# and around the onset model's prediction (its error on audio unlike its training's)
LEARNED_SEARCH = 0.006


class Waveform(NamedTuple):
    """What the timing step needs of the signal: the signal, and its high-passed envelope
    where it is looked at."""

    y: np.ndarray       # the mono signal
    sr: int
    plain: bool = False  # the envelope by numpy and scipy (the reference), or compiled

    def hp(self, a: int, b: int) -> np.ndarray:
        """The high-passed envelope (0.5 ms max filter of ``|diff(y)|``) on samples ``[a, b)``.

        Computed on the segment and a filter width either side of it only: the timing
        step looks at a few windows of 12 ms, not at the whole take (0.8 ms a take
        saved).  Equal to the whole-signal filter sliced at ``[a, b)``, bit for bit: a
        maximum is exact, and inside the margin no sample sees the segment's ends.
        """
        import scipy.ndimage as ndi

        n = len(self.y)
        a, b = max(0, a), min(n, b)
        width = max(1, int(round(0.0005 * self.sr)))
        lo, hi = max(0, a - width), min(n, b + width)
        if not self.plain:
            from .kernels import high_pass_envelope

            return high_pass_envelope(self.y, a, max(a, b), lo, hi, width)
        if lo == 0:
            d = np.abs(np.diff(self.y[:hi], prepend=self.y[:1]))
        else:  # |y[i] - y[i-1]| from i = lo on
            d = np.abs(np.diff(self.y[lo - 1:hi]))
        return ndi.maximum_filter1d(d, width, mode="nearest")[a - lo:b - lo]


def _waveform(y: np.ndarray, sr: int, plain: bool = False) -> Waveform:
    return Waveform(y, sr, plain)


def _fine_peak(w: Waveform, a: int, b: int, p: OnsetConfig) -> tuple[int, float] | None:
    """Sample (a fine frame's centre) in ``[a, b]`` where the fine multiband flux peaks, and its rise (dB).

    The same measure as the coarse envelope (mean dB rise of the most rising mel bands)
    on half-frame windows every millisecond: it finds a rebound's 1-3 dB rise on a
    snare's tail where the broadband waveform shows nothing, to a few milliseconds.
    None if the signal is too short for it.
    """
    return _fine_peaks(w, [(a, b)], p)[0]


def _fine_peaks(w: Waveform, spans: list[tuple[int, int]], p: OnsetConfig) -> list[tuple[int, float] | None]:
    """:func:`_fine_peak` for each span ``(a, b)``, with one FFT, one filter-bank product
    and one flux for the frames of all spans (a take's onsets are refined together).

    Each frame's spectrum, mel power and level are computed on their own (row by row,
    column by column), and each flux column compares a frame with the one ``lag``
    before it in the same span (a span's first ``lag`` columns, which would reach into
    the span before, are not used), so batching changes no value; the peak is taken
    per span.
    """
    import scipy.fft

    n_fft, hop, fb, window = _frame_setup(w.sr, p.frame / 2.0, FINE_HOP, p.n_mels // 2, p.fmin, p.fmax)
    lag = max(1, int(round(FINE_LAG / FINE_HOP)))
    per_span = []
    for a, b in spans:
        centres = np.arange(a - lag * hop, b + 1, hop)
        per_span.append(centres[(centres >= n_fft // 2) & (centres + n_fft // 2 <= len(w.y))])
    used = [c for c in per_span if len(c) > lag]
    if not used:
        return [None] * len(spans)
    centres_all = np.concatenate(used)
    if w.plain:
        frames = w.y[centres_all[:, None] + np.arange(-(n_fft // 2), n_fft // 2)[None, :]]
        spec = scipy.fft.rfft(frames * window, axis=1, workers=1)
        mel = np.asarray(fb @ (spec.real ** 2 + spec.imag ** 2).T)
    else:
        from .kernels import frames_at, mel_power

        spec = scipy.fft.rfft(frames_at(w.y, centres_all - n_fft // 2, window), axis=1, workers=1)
        mel = np.empty((fb.shape[0], len(spec)), dtype=np.float32)
        mel_power(spec, fb.indptr, fb.indices, fb.data, mel, 0)
    env_all = _flux(10.0 * np.log10(mel + 1e-10 * n_fft), lag, p.top, w.plain)
    out: list[tuple[int, float] | None] = []
    start = 0
    for centres in per_span:
        if len(centres) <= lag:
            out.append(None)
            continue
        env = env_all[start:start + len(centres) - lag]
        start += len(centres)
        best = int(np.argmax(env))
        out.append((int(centres[lag:][best]), float(env[best])))
    return out


def _attack(w: Waveform, a: int, b: int, contrast: float) -> int | None:
    """Sample in ``[a, b)`` where the high-passed envelope first climbs past 20 % of its rise.

    Searched backwards from the envelope's maximum.  None if that maximum stands less
    than ``contrast`` dB above the lowest level before it: then the attack is not
    visible in the waveform (a quiet rebound on a loud tail, a hit in noise).
    """
    a, b = max(0, a), min(len(w.y), b)
    if b - a < 8:
        return None
    seg = w.hp(a, b)
    if not w.plain:
        from .kernels import attack_levels

        k, base32, last = attack_levels(seg)
        peak, base = float(seg[k]), float(base32)
        if 20.0 * math.log10((peak + 1e-12) / (base + 1e-12)) < contrast:
            return None
        return a + last + 1
    k = int(np.argmax(seg))
    peak = float(seg[k])
    base = float(np.min(seg[: k + 1]))
    if 20.0 * math.log10((peak + 1e-12) / (base + 1e-12)) < contrast:
        return None
    below = np.nonzero(seg[: k + 1] < base + 0.2 * (peak - base))[0]
    return a + (int(below[-1]) + 1 if len(below) else 0)


def _visible_attack(w: Waveform, a: int, b: int, rise: float, p: OnsetConfig) -> int | None:
    """The attack's sample in ``[a, b)`` if the waveform shows it (``attack_contrast``), or
    wherever the fine flux rose by ``sharp_rise`` or more: a sharp rise is an attack even
    where noise hides it in the waveform's contrast."""
    return _attack(w, a, b, 0.0 if rise >= p.sharp_rise else p.attack_contrast)


def _refine(w: Waveform, centre: int, n_fft: int, hop: int, p: OnsetConfig) -> int:
    """Sample where the attack starts, for the envelope peak at the frame centred at ``centre``.

    Two steps.  The fine flux peak places the onset within the frame's window (a sharp
    attack peaks the coarse envelope as soon as it enters the window's leading edge, a
    slow rebound on a tail only once it fills it).  Around that peak the waveform gives
    the exact sample if the attack is visible in it (``attack_contrast``, or a fine rise
    of ``sharp_rise``, which white noise cannot hide from the bands); otherwise the
    onset is put ``soft_lead`` before the fine peak, which is how long a rebound's
    energy takes to build up on a tail.
    """
    a = centre - n_fft // 2 - p.lag * hop
    b = centre + n_fft // 2
    found = _fine_peak(w, max(0, a), min(len(w.y), b), p)
    if found is None:
        exact = _attack(w, a, b, 0.0)
        return centre if exact is None else exact
    fine, rise = found
    search = int(round(ATTACK_SEARCH * w.sr))
    exact = _visible_attack(w, fine - search, fine + search, rise, p)
    if exact is not None:
        return exact
    return max(0, fine - int(round(p.soft_lead * w.sr)))


def detect_onsets(y: np.ndarray, sr: int, cfg=None, *, plain: bool = False, model=None) -> Onsets:
    """Detect drum onsets in ``y`` (mono or multichannel) sampled at ``sr`` Hz.

    ``cfg`` may be a full :class:`~zrob_imrl.config.Config`, an
    :class:`~zrob_imrl.config.OnsetConfig` or None (defaults).  Returns
    :class:`Onsets` with times in seconds from the first sample.  ``plain=True`` runs
    the numpy/scipy reference forms of the pieces that otherwise run as compiled
    kernels (``kernels.py``): the same onsets, bit for bit, about twice the time.
    ``model``: an :class:`~zrob_imrl.audio.onset_model.OnsetModel` for ``method: learned``
    in place of the config's (``onsets.model``: the shipped one unless a drum was calibrated).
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
    if p.method == "learned":
        from .onset_model import default_model, model_for

        y = with_noise_floor(y, int(sr))
        if model is None:
            model = model_for(p.model) if p.model else default_model()
        (env, P, background, n_fft, hop), deviation = _envelope(y, int(sr), p, plain, model.version == 4)
        samples, strengths = _learned(y, int(sr), env, P, background, n_fft, hop, p, plain, model, deviation)
    else:
        env, P, background, n_fft, hop = onset_envelope(y, int(sr), p, plain)
        samples, strengths = _rules(y, int(sr), env, P, background, n_fft, hop, p, plain)
    return Onsets(samples.astype(float) / sr, strengths.astype(float))


def _strengths(env: np.ndarray, P: np.ndarray, idx: np.ndarray, n_fft: int, lag: int,
               plain: bool = False) -> np.ndarray:
    """The square root of the power each onset added: its frame power less what a rise of
    env dB implies was there before (the tail of an earlier hit, noise)."""
    after = _window_max(P.sum(axis=0), idx, lag + 2, plain) if len(idx) else np.zeros(0)
    added = after * (1.0 - 10.0 ** (-env[idx] / 10.0))
    return np.sqrt(np.maximum(added, 0.0) / (n_fft * n_fft / 8.0))


def _rules(y: np.ndarray, sr: int, env: np.ndarray, P: np.ndarray, background: np.ndarray,
           n_fft: int, hop: int, p: OnsetConfig, plain: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Hand-set peak picking (``method: rules``): thresholds, then the two-step timing."""
    min_frames = max(1, int(round(p.min_gap * sr / hop)))
    idx = _peaks(env, min_frames, _threshold(env, p))
    idx = idx[_inside(idx, hop, n_fft, len(y))]
    if len(idx) == 0:
        return np.zeros(0, dtype=int), np.zeros(0)
    strengths = _strengths(env, P, idx, n_fft, p.lag, plain)
    # an onset stands out of the stationary background (noise, hum) by min_snr dB in the
    # bands where it stands out most (a hit under a whine is still clear in the others)
    keep = (strengths >= p.relative * strengths.max()) & (_snr(P, background, idx, p, plain) >= p.min_snr)
    idx, strengths = idx[keep], strengths[keep]
    if not p.refine:
        return idx * hop, strengths
    w = _waveform(y, sr, plain)
    samples = np.array([_refine(w, int(i) * hop, n_fft, hop, p) for i in idx])
    keep = _dedupe(samples, strengths, max(1, int(round(p.min_gap * sr))))
    return samples[keep], strengths[keep]


def candidates(n: int, env: np.ndarray, P: np.ndarray, background: np.ndarray, n_fft: int, hop: int,
               p: OnsetConfig, version: int = 1, plain: bool = False, screen: bool = False,
               y: np.ndarray | None = None, sr: int | None = None, deviation: "Spectra | np.ndarray | None" = None,
               before: int | None = None):
    """The onset model's candidates in a signal of ``n`` samples: every envelope peak over
    ``candidate_threshold`` whose window lies inside the signal, with its strength, SNR
    and the model's features (``onset_model.features`` of ``version``); the training script uses the same.

    ``screen=True``: only the candidates whose SNR reaches ``min_snr`` (detection drops the
    others whatever the model says), with the same features as among all of them (their
    strength is still relative to the strongest of all): the network then judges about a
    quarter as many (``docs/performance.md``, "The screen").  Feature version 4 also reads
    the signal's phase deviation: ``deviation`` (:func:`phase_deviation`'s array, or the
    ``Spectra`` it is computed from, then on the candidates' patches' frames only), or computed
    here from the signal ``y`` at ``sr``.  ``before``: the patch's look-back (``OnsetModel.before``;
    None: ``onset_model.BEFORE``)."""
    from .onset_model import BEFORE, features

    before = BEFORE if before is None else before

    idx = _peaks(env, 1, p.candidate_threshold)
    # nor before the first sample: the reflected padding has the same kink there
    idx = idx[_inside(idx, hop, n_fft, n) & ((idx * hop >= n_fft // 2) | (n <= n_fft))]
    strengths = _strengths(env, P, idx, n_fft, p.lag, plain)
    snr = _snr(P, background, idx, p, plain) if len(idx) else np.zeros(0)
    strongest = float(strengths.max()) if len(idx) else 0.0
    if screen:
        keep = snr >= p.min_snr
        idx, strengths, snr = idx[keep], strengths[keep], snr[keep]
    if version == 4 and len(idx):
        if deviation is None:
            if y is None or sr is None:
                raise AudioError("feature version 4 reads the signal itself: give candidates() y and sr")
            deviation = phase_deviation(y, sr, p, plain)
        elif isinstance(deviation, Spectra):
            from .onset_model import patch_frames

            deviation = deviation_db(deviation, patch_frames(idx, len(env), before), plain)
    f = (features(env, P, background, n_fft, idx, strengths, snr, p.lag, version, plain, strongest, deviation, before)
         if len(idx) else None)
    return idx, strengths, snr, f


def _learned(y: np.ndarray, sr: int, env: np.ndarray, P: np.ndarray, background: np.ndarray,
             n_fft: int, hop: int, p: OnsetConfig, plain: bool, model,
             deviation: Spectra | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Every envelope peak over ``candidate_threshold`` is a candidate; the onset model keeps
    the strokes' and says when each began (``audio/onset_model.py``), the waveform's attack
    gives the exact sample where it is visible.  ``model``: the onset model (``detect_onsets``
    resolves the config's); ``deviation``: the ``Spectra`` the envelope kept for
    :func:`phase_deviation` (a version-4 model reads it)."""
    from .onset_model import decision_threshold, vote

    # as in the rules: a stroke stands out of the stationary background (noise, hum); with
    # p.screen the network judges only the candidates that do
    idx, strengths, snr, f = candidates(len(y), env, P, background, n_fft, hop, p, model.version, plain,
                                        screen=p.screen, y=y, sr=sr, deviation=deviation, before=model.before)
    if len(idx) == 0:
        return np.zeros(0, dtype=int), np.zeros(0)
    prob, offset = model.predict(f, plain)
    keep = (prob >= decision_threshold(p.min_prob, model)) & (snr >= p.min_snr)
    if not keep.any():
        return np.zeros(0, dtype=int), np.zeros(0)
    times, votes, strengths = vote(idx[keep] * hop / sr + offset[keep], prob[keep], strengths[keep])
    samples = np.clip(np.round(times * sr).astype(int), 0, len(y) - 1)
    if p.refine:
        w = _waveform(y, sr, plain)
        search = int(round(LEARNED_SEARCH * sr))
        spans = [(int(c) - search, int(c) + search) for c in samples]
        fine = _fine_peaks(w, [(max(0, a), min(len(y), b)) for a, b in spans], p)
        if plain:
            for k, ((a, b), found) in enumerate(zip(spans, fine)):
                exact = _visible_attack(w, a, b, 0.0 if found is None else found[1], p)
                if exact is not None:
                    samples[k] = exact
        else:  # the same per span, in one compiled call (kernels.visible_attacks)
            from .kernels import visible_attacks

            rises = np.array([0.0 if found is None else found[1] for found in fine])
            exact = visible_attacks(w.y, np.array([a for a, _ in spans], dtype=np.int64),
                                    np.array([b for _, b in spans], dtype=np.int64),
                                    np.where(rises >= p.sharp_rise, 0.0, p.attack_contrast),
                                    max(1, int(round(0.0005 * sr))))
            samples = np.where(exact >= 0, exact, samples)
    keep = _dedupe(samples, votes, max(1, int(round(p.min_gap * sr))))
    return samples[keep], strengths[keep]


def _dedupe(samples: np.ndarray, priority: np.ndarray, min_gap: int) -> np.ndarray:
    """Indices (in time order) of the onsets kept when those closer than ``min_gap`` samples
    are merged into the one of higher ``priority``.

    Two envelope peaks ``min_gap`` apart can be refined back to the same attack (the
    second one being the buildup of the first hit's wires); keep the stronger.
    """
    order = np.argsort(samples, kind="stable")
    keep = np.ones(len(order), dtype=bool)
    last = -1
    for k in range(len(order)):
        i = order[k]
        if last >= 0 and samples[i] - samples[order[last]] < min_gap:
            if priority[i] > priority[order[last]]:
                keep[last] = False
                last = k
            else:
                keep[k] = False
        else:
            last = k
    return order[keep]
