"""Simulated ZRob arm: commanded first joint, passive spring-loaded gripper joint, drum contact.

The paper (section 3.1, Eqs. 1-5) models each arm as a Pendubot whose first joint
``theta`` is position/velocity controlled and whose second joint ``phi`` (the stick
relative to the first link) is passive, held by springs.  With ``theta`` imposed, only
the second equation of motion is left::

    (delta + beta cos phi) theta'' + delta phi'' + beta sin(phi) theta'^2
        = tau_ext - k (phi - phi_rest) - c phi' - m g r2 cos(theta + phi)
    delta = I + m r2^2,  beta = m L1 r2

(the paper prints the centrifugal term without ``sin phi``; the Lagrangian has it, see
``docs/contact.md``).  ``tau_ext`` is the moment about the gripper pivot of the drum
membrane's force on the stick tip (Hunt-Crossley contact) plus the gripper's hard stops.

The motor's PID is modelled as a critically damped second-order tracking of the
commanded angle and velocity (time constant ``ArmParams.tracking_tau``, a few ms) so that
the actual theta, theta' and theta'' stay bounded where the command has a velocity
cusp; ``tracking_tau = 0`` imposes the command exactly.

The integrator is a fixed-step classical Runge-Kutta (RK4) loop compiled with numba:
a coarse step in free flight, a fine step whenever the tip is close to the membrane,
steps split at every breakpoint of the command, and contact onsets located inside a
step by cubic Hermite interpolation of the tip height.  Times are pattern time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np
from numba import njit

from ..config import ArmConfig, ArmParams, Config, DrumParams, SimParams
from ..errors import SimError
from ..trajectory import Plan

G = 9.81  # m/s^2

# ---------------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------------


#: The two built-in arms of the default config: the right gripper has stiff, well damped
#: springs (natural frequency 15.8 Hz, damping ratio 0.2); the left has soft, lightly
#: damped ones (8.6 Hz, 0.03), so it rebounds where the right one buzzes or taps once.
DEFAULT_ARMS: dict[str, ArmParams] = {a.name: a.physics for a in Config().arms}


def default_arm(arm: str) -> ArmParams:
    """The built-in parameters of arm ``"right"`` (stiffer spring) or ``"left"`` (softer)."""
    try:
        return DEFAULT_ARMS[arm]
    except KeyError:
        raise SimError(f"no default arm {arm!r}; known arms are {sorted(DEFAULT_ARMS)}") from None


# ---------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Hit:
    """One contact onset: pattern time (s), arm name, downward tip speed at impact (m/s)."""

    time: float
    arm: str
    velocity: float


@dataclass(frozen=True)
class ArmTrace:
    """Telemetry of one simulated arm, sampled at the integrator's step ends.

    ``t`` is pattern time (s, not uniformly spaced: finer near contact); ``theta`` and
    ``phi`` in rad, ``theta_dot`` and ``phi_dot`` in rad/s, ``tip_y`` the tip height
    relative to the motor axis (m).  ``hits`` is an (n, 2) array of (time s, impact
    velocity m/s downward).
    """

    arm: str
    t: np.ndarray
    theta: np.ndarray
    theta_dot: np.ndarray
    phi: np.ndarray
    phi_dot: np.ndarray
    tip_y: np.ndarray
    hits: np.ndarray

    @property
    def hit_times(self) -> np.ndarray:
        return self.hits[:, 0]

    @property
    def hit_velocities(self) -> np.ndarray:
        return self.hits[:, 1]


@dataclass(frozen=True)
class SimResult:
    """Both arms' traces and all hits in time order."""

    traces: Mapping[str, ArmTrace]
    hits: list[Hit] = field(default_factory=list)

    def hit_times(self, arm: str | None = None) -> np.ndarray:
        return np.array([h.time for h in self.hits if arm is None or h.arm == arm])


# ---------------------------------------------------------------------------------
# The compiled core
# ---------------------------------------------------------------------------------

# layout of the parameter vector handed to the compiled code
(_L1, _L2, _R2, _M, _DELTA, _BETA, _K, _PHI_REST, _C, _PHI_MIN, _PHI_MAX, _STOP_K,
 _STOP_C, _WN, _YD, _XMIN, _XMAX, _KC, _N, _CH, _VMAX, _AMAX, _NPAR) = range(23)
#: gripper angle from a hard stop below which the fine step is used, rad
_STOP_MARGIN = 0.01


@njit(cache=True, inline="always")
def _command(t, k, times, half, w, A, B, bounds, hold, n):
    """Commanded (angle, velocity, acceleration, k) at time ``t``; mirrors Plan.evaluate.

    ``k`` is the index of the stroke owning the previous query; times only increase,
    so the search walks forward.
    """
    if n == 0:
        return hold, 0.0, 0.0, 0
    while k < n - 1 and t > bounds[k]:
        k += 1
    tau = t - times[k]
    if abs(tau) <= half[k]:
        c = math.cos(w[k] * tau)
        s = math.sin(w[k] * tau)
        return B[k] - A[k] * c, A[k] * w[k] * s, A[k] * w[k] * w[k] * c, k
    return B[k] + A[k], 0.0, 0.0, k


@njit(cache=True, inline="always")
def _deriv(p, thc, thcd, thcdd, th, thd, ph, phd):
    """Right-hand side for the command (angle, velocity, acceleration) at this time:
    returns (theta', theta'', phi', phi'')."""
    wn = p[_WN]
    if wn > 0.0:
        thdd = wn * wn * (thc - th) + 2.0 * wn * (thcd - thd)
        # the motor saturates along its torque-speed line: the acceleration it can give
        # falls from max_accel at rest to 0 at max_speed in the direction of motion;
        # a smooth (tanh) limit keeps the right-hand side smooth for RK4
        amax = p[_AMAX]
        r = thd / p[_VMAX]
        hi = amax * max(1.0 - r, 0.0)
        lo = -amax * max(1.0 + r, 0.0)
        mid = 0.5 * (hi + lo)
        half_span = 0.5 * (hi - lo)
        thdd = mid + half_span * math.tanh((thdd - mid) / half_span)
    else:
        th = thc
        thd = thcd
        thdd = thcdd
    sth = math.sin(th)
    cth = math.cos(th)
    sph = math.sin(ph)
    cph = math.cos(ph)
    cps = cth * cph - sth * sph  # cos(theta + phi)
    sps = sth * cph + cth * sph  # sin(theta + phi)
    L2 = p[_L2]
    tau = -p[_K] * (ph - p[_PHI_REST]) - p[_C] * phd - p[_M] * G * p[_R2] * cps
    # drum membrane on the stick tip
    x = p[_L1] * cth + L2 * cps
    d = p[_YD] - (p[_L1] * sth + L2 * sps)
    if d > 0.0 and p[_XMIN] <= x <= p[_XMAX]:
        dd = -(p[_L1] * cth * thd + L2 * cps * (thd + phd))
        dn = d * math.sqrt(d) if p[_N] == 1.5 else d ** p[_N]
        f = p[_KC] * dn * (1.0 + 1.5 * p[_CH] * dd)
        if f > 0.0:
            tau += L2 * cps * f
    # gripper hard stops
    if ph > p[_PHI_MAX]:
        e = ph - p[_PHI_MAX]
        f = p[_STOP_K] * e * math.sqrt(e) * (1.0 + 1.5 * p[_STOP_C] * phd)
        if f > 0.0:
            tau -= f
    elif ph < p[_PHI_MIN]:
        e = p[_PHI_MIN] - ph
        f = p[_STOP_K] * e * math.sqrt(e) * (1.0 - 1.5 * p[_STOP_C] * phd)
        if f > 0.0:
            tau += f
    phdd = (tau - (p[_DELTA] + p[_BETA] * cph) * thdd - p[_BETA] * sph * thd * thd) / p[_DELTA]
    return thd, thdd, phd, phdd


@njit(cache=True, inline="always")
def _tip(p, th, thd, ph, phd):
    """Tip gap to the membrane (m, +inf beside the drum), its rate, and the tip height."""
    ps = th + ph
    x = p[_L1] * math.cos(th) + p[_L2] * math.cos(ps)
    y = p[_L1] * math.sin(th) + p[_L2] * math.sin(ps)
    yd = p[_L1] * math.cos(th) * thd + p[_L2] * math.cos(ps) * (thd + phd)
    if p[_XMIN] <= x <= p[_XMAX]:
        return y - p[_YD], yd, y
    return np.inf, yd, y


@njit(cache=True)
def _hermite_root(g0, d0, g1, d1, h):
    """Root in [0, h] of the cubic Hermite through (0, g0, d0), (h, g1, d1) with g0 > 0 >= g1.

    Returns (s, slope at the root).  Bisection then Newton polish: robust and exact to
    rounding for the cubic.
    """
    a0, a1 = g0, d0 * h
    a2 = -3.0 * g0 - 2.0 * d0 * h + 3.0 * g1 - d1 * h
    a3 = 2.0 * g0 + d0 * h - 2.0 * g1 + d1 * h
    lo, hi = 0.0, 1.0
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        v = a0 + mid * (a1 + mid * (a2 + mid * a3))
        if v > 0.0:
            lo = mid
        else:
            hi = mid
    s = 0.5 * (lo + hi)
    slope = (a1 + s * (2.0 * a2 + 3.0 * s * a3)) / h
    return s * h, slope


@njit(cache=True)
def _integrate(p, times, half, w, A, B, bounds, hold, breaks, t0, t1, th0, ph0,
               dt, dt_fine, margin, vmin, rec_from):
    """RK4 from rest at (t0, th0, ph0) to t1; returns telemetry and hits (time, v)."""
    n = times.shape[0]
    cap = int((t1 - t0) / dt_fine) + breaks.shape[0] + 16
    rt = np.empty(cap)
    rth = np.empty(cap)
    rthd = np.empty(cap)
    rph = np.empty(cap)
    rphd = np.empty(cap)
    ry = np.empty(cap)
    hits = np.empty((256, 2))
    nh = 0
    nr = 0
    t = t0
    th, thd, ph, phd = th0, 0.0, ph0, 0.0
    k = 0
    ib = 0
    nb = breaks.shape[0]
    wn = p[_WN]
    g, gd, y = _tip(p, th, thd, ph, phd)
    # the command at the step's start; an RK4 step needs it at t, t + h/2 (stages 2 and 3)
    # and t + h (stage 4, which is the next step's t): each is evaluated once
    q0, q1, q2, k = _command(t, k, times, half, w, A, B, bounds, hold, n)
    while t < t1 - 1e-12:
        while ib < nb and breaks[ib] <= t + 1e-12:
            ib += 1
        t_lim = t1
        if ib < nb and breaks[ib] < t_lim:
            t_lim = breaks[ib]
        fine = (g < margin + dt * abs(gd)
                or ph > p[_PHI_MAX] - _STOP_MARGIN - dt * abs(phd)
                or ph < p[_PHI_MIN] + _STOP_MARGIN + dt * abs(phd))
        h = dt_fine if fine else dt
        if t + h > t_lim - 1e-12:
            h = t_lim - t
        # one RK4 step (theta is a state only when the tracking lag is modelled)
        while True:
            a1, b1, c1, e1 = _deriv(p, q0, q1, q2, th, thd, ph, phd)
            m0, m1, m2, kk = _command(t + 0.5 * h, k, times, half, w, A, B, bounds, hold, n)
            a2, b2, c2, e2 = _deriv(p, m0, m1, m2, th + 0.5 * h * a1, thd + 0.5 * h * b1,
                                     ph + 0.5 * h * c1, phd + 0.5 * h * e1)
            a3, b3, c3, e3 = _deriv(p, m0, m1, m2, th + 0.5 * h * a2, thd + 0.5 * h * b2,
                                    ph + 0.5 * h * c2, phd + 0.5 * h * e2)
            tn = t + h
            n0, n1, n2, kk = _command(tn, kk, times, half, w, A, B, bounds, hold, n)
            a4, b4, c4, e4 = _deriv(p, n0, n1, n2, th + h * a3, thd + h * b3, ph + h * c3, phd + h * e3)
            nth = th + h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
            nthd = thd + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            nph = ph + h / 6.0 * (c1 + 2.0 * c2 + 2.0 * c3 + c4)
            nphd = phd + h / 6.0 * (e1 + 2.0 * e2 + 2.0 * e3 + e4)
            if wn <= 0.0:
                nth, nthd = n0, n1
            ng, ngd, ny = _tip(p, nth, nthd, nph, nphd)
            if h > dt_fine and (ng < margin or nph > p[_PHI_MAX] - _STOP_MARGIN
                                or nph < p[_PHI_MIN] + _STOP_MARGIN):
                # a coarse step came too close to the membrane or a stop: redo it finely
                h = min(dt_fine, t_lim - t)
                continue
            break
        if g > 0.0 and ng <= 0.0 and g < np.inf:
            s, slope = _hermite_root(g, gd, ng, ngd, h)
            if -slope >= vmin and t + s >= rec_from:
                if nh == hits.shape[0]:
                    bigger = np.empty((2 * nh, 2))
                    bigger[:nh] = hits
                    hits = bigger
                hits[nh, 0] = t + s
                hits[nh, 1] = -slope
                nh += 1
        t, th, thd, ph, phd, k = tn, nth, nthd, nph, nphd, kk
        q0, q1, q2 = n0, n1, n2
        g, gd, y = ng, ngd, ny
        if not (math.isfinite(ph) and math.isfinite(phd)):
            return rt[:0], rth[:0], rthd[:0], rph[:0], rphd[:0], ry[:0], hits[:0], False
        if t >= rec_from and nr < cap:
            rt[nr] = t
            rth[nr] = th
            rthd[nr] = thd
            rph[nr] = ph
            rphd[nr] = phd
            ry[nr] = y
            nr += 1
    return (rt[:nr].copy(), rth[:nr].copy(), rthd[:nr].copy(), rph[:nr].copy(), rphd[:nr].copy(),
            ry[:nr].copy(), hits[:nh].copy(), True)


# ---------------------------------------------------------------------------------
# Python side
# ---------------------------------------------------------------------------------


def _param_vector(arm: ArmParams, drum: DrumParams) -> np.ndarray:
    p = np.zeros(_NPAR)
    p[_L1], p[_L2], p[_R2], p[_M] = arm.L1, arm.L2, arm.r2, arm.m
    p[_DELTA], p[_BETA] = arm.delta, arm.beta
    p[_K], p[_PHI_REST], p[_C] = arm.k, arm.phi_rest, arm.c
    p[_PHI_MIN], p[_PHI_MAX], p[_STOP_K], p[_STOP_C] = arm.phi_min, arm.phi_max, arm.stop_k, arm.stop_c
    p[_WN] = 1.0 / arm.tracking_tau if arm.tracking_tau > 0 else 0.0
    p[_YD], p[_XMIN], p[_XMAX] = drum.height, drum.x_min, drum.x_max
    p[_KC], p[_N], p[_CH] = drum.k_c, drum.n, drum.c_h
    p[_VMAX], p[_AMAX] = arm.max_speed, arm.max_accel
    return p


def _stroke_arrays(plan: Plan, arm: str):
    """Stroke parameters of ``arm`` as arrays, the stroke boundaries and the breakpoints.

    Breakpoints are the instants where the command is not smooth (stroke starts and
    ends, the boundary between overlapping strokes); the integrator never steps over one.
    """
    times, half, f, A, B, bounds = plan.stroke_arrays(arm)
    w = 2.0 * math.pi * f
    breaks = np.unique(np.concatenate([times - half, times + half, bounds]))
    return times, half, w, A, B, bounds, breaks


def hold_angle(plan: Plan, arm: str) -> float:
    """Angle (rad) the arm rests at before its first stroke."""
    strokes = plan.arm_strokes(arm)
    if strokes:
        return strokes[0].top
    return float(plan.hold.get(arm, 0.0))


def static_phi(theta: float, arm: ArmParams) -> float:
    """Gripper angle (rad) where the spring balances gravity with the first link at ``theta``.

    Solves k (phi - phi_rest) + m g r2 cos(theta + phi) = 0 by Newton's method; the
    root is unique because k > m g r2 for any usable spring.
    """
    mgr = arm.m * G * arm.r2
    phi = arm.phi_rest
    for _ in range(50):
        f = arm.k * (phi - arm.phi_rest) + mgr * math.cos(theta + phi)
        df = arm.k - mgr * math.sin(theta + phi)
        step = f / df
        phi -= step
        if abs(step) < 1e-14:
            break
    return phi


def simulate_arm(plan: Plan, arm: str, params: ArmParams, drum: DrumParams | None = None,
                 sim: SimParams | None = None, t_start: float | None = None,
                 t_end: float | None = None, phi0: float | None = None) -> ArmTrace:
    """Simulate one arm playing its strokes of ``plan``.

    The arm starts at rest at its hold angle, the stick at static equilibrium (or at
    ``phi0`` rad, released at rest), ``settle`` seconds before its first stroke (or at
    ``t_start`` if that is earlier).  Telemetry and hits are reported from ``t_start``
    (default: the simulation start) to ``t_end`` (default: ``plan.end + sim.tail``).
    """
    drum = drum or DrumParams()
    sim = sim or SimParams()
    params.validate()
    drum.validate()
    sim.validate()
    if arm not in plan.arms:
        raise SimError(f"unknown arm {arm!r}; the plan's arms are {list(plan.arms)}")
    times, half, w, A, B, bounds, breaks = _stroke_arrays(plan, arm)
    first = float(times[0] - half[0]) if len(times) else 0.0
    t0 = min(first, plan.start) - sim.settle
    if t_start is not None:
        t0 = min(t0, float(t_start))
    t1 = plan.end + sim.tail if t_end is None else float(t_end)
    rec_from = t0 if t_start is None else float(t_start)
    if not t1 > rec_from:
        raise SimError(f"t_end = {t1} s must come after t_start = {rec_from} s")
    th0 = hold_angle(plan, arm)
    ph0 = static_phi(th0, params) if phi0 is None else float(phi0)
    out = _integrate(_param_vector(params, drum), times, half, w, A, B, bounds,
                     th0, breaks, float(t0), float(t1), th0, ph0,
                     sim.dt, sim.dt_contact, sim.contact_margin, sim.min_hit_velocity,
                     float(rec_from))
    t, theta, theta_dot, phi, phi_dot, tip_y, hits, ok = out
    if not ok:
        raise SimError(f"arm {arm!r}: the simulation diverged; reduce SimParams.dt")
    return ArmTrace(arm, t, theta, theta_dot, phi, phi_dot, tip_y, hits)


def _arm_params(arms: Mapping[str, ArmParams] | Sequence[ArmConfig]) -> Mapping[str, ArmParams]:
    """Arm physics by name, from a mapping of ArmParams or from a config's list of arms."""
    if isinstance(arms, Mapping):
        return arms
    out = {}
    for a in arms:
        if not isinstance(a, ArmConfig):
            raise SimError(f"arms must map arm names to ArmParams or be a config's arms (cfg.arms), "
                           f"got an item of type {type(a).__name__}")
        out[a.name] = a.physics
    return out


def simulate(plan: Plan, arms: Mapping[str, ArmParams] | Sequence[ArmConfig] | None = None,
             drum: DrumParams | None = None, sim: SimParams | None = None,
             t_start: float | None = None, t_end: float | None = None) -> SimResult:
    """Simulate every arm of ``plan``.

    ``arms``: the arms' physics by name (``{"right": ArmParams(...)}``), or the config's
    list of arms as it is (``cfg.arms``: each arm's ``physics`` is used), default
    DEFAULT_ARMS.  So ``simulate(plan, cfg.arms, cfg.drum, cfg.sim)`` is the config's rig.
    """
    arms = DEFAULT_ARMS if arms is None else _arm_params(arms)
    missing = [a for a in plan.arms if a not in arms]
    if missing:
        raise SimError(f"no ArmParams for arm(s) {missing}; given {sorted(arms)}")
    traces = {a: simulate_arm(plan, a, arms[a], drum, sim, t_start, t_end) for a in plan.arms}
    hits = sorted((Hit(float(t), a, float(v)) for a, tr in traces.items() for t, v in tr.hits),
                  key=lambda h: (h.time, h.arm))
    return SimResult(traces, hits)


def needs_compile() -> bool:
    """True when the next simulation will compile the integrator first (20-40 s on a small box).

    The numba functions above are compiled with ``cache=True``: the machine code is kept in
    ``__pycache__`` beside this file (or in ``NUMBA_CACHE_DIR``), so the compile happens once
    per install, per CPU and per change of this file, not once per process.  False when
    this process already has it or the on-disk cache holds it for this CPU.
    """
    if _integrate.signatures:
        return False
    try:  # numba internals; if they change, assume the compile
        magic = _integrate.targetctx.codegen().magic_tuple()
        index = _integrate._cache._cache_file._load_index()
        return not any(key[1] == magic for key in index)
    except Exception:  # noqa: BLE001 - a wrong guess only costs an announcement
        return True
