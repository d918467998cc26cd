"""The microphone's white noise: ``rng.standard_normal(n, dtype=np.float32)``, compiled.

A take's room noise is 79 380 float32 normals of its own generator (``default_rng``,
PCG64).  NumPy draws them one at a time through the bit generator's function pointer;
here the same PCG64 step (128-bit LCG, XSL-RR output, the 32-bit halves buffered as
NumPy buffers them) and the same float ziggurat (NumPy's ``random_standard_normal_f``
with its tables: the wedge test in double precision, the tail by ``log1pf``) run in one
compiled loop, so the samples are the same bits and the generator's state afterwards is
the same (it is written back: the take's later draws do not change).
``tests/test_noise.py`` compares the two on many seeds and lengths.

Any other bit generator, or a numba without the ziggurat tables, goes through NumPy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

try:  # NumPy's float ziggurat tables, as numba's port of NumPy's generator carries them
    from numba.np.random._constants import (fi_float, ki_float, wi_float, ziggurat_nor_inv_r_f,
                                            ziggurat_nor_r_f)
except ImportError:  # pragma: no cover - a numba that moved them: NumPy's own loop
    fi_float = None

_M64 = (1 << 64) - 1
#: PCG64's default 128-bit multiplier, high and low words
_MUL_HI = np.uint64(2549297995355413924)
_MUL_LO = np.uint64(4865540595714422341)


@njit(cache=True, inline="always")
def _mulhi(a, b):
    """The high 64 bits of the 128-bit product of two uint64."""
    m = np.uint64(0xFFFFFFFF)
    s = np.uint64(32)
    a0, a1 = a & m, a >> s
    b0, b1 = b & m, b >> s
    p00, p01, p10, p11 = a0 * b0, a0 * b1, a1 * b0, a1 * b1
    mid = (p00 >> s) + (p01 & m) + (p10 & m)
    return p11 + (p01 >> s) + (p10 >> s) + (mid >> s)


@njit(cache=True, inline="always")
def _next64(st):
    """PCG64 (``pcg64_random_r``): step the state ``st[0:2]`` (high, low) by the increment
    ``st[2:4]``, return the XSL-RR output of the new state."""
    hi, lo = st[0], st[1]
    nlo = lo * _MUL_LO
    nhi = hi * _MUL_LO + lo * _MUL_HI + _mulhi(lo, _MUL_LO)
    lo2 = nlo + st[3]
    nhi = nhi + st[2] + (np.uint64(1) if lo2 < nlo else np.uint64(0))
    st[0], st[1] = nhi, lo2
    v = nhi ^ lo2
    rot = nhi >> np.uint64(58)
    return (v >> rot) | (v << ((np.uint64(64) - rot) & np.uint64(63)))


@njit(cache=True, inline="always")
def _next32(st):
    """PCG64's ``next_uint32``: the low half of a new 64-bit output, its high half kept
    (``st[4]`` = has_uint32, ``st[5]`` = the kept half) for the next call."""
    if st[4] != np.uint64(0):
        st[4] = np.uint64(0)
        return np.uint32(st[5])
    x = _next64(st)
    st[4] = np.uint64(1)
    st[5] = x >> np.uint64(32)
    return np.uint32(x & np.uint64(0xFFFFFFFF))


@njit(cache=True, inline="always")
def _next_float(st):
    return np.float32(_next32(st) >> np.uint32(8)) * np.float32(1.0 / 16777216.0)


@njit(cache=True)
def _fill(st, out, wi, ki, fi, r_f, inv_r_f):
    """NumPy's ``random_standard_normal_fill_f`` on the PCG64 state ``st``."""
    for i in range(out.shape[0]):
        while True:
            r = _next32(st)
            idx = r & np.uint32(0xFF)
            rabs = (r >> np.uint32(9)) & np.uint32(0x007FFFFF)
            x = np.float32(rabs) * wi[idx]
            if (r >> np.uint32(8)) & np.uint32(1):
                x = -x
            if rabs < ki[idx]:
                break
            if idx == 0:
                while True:
                    xx = -inv_r_f * np.float32(math.log1p(-_next_float(st)))
                    yy = -np.float32(math.log1p(-_next_float(st)))
                    if yy + yy > xx * xx:
                        x = -(r_f + xx) if (rabs >> np.uint32(8)) & np.uint32(1) else r_f + xx
                        break
                break
            u = (fi[idx - 1] - fi[idx]) * _next_float(st) + fi[idx]
            if np.float64(u) < math.exp(-0.5 * np.float64(x) * np.float64(x)):
                break
        out[i] = x


def standard_normal_f32(rng: np.random.Generator, n: int) -> np.ndarray:
    """``rng.standard_normal(n, dtype=np.float32)``: the same samples, the same state after."""
    bg = rng.bit_generator
    if fi_float is None or type(bg) is not np.random.PCG64:
        return rng.standard_normal(n, dtype=np.float32)
    s = bg.state
    state, inc = s["state"]["state"], s["state"]["inc"]
    st = np.array([state >> 64, state & _M64, inc >> 64, inc & _M64, s["has_uint32"], s["uinteger"]],
                  dtype=np.uint64)
    out = np.empty(n, dtype=np.float32)
    _fill(st, out, wi_float, ki_float, fi_float, ziggurat_nor_r_f, ziggurat_nor_inv_r_f)
    bg.state = {"bit_generator": "PCG64", "state": {"state": (int(st[0]) << 64) | int(st[1]), "inc": inc},
                "has_uint32": int(st[4]), "uinteger": int(st[5])}
    return out
