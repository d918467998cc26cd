"""The compiled float32 normals (``sim.noise``) are NumPy's, bit for bit, and leave the
generator where NumPy leaves it."""

from __future__ import annotations

import numpy as np
import pytest

from zrob_imrl.sim.noise import standard_normal_f32, ziggurat_nor_r_f


def _pair(seed: int, odd_half: bool):
    a, b = np.random.default_rng(seed), np.random.default_rng(seed)
    if odd_half:  # a 32-bit half of the last 64-bit output is kept by the bit generator
        for g in (a, b):
            g.integers(2**31, dtype=np.uint32)
    return a, b


@pytest.mark.parametrize("seed", [0, 1, 7, 20240501, 2**31 - 1])
@pytest.mark.parametrize("n", [0, 1, 2, 5, 79_380])
@pytest.mark.parametrize("odd_half", [False, True])
def test_the_samples_and_the_state_after_are_numpys(seed, n, odd_half):
    a, b = _pair(seed, odd_half)
    x = a.standard_normal(n, dtype=np.float32)
    y = standard_normal_f32(b, n)
    assert y.dtype == np.float32 and y.shape == (n,)
    assert x.tobytes() == y.tobytes()
    assert a.bit_generator.state == b.bit_generator.state
    assert a.random(3).tobytes() == b.random(3).tobytes()  # later draws of the take unchanged


def test_a_long_draw_through_the_tail_and_the_wedges_is_numpys():
    a, b = _pair(3, True)
    x = a.standard_normal(2_000_000, dtype=np.float32)
    y = standard_normal_f32(b, 2_000_000)
    # beyond the ziggurat's base strip only the tail branch (log1pf) draws: it was taken
    assert (np.abs(y) > ziggurat_nor_r_f).sum() > 100
    assert x.tobytes() == y.tobytes()
    assert a.bit_generator.state == b.bit_generator.state


def test_another_bit_generator_goes_through_numpy():
    a, b = np.random.Generator(np.random.Philox(5)), np.random.Generator(np.random.Philox(5))
    assert a.standard_normal(1000, dtype=np.float32).tobytes() == standard_normal_f32(b, 1000).tobytes()
    assert a.random(3).tobytes() == b.random(3).tobytes()
