"""Simulated microphone: turns simulated hits into a snare-drum recording.

Each hit adds one transient template placed at ``hit time + latency``: a stick click
(a sub-millisecond decaying pulse, so the onset is sharp and starts on its sample),
a band-passed noise burst for the snare wires and the batter head's first two modes
(about 210 Hz and 1.59 times that) decaying over tens of ms.  Under the hits lie white
noise (room, preamp) and a steady motor hum (harmonics of ``hum_freq``).

Loudness law: a hit of downward tip speed ``v`` (m/s) is scaled to a peak amplitude
``gain * (v / v_ref) ** exponent`` (default exponent 0.8, like the sub-linear growth of
a drum's sound pressure with stick speed), so a hit at 35 % of another's speed is
0.35^0.8 = 0.43 times as loud, -7.3 dB: clearly quieter.  The result is clipped to
[-1, 1] like a real converter.

Templates depend only on the parameters and the sample rate and are built once and
cached; ``seed`` chooses the background noise, the hum's phase and which template
variant each hit uses, so equal seeds give identical signals.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Iterable

import numpy as np
from numba import njit

from ..config import AcousticParams
from ..errors import SimError
from .bandpass import butter_bandpass_sos, sosfilt
from .noise import standard_normal_f32

#: frequency ratio of the circular membrane's (1,1) mode to its (0,1) mode
_MODE_RATIO = 1.594
#: internal seed of the template variants (the render seed picks among them)
_TEMPLATE_SEED = 20240501


@lru_cache(maxsize=16)
def hit_templates(params: AcousticParams, sr: int) -> np.ndarray:
    """The (variants, samples) hit templates, each with peak 1 at its first sample.

    Built once per (params, sr): the click makes sample 0 the largest, so an onset
    detector's first sample over any threshold is the template's start.
    """
    n = max(1, int(round(params.length * sr)))
    t = np.arange(n) / sr
    rng = np.random.default_rng(_TEMPLATE_SEED)
    # scipy.signal's butter and sosfilt, bit for bit, without its 0.9 s import (bandpass.py)
    sos = butter_bandpass_sos(2, params.snare_band, sr)
    tone = (np.sin(2 * np.pi * params.head_freq * t)
            + 0.5 * np.sin(2 * np.pi * _MODE_RATIO * params.head_freq * t)) * np.exp(-t / params.head_decay)
    click = np.exp(-t / params.click_decay)
    out = np.empty((params.variants, n))
    for i in range(params.variants):
        snare = sosfilt(sos, rng.standard_normal(n)) * np.exp(-t / params.snare_decay)
        snare /= max(np.abs(snare).max(), 1e-12)
        body = 0.45 * tone + 0.35 * snare
        x = body + (np.abs(body).max() + 0.2) * click
        out[i] = x / np.abs(x).max()
    return out.astype(np.float32)


@lru_cache(maxsize=8)
def _hum_buffer(params: AcousticParams, sr: int, seconds: float = 4.0) -> np.ndarray:
    """``seconds`` of the motor hum, to be sliced at a seeded offset."""
    return _hum(params, sr, 0, int(seconds * sr))


def _hum(params: AcousticParams, sr: int, start: int, n: int) -> np.ndarray:
    t = (start + np.arange(n)) / sr
    x = np.zeros(n)
    for k in range(1, params.hum_harmonics + 1):
        x += np.sin(2 * np.pi * k * params.hum_freq * t + 0.7 * k) / k
    return (params.hum_level * x).astype(np.float32)


def _hit_arrays(hits) -> tuple[np.ndarray, np.ndarray]:
    """(times, velocities) from Hit objects, (time, velocity) pairs or an (n, 2) array."""
    if hits is None:
        return np.zeros(0), np.zeros(0)
    if isinstance(hits, np.ndarray):
        arr = hits.reshape(-1, 2).astype(float) if hits.size else np.zeros((0, 2))
        return arr[:, 0], arr[:, 1]
    times, vels = [], []
    for h in hits:
        if hasattr(h, "time"):
            times.append(float(h.time))
            vels.append(float(h.velocity))
        else:
            t, v = h[0], h[-1]
            times.append(float(t))
            vels.append(float(v))
    return np.array(times, dtype=float), np.array(vels, dtype=float)


def render(hits: Iterable | np.ndarray | None, duration: float, sr: int = 44100,
           params: AcousticParams = AcousticParams(), seed: int = 0,
           t_start: float = 0.0) -> np.ndarray:
    """Mono float32 recording of ``hits`` lasting ``duration`` s; sample 0 is pattern time ``t_start``.

    ``hits``: :class:`~zrob_imrl.sim.arm.Hit` objects, (time, velocity) pairs or an
    (n, 2) array, times in pattern time (s) and velocities in m/s.  A hit's template
    starts at sample ``round((time + latency - t_start) * sr)``; hits that started
    before ``t_start`` contribute their tail.
    """
    if not (math.isfinite(duration) and duration >= 0):
        raise SimError(f"duration must be >= 0 s, got {duration!r}")
    if int(sr) <= 0:
        raise SimError(f"sample rate must be > 0, got {sr!r}")
    sr = int(sr)
    params.validate(sr)
    n = int(round(duration * sr))
    rng = np.random.default_rng(seed)
    hum = None
    if params.noise_level > 0:
        out = standard_normal_f32(rng, n)
    else:
        out = np.zeros(n, dtype=np.float32)
    if params.hum_level > 0 and params.hum_harmonics > 0:
        offset = int(rng.integers(sr))
        buf = _hum_buffer(params, sr)
        hum = buf[offset:offset + n] if offset + n <= buf.size else _hum(params, sr, offset, n)
    if params.noise_level > 0:
        _noise_and_hum(out, np.float32(params.noise_level), hum)
    elif hum is not None:
        out += hum
    times, vels = _hit_arrays(hits)
    if times.size:
        _add_hits(out, times, vels, sr, params, rng, t_start)
    _clip(out)
    return out


def _add_hits(out: np.ndarray, times: np.ndarray, vels: np.ndarray, sr: int,
              params: AcousticParams, rng: np.random.Generator, t_start: float) -> None:
    """Add each hit's scaled template in place."""
    templates = hit_templates(params, sr)
    m = templates.shape[1]
    n = out.size
    starts = np.round((times + params.latency - t_start) * sr).astype(np.int64)
    amps = params.amplitude(vels).astype(np.float32)
    which = rng.integers(templates.shape[0], size=times.size)
    _add_templates(out, templates, starts, amps, which)


@njit(cache=True)
def _noise_and_hum(out, level, hum):
    """``out`` (the take's normal samples) becomes ``0 + out * level (+ hum)``, in place: what
    ``zeros(n) += normals * level; += hum`` gives in float32, sample by sample, in one pass
    (the 0 + keeps a -0.0 product +0.0, as the addition to zeros does)."""
    zero = np.float32(0.0)
    if hum is None:
        for i in range(out.shape[0]):
            out[i] = zero + out[i] * level
    else:
        for i in range(out.shape[0]):
            out[i] = (zero + out[i] * level) + hum[i]


@njit(cache=True)
def _clip(out):
    """``np.clip(out, -1.0, 1.0, out=out)`` without its call's overhead (NaN stays NaN, -0.0 stays)."""
    for i in range(out.shape[0]):
        v = out[i]
        if v > 1.0:
            out[i] = 1.0
        elif v < -1.0:
            out[i] = -1.0


@njit(cache=True)
def _add_templates(out, templates, starts, amps, which):
    """``out[lo:hi] += a * templates[w, lo - s:hi - s]`` for each hit in turn (float32, as numpy
    does it on the slices): the template cut to the recording, silent hits skipped."""
    m = templates.shape[1]
    n = out.shape[0]
    for i in range(starts.shape[0]):
        s, a, w = starts[i], amps[i], which[i]
        lo, hi = max(s, 0), min(s + m, n)
        if lo < hi and a > 0:
            dst = out[lo:hi]
            src = templates[w, lo - s:hi - s]
            for k in range(hi - lo):
                dst[k] += a * src[k]
