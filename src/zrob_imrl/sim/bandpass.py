"""The simulated snare wires' band-pass filter: scipy's Butterworth design and ``sosfilt``,
computed without importing ``scipy.signal``.

``scipy.signal.butter(order, band, btype="bandpass", fs=sr, output="sos")`` and
``scipy.signal.sosfilt`` shape the noise of the hit templates (``acoustics.hit_templates``).
Importing ``scipy.signal`` costs about 0.9 s of CPU a process (it imports scipy.stats,
interpolate, optimize and linalg, and parses hundreds of docstrings for its array-API
wrappers), which every training run, sweep task and ``zrob play`` on the simulator paid for
twelve filter coefficients.  This module does scipy 1.17's arithmetic step for step (the
same numpy operations on the same operands in the same order: ``buttap``, ``lp2bp_zpk``,
``bilinear_zpk``, ``zpk2sos`` with its "nearest" pairing, ``_cplxreal``, ``zpk2tf`` and
its ``poly``; the section loop of ``_sosfilt``), so the coefficients and the filtered
signal are the same to the bit: ``tests/test_acoustics.py`` compares both with scipy over
orders, bands, sample rates and signals.  scipy is BSD licensed.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_TOL = 100 * np.finfo(np.float64).eps   # _cplxreal's default for complex128


def _poly(seq) -> np.ndarray:
    """scipy.signal._polyutils.poly: the monic polynomial of these roots (real if they pair up)."""
    seq = np.atleast_1d(np.asarray(seq))
    if seq.shape[0] == 0:
        return np.asarray(1.0, dtype=np.real(seq).dtype)
    a = np.ones((1,), dtype=seq.dtype)
    one = np.ones_like(seq[0])
    for zero in seq:
        a = np.convolve(a, np.stack((one, -zero)), mode="full")
    if np.iscomplexobj(a):
        roots = np.asarray(seq, dtype=np.complex128)
        if np.all(np.sort(np.imag(roots)) == np.sort(np.imag(np.conj(roots)))):
            a = np.asarray(np.real(a)).copy()
    return a


def _single_section(z, p) -> np.ndarray:
    """scipy's ``_single_zpksos(z, p, 1)``: one second-order section of up to two zeros and poles."""
    z, p = np.asarray(z), np.asarray(p)
    k = np.atleast_1d(np.asarray(1, dtype=np.result_type(np.real(z), np.real(p), 1)))
    if k.dtype.kind in "iu":
        k = k.astype(np.float64)
    b = np.multiply(k, _poly(np.atleast_1d(z)))
    a = np.atleast_1d(np.asarray(_poly(p)))
    sos = np.zeros(6)
    sos[3 - len(b):3] = b
    sos[6 - len(a):6] = a
    return sos


def _cplxreal(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """scipy's ``_cplxreal``: one of each complex-conjugate pair (averaged), and the real values, sorted."""
    if z.size == 0:
        return z, z
    z = z[np.lexsort((abs(z.imag), z.real))]
    real_indices = abs(z.imag) <= _TOL * abs(z)
    zr = z[real_indices].real
    if len(zr) == len(z):
        return np.array([]), zr
    z = z[~real_indices]
    zp = z[z.imag > 0]
    zn = z[z.imag < 0]
    if len(zp) != len(zn):
        raise ValueError("Array contains complex value with no matching conjugate.")
    same_real = np.diff(zp.real) <= _TOL * abs(zp[:-1])
    diffs = np.diff(np.concatenate(([0], same_real, [0])))
    run_starts = np.nonzero(diffs > 0)[0]
    run_stops = np.nonzero(diffs < 0)[0]
    for i in range(len(run_starts)):
        start, stop = run_starts[i], run_stops[i] + 1
        for chunk in (zp[start:stop], zn[start:stop]):
            chunk[...] = chunk[np.lexsort([abs(chunk.imag)])]
    if any(abs(zp - zn.conj()) > _TOL * abs(zn)):
        raise ValueError("Array contains complex value with no matching conjugate.")
    return (zp + zn.conj()) / 2, zr


def _nearest(fro: np.ndarray, to, which: str) -> int:
    """scipy's ``_nearest_real_complex_idx``."""
    order = np.argsort(np.abs(fro - to))
    if which == "any":
        return order[0]
    mask = np.isreal(fro[order])
    if which == "complex":
        mask = ~mask
    return order[np.nonzero(mask)[0][0]]


def _zpk2sos(z: np.ndarray, p: np.ndarray, k) -> np.ndarray:
    """scipy's ``zpk2sos(z, p, k)`` of a digital filter, ``pairing="nearest"``."""
    z, p = np.asarray(z), np.asarray(p)
    k = np.asarray(k)
    if len(z) == len(p) == 0:
        return np.asarray([[k, 0., 0., 1., 0., 0.]])
    p = np.concatenate((p, np.zeros(max(len(z) - len(p), 0))))
    z = np.concatenate((z, np.zeros(max(len(p) - len(z), 0))))
    n_sections = (max(len(p), len(z)) + 1) // 2
    if len(p) % 2 == 1:
        p = np.concatenate((p, [0.]))
        z = np.concatenate((z, [0.]))
    z = np.concatenate(_cplxreal(z))
    p = np.concatenate(_cplxreal(p))
    k = k.real

    def idx_worst(p):  # digital: the pole closest to the unit circle
        return np.argmin(np.abs(1 - np.abs(p)))

    sos = np.zeros((n_sections, 6))
    for si in range(n_sections - 1, -1, -1):   # the "worst" sections last
        p1_idx = idx_worst(p)
        p1 = p[p1_idx]
        p = np.delete(p, p1_idx)
        if np.isreal(p1) and np.isreal(p).sum() == 0:   # the last real pole
            z1_idx = _nearest(z, p1, "real")
            z1 = z[z1_idx]
            z = np.delete(z, z1_idx)
            sos[si] = _single_section([z1, 0], [p1, 0])
        elif (len(p) + 1 == len(z) and not np.isreal(p1) and np.isreal(p).sum() == 1
              and np.isreal(z).sum() == 1):             # must pair with a complex zero
            z1_idx = _nearest(z, p1, "complex")
            z1 = z[z1_idx]
            z = np.delete(z, z1_idx)
            sos[si] = _single_section([z1, z1.conj()], [p1, p1.conj()])
        else:
            if np.isreal(p1):
                prealidx = np.flatnonzero(np.isreal(p))
                p2_idx = prealidx[idx_worst(p[prealidx])]
                p2 = p[p2_idx]
                p = np.delete(p, p2_idx)
            else:
                p2 = p1.conj()
            if len(z) > 0:
                z1_idx = _nearest(z, p1, "any")
                z1 = z[z1_idx]
                z = np.delete(z, z1_idx)
                if not np.isreal(z1):
                    sos[si] = _single_section([z1, z1.conj()], [p1, p2])
                elif len(z) > 0:
                    z2_idx = _nearest(z, p1, "real")
                    z2 = z[z2_idx]
                    z = np.delete(z, z2_idx)
                    sos[si] = _single_section([z1, z2], [p1, p2])
                else:
                    sos[si] = _single_section([z1], [p1, p2])
            else:
                sos[si] = _single_section([], [p1, p2])
    sos[0][:3] *= k   # the gain in the first section
    return sos


def butter_bandpass_sos(order: int, band: tuple[float, float], fs: float) -> np.ndarray:
    """``scipy.signal.butter(order, band, btype="bandpass", fs=fs, output="sos")``, bit for bit."""
    if int(order) != order or order < 1:
        raise ValueError(f"filter order must be a positive integer, got {order!r}")
    fs = float(fs)
    Wn = np.asarray(band, dtype=np.float64) / (fs / 2)
    if Wn.shape != (2,) or not (0 < Wn[0] < Wn[1] < 1):
        raise ValueError(f"band must be two frequencies 0 < f1 < f2 < fs/2, got {band!r} at fs={fs}")
    # buttap: the analog prototype's poles on the unit circle's left half
    m = np.arange(-order + 1, order, 2, dtype=np.float64)
    p = -np.exp(1j * np.pi * m / (2 * order))
    z = np.asarray([], dtype=np.complex128)
    k = 1.0
    # pre-warp, then lp2bp_zpk
    warped = 2 * 2.0 * np.tan(np.pi * Wn / 2.0)
    bw = float(warped[1] - warped[0])
    wo = float(np.sqrt(warped[0] * warped[1]))
    degree = p.shape[0] - z.shape[0]
    z_lp = (z * bw / 2).astype(np.complex128)
    p_lp = (p * bw / 2).astype(np.complex128)
    z_bp = np.concatenate((z_lp + np.sqrt(z_lp**2 - wo**2), z_lp - np.sqrt(z_lp**2 - wo**2)))
    p_bp = np.concatenate((p_lp + np.sqrt(p_lp**2 - wo**2), p_lp - np.sqrt(p_lp**2 - wo**2)))
    z_bp = np.concatenate((z_bp, np.zeros(degree)))
    k_bp = k * bw**degree
    # bilinear_zpk at fs = 2
    degree = p_bp.shape[0] - z_bp.shape[0]
    fs2 = 2.0 * 2.0
    z_z = (fs2 + z_bp) / (fs2 - z_bp)
    p_z = (fs2 + p_bp) / (fs2 - p_bp)
    z_z = np.concatenate((z_z, -np.ones(degree)))
    k_z = k_bp * np.real(np.prod(fs2 - z_bp) / np.prod(fs2 - p_bp))
    return _zpk2sos(z_z, p_z, k_z)


@njit(cache=True)
def _sections(sos, x):
    """scipy's ``_sosfilt`` section loop (transposed direct form II), in place on ``x``."""
    zi = np.zeros((sos.shape[0], 2))
    for n in range(len(x)):
        x_cur = x[n]
        for s in range(sos.shape[0]):
            x_new = sos[s, 0] * x_cur + zi[s, 0]
            zi[s, 0] = sos[s, 1] * x_cur - sos[s, 4] * x_new + zi[s, 1]
            zi[s, 1] = sos[s, 2] * x_cur - sos[s, 5] * x_new
            x_cur = x_new
        x[n] = x_cur


def sosfilt(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``scipy.signal.sosfilt(sos, x)`` of a 1-D float64 signal from rest, bit for bit."""
    sos = np.asarray(sos, dtype=np.float64)
    if sos.ndim != 2 or sos.shape[1] != 6 or not np.all(sos[:, 3] == 1):
        raise ValueError("sos must be (n_sections, 6) with a[0] = 1")
    y = np.array(x, dtype=np.float64, order="C")
    if y.ndim != 1:
        raise ValueError(f"sosfilt here filters one signal, got shape {y.shape}")
    _sections(sos, y)
    return y


__all__ = ["butter_bandpass_sos", "sosfilt"]
