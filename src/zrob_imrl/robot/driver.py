"""The one interface both hardware drivers offer, and the checks they share.

A driver is opened, performs plans and is closed::

    with CanDriver(cfg) as drv:               # or SerialDriver(cfg)
        tel = drv.perform(plan, t_begin, t_end, on_start=None)

``perform`` plays pattern time ``[t_begin, t_end]`` and returns telemetry: a dict
with at least ``"start"``, the host ``time.perf_counter()`` at which pattern time
``t_begin`` was (or, for the serial board, is estimated to have been) commanded.
Every fault raises :class:`~zrob_imrl.errors.DriverError` *after* the motors were
commanded safe; ``close()`` always leaves them safe.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import time
from typing import Any, Callable

import numpy as np

from ..errors import DriverError


def check_plan_limits(plan, robot_cfg, t_begin: float, t_end: float, rate: float = 1000.0) -> None:
    """Raise :class:`DriverError` when any setpoint of ``plan`` leaves the robot's angle or
    velocity limits on ``[t_begin, t_end]`` (sampled at ``rate``, plus every stroke's
    extremes).  Called before anything is sent."""
    n = max(2, int(np.ceil((t_end - t_begin) * rate)) + 1)
    t = np.linspace(t_begin, t_end, n)
    extra = [x for s in plan.strokes for x in (s.start, s.time, s.end,
                                                s.time - 0.5 * s.half_period, s.time + 0.5 * s.half_period)]
    t = np.concatenate([t, np.asarray(extra, dtype=float)])
    lo, hi, vmax = robot_cfg.min_angle, robot_cfg.max_angle, robot_cfg.max_velocity
    for arm in plan.arms:
        angle, vel, _ = plan.evaluate(arm, t)
        bad = np.flatnonzero((angle < lo - 1e-9) | (angle > hi + 1e-9))
        if bad.size:
            i = bad[0]
            raise DriverError(f"arm {arm!r}: setpoint {angle[i]:.4f} rad at t = {t[i]:.4f} s is outside "
                              f"robot.min_angle..max_angle [{lo:.4g}, {hi:.4g}] rad; nothing was sent")
        bad = np.flatnonzero(np.abs(vel) > vmax + 1e-9)
        if bad.size:
            i = bad[0]
            raise DriverError(f"arm {arm!r}: velocity {vel[i]:.3f} rad/s at t = {t[i]:.4f} s exceeds "
                              f"robot.max_velocity = {vmax:.4g} rad/s; nothing was sent")


def period_stats(ticks: np.ndarray, period: float) -> dict[str, Any]:
    """Rate and jitter of a streaming loop from the perf_counter time of each tick."""
    ticks = np.asarray(ticks, dtype=float)
    if len(ticks) < 2:
        return {"ticks": int(len(ticks)), "rate": 0.0, "jitter_median": 0.0, "jitter_p99": 0.0,
                "jitter_max": 0.0}
    dt = np.diff(ticks)
    jit = np.abs(dt - period)
    return {"ticks": int(len(ticks)), "rate": float((len(ticks) - 1) / (ticks[-1] - ticks[0])),
            "jitter_median": float(np.median(jit)), "jitter_p99": float(np.percentile(jit, 99)),
            "jitter_max": float(jit.max())}


def clock_offset(now: Callable[[], float], pairs: int = 7) -> float:
    """``now() - time.perf_counter()`` for another clock (a recorder's, the wall clock), from
    the tightest of a few readings between two perf_counter ones: a thread switch inside a
    pair would shift the offset by as long as the switch took."""
    best = None
    for _ in range(pairs):
        a = time.perf_counter()
        r = now()
        b = time.perf_counter()
        if best is None or b - a < best[0]:
            best = (b - a, r - 0.5 * (a + b))
    return best[1]


def sleep_until(deadline: float, spin: float = 0.0015) -> float:
    """Sleep until ``deadline`` (perf_counter s): ``time.sleep`` until ``spin`` before, then
    busy-wait.  Returns the time it woke."""
    while True:
        now = time.perf_counter()
        left = deadline - now
        if left <= 0:
            return now
        if left > spin:
            time.sleep(left - spin)


class Driver(ABC):
    """Base of the hardware drivers (one interface, two transports): open, perform, close.

    ``perform`` streams or uploads ``plan`` for pattern time ``[t_begin, t_end]``, calls
    ``on_start(perf_counter time of t_begin)`` once the plan starts, and returns the
    take's telemetry; every fault raises :class:`DriverError` with the motors safe.
    ``close`` always leaves the motors safe.  A driver is a context manager.
    """

    arms: tuple[str, ...] = ()

    @abstractmethod
    def open(self) -> "Driver":
        """Connect and put the motors in a known, safe state."""

    @abstractmethod
    def close(self) -> None:
        """Stop the motors (zero torque, motor mode off) and disconnect."""

    @abstractmethod
    def perform(self, plan, t_begin: float, t_end: float,
                on_start: Callable[[float], None] | None = None) -> dict[str, Any]:
        """Execute ``plan`` and return the take's telemetry."""

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["Driver", "check_plan_limits", "period_stats", "sleep_until"]
