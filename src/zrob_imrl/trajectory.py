"""The trajectory functions of the paper's Table 1, and the ``Plan`` both arms execute.

Angle convention (everywhere in the package): ``theta`` is the first joint's angle in
radians, measured from the horizontal, positive when the stick is raised.  A stroke
starts at the top, ``B + A``, swings down to its lowest point ``B - A`` after half a
period and returns to the top::

    single stroke:  theta(t) = B + A cos(2 pi f (t - t0)),   t0 <= t <= t0 + 1/f
    roll:           theta_r(t) = B_r + A_r cos(2 pi f_r t)
                    theta_l(t) = B_l + A_l cos(2 pi f_l t + phase),   0 <= t <= T

Outside its interval a function holds its start angle ``B + A`` (velocity 0), so a
trajectory starts and ends at rest.  The same math runs in the simulator, in the
host-side CAN streamer and in the firmware; ``docs/trajectory.md`` has the details,
including what happens when two strokes of one arm come closer than one period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable, Mapping

import numpy as np

from .errors import TrajectoryError

TWO_PI = 2.0 * math.pi

#: Table 1 of the paper: parameter -> (low, high), SI units (Hz, rad, s).
SINGLE_STROKE_RANGES: dict[str, tuple[float, float]] = {
    "f": (1.0, 12.0),
    "A": (math.pi / 8, math.pi / 4),
    "B": (0.0, math.pi / 6),
}
ROLL_RANGES: dict[str, tuple[float, float]] = {
    "f_r": (1.0, 15.0),
    "f_l": (1.0, 15.0),
    "A_r": (math.pi / 8, math.pi / 4),
    "A_l": (math.pi / 8, math.pi / 4),
    "B_r": (0.0, math.pi / 6),
    "B_l": (0.0, math.pi / 6),
    "phase": (0.0, TWO_PI),
    "duration": (0.0, 30.0),
}
_UNITS = {"f": "Hz", "A": "rad", "B": "rad", "phase": "rad", "duration": "s"}
# Values computed from floats (for example pi/8 read back from YAML) may miss a bound
# by rounding; accept that much.
_TOL = 1e-9


def _unit(name: str) -> str:
    return _UNITS.get(name.split("_")[0], "")


def check_param(name: str, value: float, ranges: Mapping[str, tuple[float, float]]) -> float:
    """Return ``value`` as float if it lies in its Table 1 range, else raise.

    The error names the parameter, the value and the allowed range with its unit.
    """
    lo, hi = ranges[name]
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TrajectoryError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(v) or v < lo - _TOL or v > hi + _TOL:
        unit = _unit(name)
        raise TrajectoryError(
            f"{name} = {value!r} is outside Table 1's range [{lo:.6g}, {hi:.6g}] {unit}".rstrip()
        )
    return v


def _as_time(t: np.ndarray | float) -> np.ndarray:
    return np.asarray(t, dtype=float)


def _cosine(t: np.ndarray, f: float, A: float, B: float, t0: float, end: float,
            phase: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """B + A cos(2 pi f (t - t0) + phase) on [t0, end]; hold B + A cos(phase) outside."""
    w = TWO_PI * f
    arg = w * (t - t0) + phase
    inside = (t >= t0) & (t <= end)
    hold = B + A * math.cos(phase)
    angle = np.where(inside, B + A * np.cos(arg), hold)
    velocity = np.where(inside, -A * w * np.sin(arg), 0.0)
    acceleration = np.where(inside, -A * w * w * np.cos(arg), 0.0)
    return angle, velocity, acceleration


def single_stroke(t: np.ndarray | float, f: float, A: float, B: float,
                  t0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Table 1 single stroke of one arm: one period of the sinusoid starting at ``t0``.

    Returns ``(angle, angular_velocity)`` in rad and rad/s, arrays shaped like ``t``.
    The lowest point ``B - A`` is reached at ``t0 + 1 / (2 f)``.
    """
    f = check_param("f", f, SINGLE_STROKE_RANGES)
    A = check_param("A", A, SINGLE_STROKE_RANGES)
    B = check_param("B", B, SINGLE_STROKE_RANGES)
    angle, velocity, _ = _cosine(_as_time(t), f, A, B, float(t0), float(t0) + 1.0 / f)
    return angle, velocity


def roll(t: np.ndarray | float, f_r: float, f_l: float, A_r: float, A_l: float,
         B_r: float, B_l: float, phase: float, duration: float, t0: float = 0.0,
         ) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """Table 1 roll of both arms for ``duration`` seconds from ``t0``.

    Returns ``((angle_r, velocity_r), (angle_l, velocity_l))``; the left arm lags by
    ``phase`` radians.  Before ``t0`` and after ``t0 + duration`` each arm holds the
    angle it has at the start, ``B + A`` (right) and ``B_l + A_l cos(phase)`` (left).
    """
    p = {k: check_param(k, v, ROLL_RANGES) for k, v in dict(
        f_r=f_r, f_l=f_l, A_r=A_r, A_l=A_l, B_r=B_r, B_l=B_l, phase=phase,
        duration=duration).items()}
    t = _as_time(t)
    end = float(t0) + p["duration"]
    right = _cosine(t, p["f_r"], p["A_r"], p["B_r"], float(t0), end)
    left = _cosine(t, p["f_l"], p["A_l"], p["B_l"], float(t0), end, phase=p["phase"])
    return (right[0], right[1]), (left[0], left[1])


@dataclass(frozen=True)
class Stroke:
    """One single stroke of one arm whose lowest point falls at ``time`` (pattern time, s)."""

    arm: str
    time: float
    f: float
    A: float
    B: float
    velocity: int = 100  # the MIDI velocity it plays, kept for reports

    def __post_init__(self) -> None:
        for name in ("f", "A", "B"):
            object.__setattr__(self, name, check_param(name, getattr(self, name),
                                                       SINGLE_STROKE_RANGES))
        if not math.isfinite(self.time):
            raise TrajectoryError(f"stroke time must be finite, got {self.time!r}")

    @property
    def half_period(self) -> float:
        return 0.5 / self.f

    @property
    def start(self) -> float:
        """When the arm leaves the top (s)."""
        return self.time - self.half_period

    @property
    def end(self) -> float:
        """When the arm is back at the top (s)."""
        return self.time + self.half_period

    @property
    def top(self) -> float:
        return self.B + self.A


@dataclass(frozen=True)
class Plan:
    """What both arms execute for one pattern: single strokes, in time order.

    ``arms`` lists every arm, also an arm without strokes (it holds ``hold[arm]``).
    ``duration`` is the pattern's length; strokes may start before 0 (the down-swing
    of a note at t = 0) and end after ``duration``.
    """

    duration: float
    arms: tuple[str, ...]
    strokes: tuple[Stroke, ...]
    hold: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "strokes", tuple(sorted(self.strokes, key=lambda s: (s.time, s.arm))))
        unknown = sorted({s.arm for s in self.strokes} - set(self.arms))
        if unknown:
            raise TrajectoryError(f"plan has strokes for unknown arm(s) {unknown}; arms are {list(self.arms)}")
        for arm in self.arms:
            times = [s.time for s in self.strokes if s.arm == arm]
            for a, b in zip(times, times[1:]):
                if b - a < 1e-3:
                    raise TrajectoryError(
                        f"arm {arm!r} has two strokes {1e3 * (b - a):.2f} ms apart at t = {a:.4f} s; "
                        "one stick cannot hit twice at once")

    def arm_strokes(self, arm: str) -> tuple[Stroke, ...]:
        return tuple(s for s in self.strokes if s.arm == arm)

    @property
    def start(self) -> float:
        """Earliest moment any arm moves (s, may be negative)."""
        return min([0.0] + [s.start for s in self.strokes])

    @property
    def end(self) -> float:
        """Latest moment any arm moves (s), at least ``duration``."""
        return max([self.duration] + [s.end for s in self.strokes])

    def stroke_arrays(self, arm: str) -> tuple[np.ndarray, ...]:
        """``(times, half_periods, f, A, B, bounds)`` of ``arm``'s strokes as arrays.

        ``bounds[k]`` is where stroke k hands over to stroke k+1: the middle of the rest
        between them, or, where they overlap, the overlap split in proportion to their
        half periods (see :meth:`evaluate`).
        """
        strokes = self.arm_strokes(arm)
        times = np.array([s.time for s in strokes], dtype=float)
        half = np.array([s.half_period for s in strokes], dtype=float)
        f = np.array([s.f for s in strokes], dtype=float)
        A = np.array([s.A for s in strokes], dtype=float)
        B = np.array([s.B for s in strokes], dtype=float)
        gap_lo, gap_hi = times[:-1] + half[:-1], times[1:] - half[1:]
        split = times[:-1] + (times[1:] - times[:-1]) * half[:-1] / (half[:-1] + half[1:])
        bounds = np.where(gap_lo <= gap_hi, 0.5 * (gap_lo + gap_hi), split)
        return times, half, f, A, B, bounds

    def evaluate(self, arm: str, t: np.ndarray | float,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Commanded (angle, velocity, acceleration) of ``arm`` at times ``t``.

        Each stroke owns the interval around its lowest point; where two strokes of one
        arm are closer than their half periods allow, the overlap is split in
        proportion to their half periods, so that equal strokes meet at the midpoint
        with equal angles (the arm turns back early instead of reaching the top).
        """
        if arm not in self.arms:
            raise TrajectoryError(f"unknown arm {arm!r}; arms are {list(self.arms)}")
        t = _as_time(t)
        if not self.arm_strokes(arm):
            hold = float(self.hold.get(arm, 0.0))
            zero = np.zeros_like(t)
            return zero + hold, zero, zero.copy()
        times, half, f, A, B, bounds = self.stroke_arrays(arm)
        k = np.searchsorted(bounds, t, side="right")
        tau = t - times[k]
        w = TWO_PI * f[k]
        inside = np.abs(tau) <= half[k]
        c, s = np.cos(w * tau), np.sin(w * tau)
        angle = np.where(inside, B[k] - A[k] * c, B[k] + A[k])
        velocity = np.where(inside, A[k] * w * s, 0.0)
        acceleration = np.where(inside, A[k] * w * w * c, 0.0)
        return angle, velocity, acceleration

    def to_dict(self) -> dict:
        return {
            "duration": self.duration,
            "arms": list(self.arms),
            "strokes": [{"arm": s.arm, "time": s.time, "f": s.f, "A": s.A, "B": s.B,
                         "velocity": s.velocity} for s in self.strokes],
            "hold": dict(self.hold),
        }


@dataclass(frozen=True)
class RollPlan:
    """A Table 1 roll of both arms, played like a :class:`Plan` by the hardware drivers.

    The first of ``arms`` follows ``B_r + A_r cos(2 pi f_r (t - t0))``, the second
    ``B_l + A_l cos(2 pi f_l (t - t0) + phase)``, for ``t0 <= t <= t0 + length``; outside
    that interval each holds its start angle, exactly as :func:`roll`.  ``duration`` is
    the pattern's length.  It has no strokes (the serial board receives it as PLAN_ROLL).
    """

    duration: float
    arms: tuple[str, str]
    f_r: float
    f_l: float
    A_r: float
    A_l: float
    B_r: float
    B_l: float
    phase: float
    length: float
    t0: float = 0.0
    strokes: tuple = ()

    def __post_init__(self) -> None:
        if len(self.arms) != 2:
            raise TrajectoryError(f"a roll plays two arms, got {list(self.arms)}")
        object.__setattr__(self, "arms", tuple(self.arms))
        for name in ("f_r", "f_l", "A_r", "A_l", "B_r", "B_l", "phase"):
            object.__setattr__(self, name, check_param(name, getattr(self, name), ROLL_RANGES))
        object.__setattr__(self, "length", check_param("duration", self.length, ROLL_RANGES))
        if not math.isfinite(self.t0):
            raise TrajectoryError(f"roll start t0 must be finite, got {self.t0!r}")

    def _arm(self, arm: str) -> tuple[float, float, float, float]:
        if arm not in self.arms:
            raise TrajectoryError(f"unknown arm {arm!r}; arms are {list(self.arms)}")
        if arm == self.arms[0]:
            return self.f_r, self.A_r, self.B_r, 0.0
        return self.f_l, self.A_l, self.B_l, self.phase

    @property
    def hold(self) -> dict[str, float]:
        """Each arm's angle before and after the roll (its start angle)."""
        return {a: B + A * math.cos(ph) for a, (_, A, B, ph) in ((a, self._arm(a)) for a in self.arms)}

    @property
    def start(self) -> float:
        return min(0.0, self.t0)

    @property
    def end(self) -> float:
        return max(self.duration, self.t0 + self.length)

    def evaluate(self, arm: str, t: np.ndarray | float,
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Commanded (angle, velocity, acceleration) of ``arm`` at times ``t``."""
        f, A, B, ph = self._arm(arm)
        return _cosine(_as_time(t), f, A, B, self.t0, self.t0 + self.length, phase=ph)

    def wire(self) -> tuple[float, ...]:
        """(t0, length, f_r, f_l, A_r, A_l, B_r, B_l, phase): the PLAN_ROLL fields."""
        return (self.t0, self.length, self.f_r, self.f_l, self.A_r, self.A_l, self.B_r, self.B_l, self.phase)

    def to_dict(self) -> dict:
        return {"duration": self.duration, "arms": list(self.arms), "roll": dict(zip(
            ("t0", "duration", "f_r", "f_l", "A_r", "A_l", "B_r", "B_l", "phase"), self.wire()))}


def make_plan(duration: float, arms: Iterable[str], strokes: Iterable[Stroke],
              hold: Mapping[str, float] | None = None) -> Plan:
    """Build a :class:`Plan`; arms without strokes hold ``hold[arm]`` (default 0 rad)."""
    arms = tuple(arms)
    return Plan(float(duration), arms, tuple(strokes), dict(hold or {}))
