"""Behaviour of the simulated ZRob arm (src/zrob_imrl/sim/arm.py).

Each test pins one physical property the learning problem relies on: single strokes
of a stiff gripper, rebounds of a soft one, sensitivity to small parameter changes
(paper Fig. 3), the linearised oscillation period, and integrator convergence.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from zrob_imrl.errors import SimError
from zrob_imrl.sim.arm import (DEFAULT_ARMS, G, default_arm, DrumParams, SimParams, simulate,
                               simulate_arm, static_phi)
from zrob_imrl.trajectory import Plan, Stroke, make_plan

B = math.pi / 12  # the config's default vertical shift


def strokes_plan(arm: str, f: float, A: float, times: list[float], b: float = B) -> Plan:
    """One arm playing single strokes whose lowest points fall at ``times``."""
    return make_plan(max(times) + 0.3, [arm], [Stroke(arm, t, f, A, b) for t in times])


def roll_plan(f: float, A: float, duration: float = 3.0) -> Plan:
    """Both arms alternating at stroke frequency ``f``: each arm strokes back to back."""
    n = int(duration * f)
    strokes = [Stroke("right", 0.1 + i / f, f, A, B) for i in range(n)]
    strokes += [Stroke("left", 0.1 + (i + 0.5) / f, f, A, B) for i in range(n)]
    return make_plan(duration, ["right", "left"], strokes)


def hits_per_stroke(hit_times: np.ndarray, times: list[float], before: float,
                    after: float) -> list[np.ndarray]:
    return [hit_times[(hit_times >= t - before) & (hit_times < t + after)] for t in times]


def sequence_changed(a, b) -> bool:
    """True when two hit lists differ in count or in some time by more than 1 ms."""
    ta = np.array([h.time for h in a.hits])
    tb = np.array([h.time for h in b.hits])
    return len(ta) != len(tb) or bool(np.abs(ta - tb).max() > 1e-3)


# ------------------------------------------------------------------ stroke behaviour


@pytest.mark.parametrize("f", [1.5, 2.0, 3.0])
def test_stiff_spring_low_frequency_gives_one_hit_per_stroke(f):
    times = [0.5, 1.3, 2.1, 2.9]
    plan = strokes_plan("right", f, math.pi / 8, times)
    tr = simulate_arm(plan, "right", DEFAULT_ARMS["right"])
    assert len(tr.hits) == len(times)
    for group in hits_per_stroke(tr.hit_times, times, 0.5 / f, 0.4):
        assert len(group) == 1


@pytest.mark.parametrize("f", [6.0, 7.0, 8.0])
def test_soft_spring_fast_large_stroke_rebounds(f):
    times = [0.3, 0.9, 1.5]
    plan = strokes_plan("left", f, math.pi / 4, times)
    tr = simulate_arm(plan, "left", DEFAULT_ARMS["left"])
    for t in times:
        sel = (tr.hit_times >= t - 0.5 / f) & (tr.hit_times < t + 0.3)
        ht, hv = tr.hit_times[sel], tr.hit_velocities[sel]
        assert 2 <= len(ht) <= 3, ht
        gaps = ht[1:] - ht[0]
        assert np.all((gaps >= 0.025) & (gaps <= 0.12)), gaps
        assert np.all(hv[1:] < 0.8 * hv[0]), hv  # rebounds are quieter


def test_default_arms_differ_in_rebounds():
    assert DEFAULT_ARMS["right"].k != DEFAULT_ARMS["left"].k
    times = [0.3, 0.9, 1.5]
    counts = {}
    for arm in ("right", "left"):
        plan = strokes_plan(arm, 7.0, math.pi / 4, times)
        counts[arm] = len(simulate_arm(plan, arm, DEFAULT_ARMS[arm]).hits)
    assert counts["right"] != counts["left"], counts


def test_stroke_that_stays_above_the_drum_is_silent():
    plan = strokes_plan("right", 3.0, math.pi / 8, [0.5], b=math.pi / 6)  # lowest point +0.13 rad
    assert len(simulate_arm(plan, "right", DEFAULT_ARMS["right"]).hits) == 0


def test_hits_fall_near_the_stroke_bottom_and_in_time_order():
    arms = ["right", "left"]
    plan = make_plan(1.0, arms, [Stroke(arms[i % 2], 0.125 * i, 8.0, 0.6, B) for i in range(8)])
    res = simulate(plan)
    times = [h.time for h in res.hits]
    assert times == sorted(times)
    for s in plan.strokes:
        mine = [h.time for h in res.hits if h.arm == s.arm and abs(h.time - s.time) < 0.06]
        assert mine, f"no hit near the stroke at {s.time}"
        assert s.time - s.half_period < mine[0] < s.time + 0.02
    assert all(h.velocity > 0 for h in res.hits)


# ------------------------------------------------------------------ sensitivity (Fig. 3)


@pytest.mark.parametrize("f", [3.5, 7.0])
def test_one_percent_changes_alter_a_three_second_roll(f):
    # rolls with rebounds; benchmarks/sensitivity_scan.py shows how common this is
    plan = roll_plan(f, math.pi / 4, duration=3.0)
    base = simulate(plan, DEFAULT_ARMS)
    faster = make_plan(plan.duration, plan.arms, [replace(s, f=s.f * 1.01) for s in plan.strokes])
    stiffer = {n: replace(a, k=1.01 * a.k) for n, a in DEFAULT_ARMS.items()}
    rest = {n: replace(a, phi_rest=1.01 * a.phi_rest) for n, a in DEFAULT_ARMS.items()}
    assert sequence_changed(base, simulate(faster, DEFAULT_ARMS)), "frequency"
    assert sequence_changed(base, simulate(plan, stiffer)), "spring stiffness"
    assert sequence_changed(base, simulate(plan, rest)), "rest angle"


# ------------------------------------------------------------------ model checks


@pytest.mark.parametrize("arm", ["right", "left"])
def test_free_oscillation_period_matches_linearised_model(arm):
    params = replace(DEFAULT_ARMS[arm], c=0.0)
    theta = 0.4
    plan = make_plan(1.2, [arm], [], hold={arm: theta})
    far = DrumParams(x_min=5.0, x_max=6.0)  # no contact
    eq = static_phi(theta, params)
    tr = simulate_arm(plan, arm, params, far, SimParams(settle=0.0, tail=0.0), phi0=eq + 1e-3)
    x = tr.phi - eq
    i = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    crossings = tr.t[i] - x[i] * (tr.t[i + 1] - tr.t[i]) / (x[i + 1] - x[i])
    period = np.mean(np.diff(crossings))
    dgrav = -params.m * G * params.r2 * math.sin(theta + eq)  # d(tau_grav)/d(phi)
    expected = 2 * math.pi / math.sqrt((params.k + dgrav) / params.delta)
    assert len(crossings) >= 5
    assert period == pytest.approx(expected, rel=0.01)
    assert np.abs(x).max() < 1.05e-3  # undamped: the amplitude neither grows nor decays much


def _convergence_plans():
    arms = ["right", "left"]
    return {
        "benchmark pattern": make_plan(1.0, arms, [Stroke(arms[i % 2], 0.125 * i, 8.0, 0.6, B)
                                                   for i in range(8)]),
        "soft fast large": strokes_plan("left", 11.0, math.pi / 4, [0.1, 0.35, 0.6, 0.85]),
        "soft rebounds": strokes_plan("left", 7.0, math.pi / 4, [0.2, 0.7]),
        "stiff buzz": strokes_plan("right", 6.0, math.pi / 4, [0.2, 0.7]),
        "stiff tap": strokes_plan("right", 2.0, math.pi / 8, [0.4, 1.2]),
        "overlapping strokes (cusps)": make_plan(1.0, arms, [Stroke(arms[i % 2], 0.08 * (i // 2) + 0.04 * (i % 2),
                                                                    9.0, 0.7, B) for i in range(24)]),
    }


@pytest.mark.parametrize("name", list(_convergence_plans()))
def test_halving_the_time_step_moves_no_hit(name):
    plan = _convergence_plans()[name]
    a = simulate(plan, DEFAULT_ARMS, sim=SimParams())
    b = simulate(plan, DEFAULT_ARMS, sim=SimParams().halved())
    assert len(a.hits) > 0
    assert [h.arm for h in a.hits] == [h.arm for h in b.hits]
    ta = np.array([h.time for h in a.hits])
    tb = np.array([h.time for h in b.hits])
    assert np.abs(ta - tb).max() <= 5e-4


def test_exact_tracking_mode_runs_and_agrees_roughly():
    plan = strokes_plan("right", 4.0, math.pi / 6, [0.3])
    lag = simulate_arm(plan, "right", DEFAULT_ARMS["right"])
    exact = simulate_arm(plan, "right", replace(DEFAULT_ARMS["right"], tracking_tau=0.0))
    assert len(exact.hits) >= 1
    assert abs(exact.hit_times[0] - lag.hit_times[0]) < 0.005


def test_tracking_lag_keeps_theta_smooth_at_a_command_cusp():
    # two strokes closer than their half periods: the commanded velocity flips at 0.375 s
    plan = strokes_plan("left", 4.0, math.pi / 4, [0.3, 0.45])
    # a motor strong enough to follow: this checks the tracking lag, not the saturation
    params = replace(DEFAULT_ARMS["left"], max_speed=1000.0, max_accel=1e6)
    tr = simulate_arm(plan, "left", params)
    _, cmd_vel, _ = plan.evaluate("left", np.array([0.375 - 1e-6, 0.375 + 1e-6]))
    jump = abs(cmd_vel[1] - cmd_vel[0])
    assert jump > 20.0  # rad/s: the command really has a cusp
    assert np.all(np.isfinite(tr.theta_dot))
    # the actual velocity never changes by more than a few steps' worth of 2 jump / tau
    step_change = np.abs(np.diff(tr.theta_dot))
    assert step_change.max() < 0.5 * jump
    # ... and it has caught up with the command five time constants later
    t_after = 0.375 + 5 * params.tracking_tau
    i = np.searchsorted(tr.t, t_after)
    _, v_cmd, _ = plan.evaluate("left", tr.t[i])
    assert abs(tr.theta_dot[i] - float(v_cmd)) < 0.1 * jump


def test_start_is_at_rest_at_static_equilibrium():
    plan = strokes_plan("right", 5.0, math.pi / 6, [0.5])
    p = DEFAULT_ARMS["right"]
    tr = simulate_arm(plan, "right", p)
    top = B + math.pi / 6
    assert tr.theta[0] == pytest.approx(top, abs=1e-9)
    eq = static_phi(top, p)
    assert p.k * (eq - p.phi_rest) + p.m * G * p.r2 * math.cos(top + eq) == pytest.approx(0, abs=1e-12)
    before = tr.t < 0.5 - 0.1 - 1e-9
    assert np.abs(tr.phi[before] - eq).max() < 1e-9


def test_t_start_and_t_end_restrict_the_report():
    plan = strokes_plan("right", 6.0, math.pi / 4, [0.2, 0.7])
    full = simulate_arm(plan, "right", DEFAULT_ARMS["right"])
    part = simulate_arm(plan, "right", DEFAULT_ARMS["right"], t_start=0.5, t_end=0.9)
    assert part.t[0] >= 0.5 and part.t[-1] == pytest.approx(0.9)
    expected = full.hits[(full.hit_times >= 0.5) & (full.hit_times <= 0.9)]
    np.testing.assert_allclose(part.hits, expected, atol=1e-12)


def test_bad_inputs_raise_sim_error():
    plan = strokes_plan("right", 5.0, math.pi / 6, [0.5])
    with pytest.raises(SimError, match="k"):
        simulate_arm(plan, "right", replace(DEFAULT_ARMS["right"], k=0.001))
    with pytest.raises(SimError, match="unknown arm"):
        simulate_arm(plan, "left", DEFAULT_ARMS["left"])
    with pytest.raises(SimError, match="no ArmParams"):
        simulate(plan, {"left": DEFAULT_ARMS["left"]})
    with pytest.raises(SimError, match="dt"):
        simulate_arm(plan, "right", DEFAULT_ARMS["right"], sim=SimParams(dt=0.0))
    with pytest.raises(SimError):
        default_arm("middle")


def test_default_parameters_are_plausible():
    for name, p in DEFAULT_ARMS.items():
        p.validate()
        assert default_arm(name) is p
        assert 0.03 <= p.m <= 0.07 and p.L1 + p.L2 < 0.6
        f_n = math.sqrt(p.k / p.delta) / (2 * math.pi)
        assert 3.0 < f_n < 30.0, (name, f_n)  # gripper natural frequency, Hz
    assert DEFAULT_ARMS["right"].k > DEFAULT_ARMS["left"].k


def test_motor_saturates_at_its_speed_and_acceleration_limits():
    # A = pi/4 at 11 Hz asks for 54 rad/s and 3700 rad/s^2; the motor cannot give that
    plan = strokes_plan("right", 11.0, math.pi / 4, [0.3])
    p = DEFAULT_ARMS["right"]
    _, cmd_v, _ = plan.evaluate("right", np.linspace(0.2, 0.4, 2001))
    assert np.abs(cmd_v).max() > 1.3 * p.max_speed
    tr = simulate_arm(plan, "right", p)
    assert np.abs(tr.theta_dot).max() <= p.max_speed * 1.001
    acc = np.diff(tr.theta_dot) / np.diff(tr.t)
    assert np.abs(acc).max() <= 2 * p.max_accel  # braking along the torque-speed line
    # a motor without limits follows the command much more closely
    free = simulate_arm(plan, "right", replace(p, max_speed=1000.0, max_accel=1e6))
    assert np.abs(free.theta_dot).max() > 1.2 * p.max_speed


@pytest.mark.parametrize("name", ["straight_eighths", "waltz_3_4", "triplets", "syncopated", "accented"])
def test_converged_on_the_shipped_patterns(name):
    from pathlib import Path

    from zrob_imrl import load_config, load_midi, plan_from_action

    cfg = load_config()
    pattern = load_midi(Path(__file__).parent.parent / "midi" / f"{name}.mid", cfg)
    arms = {a.name: a.physics for a in cfg.arms}
    for action in ([0, 0, 0, 0], [1, 1, 1, 1], [-1, -1, -1, -1], [1, -1, -1, 1], [-0.5, 0.7, 0.3, 1]):
        plan = plan_from_action(pattern, action, cfg)
        a = simulate(plan, arms, cfg.drum, cfg.sim)
        b = simulate(plan, arms, cfg.drum, cfg.sim.halved())
        assert [h.arm for h in a.hits] == [h.arm for h in b.hits], action
        shift = np.abs(np.array([h.time for h in a.hits]) - np.array([h.time for h in b.hits]))
        assert shift.max() <= 5e-4, (action, shift.max())
