"""Table 1 trajectory functions and the Plan's stroke timing."""

from __future__ import annotations

import math

import numpy as np
import pytest

from zrob_imrl import TrajectoryError, roll, single_stroke
from zrob_imrl.trajectory import Stroke, make_plan


def test_single_stroke_is_one_period():
    f, A, B = 4.0, math.pi / 6, 0.2
    t = np.linspace(-0.1, 0.4, 5001)
    angle, vel = single_stroke(t, f, A, B)
    inside = (t >= 0) & (t <= 0.25)
    np.testing.assert_allclose(angle[inside], B + A * np.cos(2 * np.pi * f * t[inside]))
    np.testing.assert_allclose(angle[~inside], B + A)
    assert np.all(vel[~inside] == 0)
    # the lowest point B - A at half a period
    assert t[np.argmin(angle)] == pytest.approx(0.125, abs=1e-4)
    assert angle.min() == pytest.approx(B - A, abs=1e-6)
    # velocity is the derivative of the angle
    np.testing.assert_allclose(np.gradient(angle, t)[inside][5:-5], vel[inside][5:-5], rtol=0, atol=2e-3)


def test_roll_phase_and_duration():
    t = np.linspace(0, 3, 30001)
    (ar, vr), (al, vl) = roll(t, 5.0, 5.0, 0.5, 0.5, 0.1, 0.1, math.pi, 2.0)
    on = t <= 2.0
    np.testing.assert_allclose(ar[on], 0.1 + 0.5 * np.cos(2 * np.pi * 5 * t[on]))
    np.testing.assert_allclose(al[on], 0.1 + 0.5 * np.cos(2 * np.pi * 5 * t[on] + np.pi), atol=1e-12)
    np.testing.assert_allclose(ar[~on], 0.6)
    assert np.all(vr[~on] == 0) and np.all(vl[~on] == 0)


@pytest.mark.parametrize("kwargs, name", [
    (dict(f=0.5, A=0.5, B=0.1), "f"), (dict(f=12.5, A=0.5, B=0.1), "f"),
    (dict(f=5, A=0.3, B=0.1), "A"), (dict(f=5, A=0.9, B=0.1), "A"),
    (dict(f=5, A=0.5, B=-0.1), "B"), (dict(f=5, A=0.5, B=0.6), "B"),
    (dict(f=float("nan"), A=0.5, B=0.1), "f"),
])
def test_single_stroke_rejects_out_of_range(kwargs, name):
    with pytest.raises(TrajectoryError, match=f"^{name} = .* outside Table 1's range"):
        single_stroke(0.0, **kwargs)


def test_roll_limits_differ_from_single_stroke():
    roll(0.0, 15.0, 1.0, 0.5, 0.5, 0.1, 0.1, 0.0, 30.0)  # 15 Hz and 30 s are allowed for a roll
    with pytest.raises(TrajectoryError, match="f_r = 15.5"):
        roll(0.0, 15.5, 1.0, 0.5, 0.5, 0.1, 0.1, 0.0, 1.0)
    with pytest.raises(TrajectoryError, match="phase"):
        roll(0.0, 5, 5, 0.5, 0.5, 0.1, 0.1, 7.0, 1.0)
    with pytest.raises(TrajectoryError, match="duration = 31"):
        roll(0.0, 5, 5, 0.5, 0.5, 0.1, 0.1, 0.0, 31)


def test_plan_puts_lowest_point_on_the_note():
    s = Stroke("right", 0.3, 8.0, 0.5, 0.2)
    plan = make_plan(1.0, ["right", "left"], [s], {"left": 0.4})
    t = np.linspace(0, 1, 100001)
    angle, vel, acc = plan.evaluate("right", t)
    assert t[np.argmin(angle)] == pytest.approx(0.3, abs=1e-5)
    assert plan.start == pytest.approx(0.0) and plan.end == pytest.approx(1.0)
    # same curve as the Table 1 function started half a period earlier
    ref, ref_v = single_stroke(t, 8.0, 0.5, 0.2, t0=0.3 - 1 / 16)
    np.testing.assert_allclose(angle, ref, atol=1e-12)
    np.testing.assert_allclose(vel, ref_v, atol=1e-9)
    smooth = (np.abs(t - s.start) > 1e-4) & (np.abs(t - s.end) > 1e-4)  # acceleration jumps there
    np.testing.assert_allclose(np.gradient(vel, t)[smooth], acc[smooth], atol=0.5)
    left, _, _ = plan.evaluate("left", t)
    assert np.all(left == 0.4)


def test_close_strokes_meet_at_the_midpoint_without_a_jump():
    # 8 Hz strokes need 125 ms; these are 80 ms apart, so the arm turns back early
    strokes = [Stroke("right", 0.0, 8.0, 0.5, 0.2), Stroke("right", 0.08, 8.0, 0.5, 0.2)]
    plan = make_plan(0.2, ["right"], strokes)
    t = np.linspace(-0.1, 0.2, 300001)
    angle, vel, _ = plan.evaluate("right", t)
    assert np.max(np.abs(np.diff(angle))) < 1e-4           # continuous position
    mid = np.argmin(np.abs(t - 0.04))
    assert angle[mid] < 0.2 + 0.5 - 1e-3                    # did not reach the top
    lows = t[1:-1][(angle[1:-1] < angle[:-2]) & (angle[1:-1] < angle[2:])]
    np.testing.assert_allclose(lows, [0.0, 0.08], atol=2e-6)


def test_plan_rejects_two_strokes_of_one_arm_at_once():
    with pytest.raises(TrajectoryError, match="cannot hit twice at once"):
        make_plan(1.0, ["right"], [Stroke("right", 0.1, 5, 0.5, 0.1), Stroke("right", 0.1, 6, 0.5, 0.1)])
    with pytest.raises(TrajectoryError, match="unknown arm"):
        make_plan(1.0, ["right"], [Stroke("left", 0.1, 5, 0.5, 0.1)])


def test_roll_plan_is_the_table_1_roll():
    from zrob_imrl.trajectory import RollPlan, roll

    p = dict(f_r=7.0, f_l=9.5, A_r=0.5, A_l=0.6, B_r=0.2, B_l=0.4, phase=2.0)
    plan = RollPlan(1.0, ("right", "left"), length=0.62, t0=0.15, **p)
    t = np.linspace(-0.2, 1.2, 2801)
    (ar, vr), (al, vl) = roll(t, duration=0.62, t0=0.15, **p)
    for arm, a, v in (("right", ar, vr), ("left", al, vl)):
        angle, velocity, _ = plan.evaluate(arm, t)
        np.testing.assert_array_equal(angle, a)
        np.testing.assert_array_equal(velocity, v)
    assert plan.hold == pytest.approx({"right": 0.7, "left": 0.4 + 0.6 * math.cos(2.0)})
    assert (plan.start, plan.end) == (0.0, 1.0)
    with pytest.raises(TrajectoryError, match="f_r = 16.0 is outside"):
        RollPlan(1.0, ("right", "left"), length=0.5, **{**p, "f_r": 16.0})
