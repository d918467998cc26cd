"""MIT-mode packing (robot.mit) against the simulated motor's independent codec."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings, strategies as st

from zrob_imrl.errors import DriverError
from zrob_imrl.robot import mit
from zrob_imrl.robot.sim import SimAkMotor

MODELS = sorted(mit.MODELS)


def test_special_frames_and_models():
    assert mit.ENTER == bytes.fromhex("FFFFFFFFFFFFFFFC")
    assert mit.EXIT == bytes.fromhex("FFFFFFFFFFFFFFFD")
    assert mit.ZERO == bytes.fromhex("FFFFFFFFFFFFFFFE")
    assert set(MODELS) == {"AK80-6", "AK60-6", "AK80-9", "AK70-10"}
    assert mit.is_special(mit.EXIT) and not mit.is_special(b"\xff" * 8)
    lim = mit.limits_for("AK80-9", v_max=30.0, t_max=0)
    assert lim.v_max == 30.0 and lim.t_max == mit.MODELS["AK80-9"].t_max
    with pytest.raises(DriverError, match="unknown AK motor model 'AK99'"):
        mit.limits_for("AK99")


def test_known_bit_layout():
    lim = mit.MODELS["AK80-9"]
    top = mit.pack_command(mit.Command(12.5, 50.0, 500.0, 5.0, 18.0), lim)
    assert top == b"\xff" * 8
    low = mit.pack_command(mit.Command(-12.5, -50.0, 0.0, 0.0, -18.0), lim)
    assert low == b"\x00" * 8
    mid = mit.pack_command(mit.Command(0.0, 50.0, 0.0, 5.0, -18.0), lim)  # v, kd all ones
    assert mid[2] == 0xFF and mid[3] == 0xF0 and mid[5] == 0xFF and mid[6] == 0xF0


@settings(max_examples=200, deadline=None)
@given(model=st.sampled_from(MODELS), p=st.floats(-12.5, 12.5), v=st.floats(-1, 1),
       kp=st.floats(0, 500), kd=st.floats(0, 5), t=st.floats(-1, 1))
def test_command_round_trip_through_the_independent_decoder(model, p, v, kp, kd, t):
    lim = mit.MODELS[model]
    v, t = v * lim.v_max, t * lim.t_max
    data = mit.pack_command(mit.Command(p, v, kp, kd, t), lim)
    got = SimAkMotor(1, model).decode(data)
    steps = (mit.step(-lim.p_max, lim.p_max, 16), mit.step(-lim.v_max, lim.v_max, 12),
             mit.step(0, lim.kp_max, 12), mit.step(0, lim.kd_max, 12), mit.step(-lim.t_max, lim.t_max, 12))
    for want, have, q in zip((p, v, kp, kd, t), got, steps):
        assert abs(want - have) <= q / 2 + 1e-9
    back = mit.unpack_command(data, lim)
    assert abs(back.position - p) <= steps[0] / 2 + 1e-9


@settings(max_examples=200, deadline=None)
@given(model=st.sampled_from(MODELS), p=st.floats(-12.5, 12.5), v=st.floats(-1, 1), i=st.floats(-1, 1),
       temp=st.integers(-20, 127), err=st.integers(0, 6), short=st.booleans(), mid=st.integers(1, 127))
def test_reply_round_trip(model, p, v, i, temp, err, short, mid):
    m = SimAkMotor(mid, model, position=p, temperature=temp, error=err, short_replies=short)
    lim = mit.MODELS[model]
    m.velocity, m.torque = v * lim.v_max, i * lim.t_max
    data = m.encode_reply()
    assert len(data) == (6 if short else 8)
    r = mit.unpack_reply(data, lim)
    assert r.motor_id == mid
    assert abs(r.position - p) <= mit.step(-12.5, 12.5, 16)
    assert abs(r.velocity - m.velocity) <= mit.step(-lim.v_max, lim.v_max, 12)
    assert abs(r.current - m.torque) <= mit.step(-lim.t_max, lim.t_max, 12)
    if short:
        assert r.temperature is None and r.error == 0
    else:
        assert r.temperature == temp and r.error == err and r.error_text == mit.ERROR_CODES[err]


@settings(max_examples=300, deadline=None)
@given(st.binary(min_size=0, max_size=12), st.sampled_from(MODELS))
def test_reply_decoder_never_crashes(data, model):
    try:
        r = mit.unpack_reply(data, mit.MODELS[model])
    except DriverError:
        assert len(data) not in (6, 8)
    else:
        assert len(data) in (6, 8) and math.isfinite(r.position) and r.error_text


def test_non_finite_command_is_refused():
    with pytest.raises(DriverError, match="non-finite"):
        mit.pack_command(mit.Command(float("nan")), mit.MODELS["AK60-6"])
