"""Compiled pieces of onset detection that give the same bits as the numpy/scipy forms.

Onset detection works on small arrays (a take's mel spectrogram is 64 x 621), where most
of numpy's and scipy's time is call overhead, temporaries and strided copies.  Each
kernel here does one piece in one pass and performs exactly the same floating-point
operations, in the same order, as the form it replaces (``onsets.py`` keeps those as
the ``plain=True`` path): maxima, minima and order statistics are exact, and every sum
adds its terms in the plain form's order, in float32.  No ``fastmath``: it would let
LLVM reorder sums and fuse multiply-adds.  ``tests/test_step_reference.py`` compares the
two paths on simulated takes and recorded snares.

Compiled with ``cache=True``: once per install, like the simulator (``sim/arm.py``).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def running_min(x, width):
    """``scipy.ndimage.minimum_filter1d(x, width, axis=1, mode="nearest")`` for a 2-D array.

    Van Herk / Gil-Werman: block-wise prefix and suffix minima of the edge-padded row,
    three comparisons per sample whatever the width.  A minimum is exact.
    """
    rows, n = x.shape
    before = width // 2
    m = n + width - 1
    out = np.empty_like(x)
    padded = np.empty(m, dtype=x.dtype)
    pre = np.empty(m, dtype=x.dtype)
    suf = np.empty(m, dtype=x.dtype)
    for r in range(rows):
        for k in range(m):
            src = k - before
            if src < 0:
                src = 0
            elif src > n - 1:
                src = n - 1
            padded[k] = x[r, src]
        for start in range(0, m, width):
            stop = min(start + width, m)
            v = padded[start]
            pre[start] = v
            for k in range(start + 1, stop):
                if padded[k] < v:
                    v = padded[k]
                pre[k] = v
            v = padded[stop - 1]
            suf[stop - 1] = v
            for k in range(stop - 2, start - 1, -1):
                if padded[k] < v:
                    v = padded[k]
                suf[k] = v
        for t in range(n):
            # the window on the padded row is [t, t + width - 1]
            a = suf[t]
            b = pre[t + width - 1]
            out[r, t] = a if a < b else b
    return out


@njit(cache=True)
def band_rise(L, lag):
    """``np.maximum(L[:, lag:] - Lmax[:, :-lag], 0)`` with ``Lmax`` the 3-band maximum filter
    of ``L`` (``mode="nearest"`` at the lowest and highest band): the flux per band and frame."""
    bands, n = L.shape
    out = np.empty((bands, n - lag), dtype=L.dtype)
    for b in range(bands):
        lo = b - 1 if b > 0 else 0
        hi = b + 1 if b < bands - 1 else bands - 1
        for t in range(n - lag):
            m = L[lo, t]
            if L[b, t] > m:
                m = L[b, t]
            if L[hi, t] > m:
                m = L[hi, t]
            d = L[b, t + lag] - m
            out[b, t] = d if (d >= 0.0 or d != d) else 0.0
    return out


@njit(cache=True)
def im2col(x, k, stride):
    """The right operand of the ``matmul`` that numpy's ``einsum("hck,nctk->nht")`` does for a
    strided 1-D convolution: ``A[c * k + j, i * T + t] = x[i, c, t * stride + j]``, a
    C-contiguous (C * k, n * T) array."""
    n, c, length = x.shape
    t_out = (length - k) // stride + 1
    out = np.empty((c * k, n * t_out), dtype=x.dtype)
    for ci in range(c):
        for j in range(k):
            row = out[ci * k + j]
            for i in range(n):
                # slices (not computed indices) let the copy run without index checks
                src = x[i, ci, j:j + stride * (t_out - 1) + 1:stride]
                dst = row[i * t_out:(i + 1) * t_out]
                for t in range(t_out):
                    dst[t] = src[t]
    return out


@njit(cache=True)
def conv_bias(ab, n, bias):
    """``ab.reshape(H, n, T).transpose(1, 0, 2) + bias[None, :, None]`` as a C-contiguous
    (n, H, T) array: the convolution's output from its matrix product, biased."""
    h, cols = ab.shape
    t_out = cols // n
    out = np.empty((n, h, t_out), dtype=ab.dtype)
    for i in range(n):
        for c in range(h):
            for t in range(t_out):
                out[i, c, t] = ab[c, i * t_out + t] + bias[c]
    return out


@njit(cache=True)
def windowed_frames(yp, first, count, n_fft, hop, window, out):
    """``out[i] = yp[(first + i) * hop:][:n_fft] * window`` for ``i < count``: a block of the
    STFT's windowed frames, written into ``out`` (reused from block to block)."""
    for i in range(count):
        s = (first + i) * hop
        np.multiply(yp[s:s + n_fft], window, out[i])


@njit(cache=True)
def mel_power(spec, indptr, indices, data, out, first):
    """``out[:, first:first + len(spec)] = fb @ (spec.real ** 2 + spec.imag ** 2).T`` for a CSR
    filter bank ``fb`` (float32).

    Each bin's power is ``re * re + im * im``; per band and frame the band's weights
    times the bins' power are added in CSR order, starting from zero, as scipy's
    ``csr_matvecs`` does.  The frames of the block are the inner loop: each (band,
    frame) sum is still its own chain of additions in that order, but the chains of
    neighbouring frames run side by side (SIMD lanes) instead of one after the other.
    """
    n_frames, n_bins = spec.shape
    power = np.empty((n_bins, n_frames), dtype=np.float32)  # bins x frames
    for j in range(n_bins):  # written row by row (a column-wise write thrashes the cache)
        for f in range(n_frames):
            re = spec[f, j].real
            im = spec[f, j].imag
            power[j, f] = re * re + im * im
    for i in range(out.shape[0]):
        row = out[i, first:first + n_frames]
        row[:] = np.float32(0.0)
        for jj in range(indptr[i], indptr[i + 1]):
            d = data[jj]
            src = power[indices[jj]]
            for f in range(n_frames):
                row[f] += d * src[f]


@njit(cache=True)
def _select(a, k):
    """Rearrange ``a`` so that ``a[k]`` is its k-th smallest value (quickselect, in place)."""
    lo, hi = 0, len(a) - 1
    while hi > lo:
        mid = (lo + hi) // 2
        # median of three as pivot
        if a[mid] < a[lo]:
            a[mid], a[lo] = a[lo], a[mid]
        if a[hi] < a[lo]:
            a[hi], a[lo] = a[lo], a[hi]
        if a[hi] < a[mid]:
            a[hi], a[mid] = a[mid], a[hi]
        pivot = a[mid]
        i, j = lo, hi
        while i <= j:
            while a[i] < pivot:
                i += 1
            while a[j] > pivot:
                j -= 1
            if i <= j:
                a[i], a[j] = a[j], a[i]
                i += 1
                j -= 1
        if k <= j:
            hi = j
        elif k >= i:
            lo = i
        else:
            return


@njit(cache=True)
def row_median(x):
    """``np.median(x, axis=1, keepdims=True)`` for a 2-D float array without NaN.

    The middle order statistic is exact; for an even row length the two middle ones are
    averaged as numpy does, ``(a + b) / 2`` in the array's precision.
    """
    rows, n = x.shape
    out = np.empty((rows, 1), dtype=x.dtype)
    half = n // 2
    buf = np.empty(n, dtype=x.dtype)
    for r in range(rows):
        for k in range(n):
            buf[k] = x[r, k]
        _select(buf, half)
        hi = buf[half]
        if n % 2 == 1:
            out[r, 0] = hi
        else:
            lo = buf[0]
            for k in range(1, half):
                if buf[k] > lo:
                    lo = buf[k]
            out[r, 0] = (lo + hi) / np.float32(2.0)
    return out


@njit(cache=True)
def window_max(x, idx, width):
    """``x[:, i:i + width].max(axis=1)`` for every ``i`` in ``idx`` (the window cut at the
    end of ``x``), (rows, len(idx)): a maximum is exact."""
    rows, n = x.shape
    out = np.empty((rows, len(idx)), dtype=x.dtype)
    for r in range(rows):
        for q in range(len(idx)):
            i = idx[q]
            stop = min(i + width, n)
            m = x[r, i]
            for t in range(i + 1, stop):
                if x[r, t] > m:
                    m = x[r, t]
            out[r, q] = m
    return out


@njit(cache=True)
def percussive(S, floor, eps):
    """``P = np.maximum(S - floor, 0)`` and ``P + floor + eps`` (what the log level is taken
    of), both float32, in one pass."""
    rows, n = S.shape
    P = np.empty_like(S)
    arg = np.empty_like(S)
    eps = np.float32(eps)  # as numpy casts a Python float added to a float32 array
    zero = np.float32(0.0)
    for r in range(rows):
        for t in range(n):
            d = S[r, t] - floor[r, t]
            if not (d >= zero or d != d):
                d = zero
            P[r, t] = d
            arg[r, t] = d + floor[r, t] + eps
    return P, arg


@njit(cache=True)
def high_pass_envelope(y, a, b, lo, hi, width):
    """``maximum_filter1d(d, width, mode="nearest")[a - lo:b - lo]`` where ``d[i - lo] =
    |y[i] - y[i - 1]|`` (0 at ``i = 0``) on samples ``[lo, hi)``: the waveform's high-passed
    envelope on ``[a, b)``.  The window of sample ``t`` is ``[t - width // 2,
    t + width - width // 2 - 1]``, clamped to ``[lo, hi)`` as scipy's ``nearest`` mode does."""
    out = np.empty(b - a, dtype=y.dtype)
    before = width // 2
    after = width - before - 1
    for t in range(a, b):
        s = max(lo, t - before)
        e = min(hi - 1, t + after)
        m = np.float32(0.0)
        for i in range(s, e + 1):
            d = abs(y[i] - y[i - 1]) if i > 0 else np.float32(0.0)
            if i == s or d > m:
                m = d
        out[t - a] = m
    return out


@njit(cache=True)
def frames_at(y, starts, window):
    """``y[s:s + len(window)] * window`` for every ``s`` in ``starts``, (len(starts), len(window))."""
    n = len(window)
    out = np.empty((len(starts), n), dtype=np.float32)
    for i in range(len(starts)):
        np.multiply(y[starts[i]:starts[i] + n], window, out[i])
    return out


@njit(cache=True)
def attack_levels(seg):
    """For the attack search on the high-passed envelope ``seg``: ``k = argmax(seg)`` (the
    first maximum), ``base = min(seg[:k + 1])`` and the last ``i <= k`` with ``seg[i]`` below
    20 % of the rise (``base + 0.2 * (peak - base)`` in float64, compared as numpy compares
    a float32 array with a Python float: in float32), or -1."""
    k = 0
    for i in range(1, len(seg)):
        if seg[i] > seg[k]:
            k = i
    base = seg[0]
    for i in range(1, k + 1):
        if seg[i] < base:
            base = seg[i]
    peak64 = np.float64(seg[k])
    base64 = np.float64(base)
    threshold = np.float32(base64 + 0.2 * (peak64 - base64))
    last = -1
    for i in range(k, -1, -1):
        if seg[i] < threshold:
            last = i
            break
    return k, base, last





@njit(cache=True)
def visible_attacks(y, starts, ends, contrasts, width):
    """``onsets._attack(w, a, b, contrast)`` for every span, in one call: for each ``[a, b)``
    (clamped to the signal) the high-passed envelope (:func:`high_pass_envelope` on the span
    and a filter width either side), its :func:`attack_levels`, and the attack's sample if
    the envelope's maximum stands ``contrast`` dB or more above the lowest level before it
    (``20 log10`` in float64, as the Python form computes it with ``math.log10``), else -1.
    The same operations per span as the per-span calls; what goes is their Python."""
    n = len(y)
    out = np.full(len(starts), -1, dtype=np.int64)
    for j in range(len(starts)):
        a = max(0, starts[j])
        b = min(n, ends[j])
        if b - a < 8:
            continue
        lo = max(0, a - width)
        hi = min(n, b + width)
        seg = high_pass_envelope(y, a, b, lo, hi, width)
        k, base32, last = attack_levels(seg)
        peak = np.float64(seg[k])
        base = np.float64(base32)
        if 20.0 * np.log10((peak + 1e-12) / (base + 1e-12)) < contrasts[j]:
            continue
        out[j] = a + last + 1
    return out

@njit(cache=True)
def _pairwise_rows(x, lo, n):
    """numpy's ``pairwise_sum`` of the rows ``x[lo:lo + n]``, every column at once, float32:
    fewer than 8 terms in order from zero, up to 128 in 8 interleaved partial sums
    combined as a tree, more by halves (a multiple of 8 in the first)."""
    cols = x.shape[1]
    res = np.zeros(cols, dtype=np.float32)
    if n < 8:
        for i in range(n):
            for t in range(cols):
                res[t] += x[lo + i, t]
        return res
    if n <= 128:
        r = np.empty((8, cols), dtype=np.float32)
        for j in range(8):
            for t in range(cols):
                r[j, t] = x[lo + j, t]
        i = 8
        while i < n - (n % 8):
            for j in range(8):
                for t in range(cols):
                    r[j, t] += x[lo + i + j, t]
            i += 8
        for t in range(cols):
            res[t] = ((r[0, t] + r[1, t]) + (r[2, t] + r[3, t])) + ((r[4, t] + r[5, t]) + (r[6, t] + r[7, t]))
        while i < n:
            for t in range(cols):
                res[t] += x[lo + i, t]
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    a = _pairwise_rows(x, lo, n2)
    b = _pairwise_rows(x, lo + n2, n - n2)
    for t in range(cols):
        res[t] = a[t] + b[t]
    return res


@njit(cache=True)
def group_sums(x, edges):
    """``np.add.reduceat(x, edges, axis=0)`` for a float32 (rows, T) array and increasing
    ``edges``: per group and column its first row plus numpy's pairwise sum of the others
    (what ``reduceat``'s reduction loop does along the rows)."""
    rows, n = x.shape
    groups = len(edges)
    out = np.empty((groups, n), dtype=np.float32)
    for g in range(groups):
        lo = edges[g]
        hi = edges[g + 1] if g + 1 < groups else rows
        rest = _pairwise_rows(x, lo + 1, hi - lo - 1)
        for t in range(n):
            out[g, t] = x[lo, t] + rest[t]
    return out

@njit(cache=True)
def feature_patches(level, floor, env, idx, lag, before, after, window):
    """The onset model's patch and the background column of its scalars, as ``features``'
    edge-padded gathers do: per candidate ``i`` and frame ``k`` of the window,
    ``X[i, b, k] = level[b, idx + k - before] - level[b, idx - lag]`` (frames clamped to the
    take) and ``X[i, bands, k]`` the envelope there (0 outside the take); ``F[i, b] =
    floor[b, idx] - level[b, idx - lag]``; with ``window``, ``W[b, i, k]`` the unreferenced
    level on the window (for the tail fit of feature version 2; else ``W`` is empty)."""
    bands, n = level.shape
    width = before + after + 1
    count = len(idx)
    X = np.empty((count, bands + 1, width), dtype=np.float32)
    F = np.empty((count, bands), dtype=np.float32)
    W = np.empty((bands, count if window else 0, width), dtype=np.float32)
    for i in range(count):
        c = idx[i]
        r = min(max(c - lag, 0), n - 1)
        cc = min(max(c, 0), n - 1)
        for b in range(bands):
            ref = level[b, r]
            F[i, b] = floor[b, cc] - ref
            for k in range(width):
                t = min(max(c + k - before, 0), n - 1)
                v = level[b, t]
                if window:
                    W[b, i, k] = v
                X[i, b, k] = v - ref
        for k in range(width):
            t = c + k - before
            X[i, bands, k] = env[t] if 0 <= t < n else np.float32(0.0)
    return X, F, W


@njit(cache=True)
def feature_scalars(F, height, med, mad, spread, rel, snr):
    """The onset model's scalars after the background column ``F``: the candidate's envelope
    height, the take's envelope median ``med`` and spread ``mad``, ``rel``, ``snr`` and
    ``(height - med) / spread`` (``med``, ``spread`` float32, as numpy casts Python floats
    met with a float32 array), all float32."""
    count, bands = F.shape
    S = np.empty((count, bands + 6), dtype=np.float32)
    for i in range(count):
        for b in range(bands):
            S[i, b] = F[i, b]
        h = height[i]
        S[i, bands] = h
        S[i, bands + 1] = med
        S[i, bands + 2] = mad
        S[i, bands + 3] = rel[i]
        S[i, bands + 4] = snr[i]
        S[i, bands + 5] = (h - med) / spread
    return S


@njit(cache=True)
def deviation_groups(deviation, idx, edges, before, after, lo, hi, out, first):
    """``onset_model.deviation_patch`` into ``out[:, first:first + groups]``: per candidate ``i``,
    band group ``G`` (mel bands ``edges[G] .. edges[G + 1]``) and frame ``k`` of the window, the
    group's mean of ``deviation`` on frame ``idx[i] + k - before`` (clamped to the signal) as
    ``np.mean`` along the bands takes it (the first band's value, the others added in order, in
    float32; divided by the count in float64, then rounded to float32), clipped to ``[lo, hi]``:
    the same bits as the means on every frame, gathered (``tests/test_onsets.py``), for the
    patches' frames only."""
    n = deviation.shape[1]
    width = before + after + 1
    groups = len(edges) - 1
    for i in range(len(idx)):
        for g in range(groups):
            a = edges[g]
            b = edges[g + 1]
            count = np.float64(b - a)
            for k in range(width):
                f = min(max(idx[i] + k - before, 0), n - 1)
                s = deviation[a, f]
                for band in range(a + 1, b):
                    s += deviation[band, f]
                v = np.float32(np.float64(s) / count)
                out[i, first + g, k] = min(max(v, lo), hi)


# frames of a run of needed frames whose deviation is filtered through the mel bank together
DEVIATION_CHUNK = 64


@njit(cache=True, inline="always")
def _deviation_step(Z, g, a_r, a_i, p_r, p_i, u_r, u_i, d, r, out):
    """Frame ``g`` of :func:`phase_deviation_mel`: with ``out``, its bins' ``|X_g - X^_g|^2`` into
    ``d`` and the frame before's power into ``r``; then the state (the frame before ``a``, its
    phase advance ``p``, its unit phasor ``u``) moves on to ``g``.  Every bin's operations are
    the frame-by-frame form's; the loops have no branch on the bin, so they run in SIMD lanes."""
    nb = Z.shape[1]
    one = np.float32(1.0)
    zero = np.float32(0.0)
    if out and g >= 2:
        for j in range(nb):
            xr = Z[g, j].real
            xi = Z[g, j].imag
            ar = a_r[j]
            ai = a_i[j]
            pr = p_r[j]
            pi = p_i[j]
            er = xr - (ar * pr - ai * pi)
            ei = xi - (ar * pi + ai * pr)
            d[j] = er * er + ei * ei
            r[j] = ar * ar + ai * ai
    elif out:  # the signal's first two frames: their own power
        for j in range(nb):
            xr = Z[g, j].real
            xi = Z[g, j].imag
            m0 = xr * xr + xi * xi
            d[j] = m0
            r[j] = m0 if g == 0 else a_r[j] * a_r[j] + a_i[j] * a_i[j]
    for j in range(nb):
        xr = Z[g, j].real
        xi = Z[g, j].imag
        m0 = xr * xr + xi * xi
        pos = m0 > zero
        inv = one / np.sqrt(m0) if pos else zero
        vr = xr * inv if pos else zero
        vi = xi * inv if pos else zero
        ur = u_r[j]
        ui = u_i[j]
        # the next frame's prediction: this frame at its phase advanced by u_g conj(u_{g-1})
        p_r[j] = vr * ur + vi * ui
        p_i[j] = vi * ur - vr * ui
        u_r[j] = vr
        u_i[j] = vi
        a_r[j] = xr
        a_i[j] = xi


@njit(cache=True)
def phase_deviation_mel(Z, needed, lo, indptr, indices, data, eps, out):
    """Feature version 4's deviation (``onsets.phase_deviation``) on the frames ``needed`` (bool,
    one per frame; the others are left as they are): per frame ``f`` and bin,
    ``|X_f - X^_f|^2`` with ``X^_f = X_{f-1} u_{f-1} conj(u_{f-2})``, ``u = X / |X|`` (the frame
    before at its phase advanced by one more step; ``u = 0`` where ``X`` is zero, ``|X_f|^2``
    itself for the first two frames), and the frame before's power ``|X_{f-1}|^2``, each
    through the CSR filter bank (``dev``, ``prev``), and into ``out`` their ratio
    ``(dev + eps) / (prev + eps)``: bands x the needed frames only, in order.  ``Z``: the
    spectra's bins ``lo ..`` (those the bank reads), frames x bins.  Each run of needed frames
    starts two frames early, so every frame gets what one pass over all frames gives it.  In
    real arithmetic (numba's complex product checks for infinities at every step).

    The bins' values are computed frame by frame (``_deviation_step``), ``DEVIATION_CHUNK``
    frames of a run at a time, then filtered with the frames side by side as ``mel_power``
    does: each (band, frame) sum is still its bins' terms added in CSR order from zero, so the
    values are ``onsets._deviation_sums_plain``'s bit for bit, and the ratio is numpy's float32
    addition and division of them."""
    n_frames, nb = Z.shape
    chunk = DEVIATION_CHUNK
    dt = np.empty((chunk, nb), dtype=np.float32)  # a chunk's frames x bins, then bins x frames
    rt = np.empty((chunk, nb), dtype=np.float32)
    D = np.empty((nb, chunk), dtype=np.float32)
    R = np.empty((nb, chunk), dtype=np.float32)
    a_r = np.empty(nb, dtype=np.float32)  # the frame before
    a_i = np.empty(nb, dtype=np.float32)
    p_r = np.empty(nb, dtype=np.float32)  # its unit phasor times the conjugate of the one before's
    p_i = np.empty(nb, dtype=np.float32)
    u_r = np.empty(nb, dtype=np.float32)  # the frame before's unit phasor
    u_i = np.empty(nb, dtype=np.float32)
    acc_d = np.empty(chunk, dtype=np.float32)
    acc_r = np.empty(chunk, dtype=np.float32)
    zero = np.float32(0.0)
    column = 0  # out's column of the run's first frame
    f = 0
    while f < n_frames:
        if not needed[f]:
            f += 1
            continue
        end = f
        while end < n_frames and needed[end]:
            end += 1
        a_r[:] = zero
        a_i[:] = zero
        p_r[:] = zero
        p_i[:] = zero
        u_r[:] = zero
        u_i[:] = zero
        for g in range(max(0, f - 2), f):  # the frames that only start the run
            _deviation_step(Z, g, a_r, a_i, p_r, p_i, u_r, u_i, dt[0], rt[0], False)
        for first in range(f, end, chunk):
            count = min(chunk, end - first)
            for k in range(count):
                _deviation_step(Z, first + k, a_r, a_i, p_r, p_i, u_r, u_i, dt[k], rt[k], True)
            for j in range(nb):
                for k in range(count):
                    D[j, k] = dt[k, j]
                    R[j, k] = rt[k, j]
            for b in range(out.shape[0]):
                acc_d[:count] = zero
                acc_r[:count] = zero
                for jj in range(indptr[b], indptr[b + 1]):
                    w = data[jj]
                    sd = D[indices[jj] - lo]
                    sr = R[indices[jj] - lo]
                    for k in range(count):
                        acc_d[k] += w * sd[k]
                        acc_r[k] += w * sr[k]
                row = out[b, column + first - f:column + first - f + count]
                for k in range(count):
                    row[k] = (acc_d[k] + eps) / (acc_r[k] + eps)
        column += end - f
        f = end
