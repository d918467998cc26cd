"""CAN driver: the host streams MIT-mode setpoints to CubeMars AK motors with python-can.

One motor per arm (``robot.can.motors``).  ``perform`` checks every setpoint against
``robot.min_angle/max_angle/max_velocity`` before anything is sent, then a dedicated
thread sends one command per motor every ``1 / robot.can.rate`` seconds on absolute
``time.perf_counter`` deadlines (sleep until just before, then spin), and measures its
own period jitter and deadline misses.  Replies arrive on a python-can ``Notifier``
thread; every exception there is caught and handed to the streaming thread, which
stops.  A motor error code, a temperature above ``robot.max_temperature``, a motor
that leaves a command unanswered for longer than ``robot.can.reply_timeout`` (counted
from the first command sent after its last reply, so a host that was itself late to send
does not blame the motor), Ctrl-C or any other exception lead
to a safe stop -- a zero-torque command (kp = kd = torque = 0), then exit motor mode,
for every motor -- and a :class:`DriverError` that names the motor and the cause.

Between takes the motors hold the last setpoint (the plan ends at rest at the top);
``close()`` always stops them safely.  A real AK motor has no watchdog: if this
process dies hard, the last command stays active.
"""

from __future__ import annotations

import gc
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..errors import DriverError
from . import mit
from .driver import Driver, check_plan_limits, period_stats, sleep_until


@dataclass
class _Motor:
    arm: str
    motor_id: int
    limits: mit.MitLimits
    direction: int
    zero: float
    kp: float
    kd: float
    last: mit.Reply | None = None
    last_time: float = 0.0
    # perf_counter time of the first command sent since the last reply (None: all answered);
    # silence is measured from it, so a host that was late to send is not a silent motor
    unanswered_since: float | None = None
    replies: int = 0
    short_replies: int = 0
    got_reply: threading.Event = field(default_factory=threading.Event)

    @property
    def name(self) -> str:
        return f"motor {self.arm!r} (CAN id {self.motor_id})"

    def to_motor(self, angle):
        return self.zero + self.direction * angle

    def to_arm(self, position):
        return (position - self.zero) * self.direction


def _realtime_thread(priority: int = 20) -> bool:
    """Give the calling thread SCHED_FIFO priority when the OS allows it (Linux, root or
    CAP_SYS_NICE / rtprio limit); False otherwise."""
    import os

    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (AttributeError, OSError, PermissionError):
        return False


def _can():
    try:
        import can
    except ImportError as exc:  # pragma: no cover - python-can is a dependency
        raise DriverError(f"python-can is not installed ({exc})") from None
    return can


class CanDriver(Driver):
    """MIT-mode streaming to one AK motor per arm.  ``bus``: an open python-can bus to use
    instead of opening ``robot.can.interface`` / ``channel`` (tests, demos).  ``wait``:
    the function that waits for a tick's ``perf_counter`` deadline and returns the time
    it woke (default: sleep, then spin); a test can pass one that reports lateness to
    check the miss and skip rules deterministically."""

    def __init__(self, cfg, bus=None, wait: Callable[[float], float] | None = None) -> None:
        self.cfg = cfg
        rc = cfg.robot
        self.rc, self.cc = rc, rc.can
        self.motors: dict[str, _Motor] = {}
        for m in self.cc.motors:
            lim = mit.limits_for(m.model, p_max=m.p_max, v_max=m.v_max, t_max=m.t_max,
                                 kp_max=m.kp_max, kd_max=m.kd_max)
            self.motors[m.arm] = _Motor(m.arm, m.id, lim, m.direction, m.zero, m.kp, m.kd)
        self.by_id = {m.motor_id: m for m in self.motors.values()}
        self.arms = tuple(self.motors)
        self._bus = bus
        self._own_bus = bus is None
        self._notifier = None
        self._fault: BaseException | None = None
        self._fault_lock = threading.Lock()
        self._enabled = False
        self._send_lock = threading.Lock()
        self.unknown_frames = 0
        self.unknown_ids: set[int] = set()   # motor ids (reply byte 0) of replies no configured motor sent
        self._sim = None   # SimAkMotors started for robot.can.sim_motors
        self._wait = wait
        self._prepared: tuple | None = None   # (plan, t_begin, t_end, _build(...)) from prepare

    # ------------------------------------------------------------------ bus plumbing

    def open(self) -> "CanDriver":
        """Open the bus (:meth:`connect`) and enter motor mode on every motor."""
        try:
            self.connect()
            self.enter()
        except BaseException:
            self.close()
            raise
        return self

    def connect(self) -> "CanDriver":
        """Open the bus and start the reply listener; sends nothing.  Idempotent."""
        can = _can()
        if self._notifier is not None:
            return self
        if self.cc.sim_motors and self._sim is None:
            if self.cc.interface != "virtual":
                raise DriverError("robot.can.sim_motors needs robot.can.interface = virtual")
            from .sim import SimAkMotors

            self._sim = SimAkMotors(self.cc.channel, {m.id: m.model for m in self.cc.motors})
        if self._bus is None:
            if not self.cc.interface:
                raise DriverError("robot.can.interface is not set (socketcan, pcan, slcan, gs_usb, "
                                  "kvaser or virtual)")
            try:
                self._bus = can.Bus(interface=self.cc.interface, channel=self.cc.channel,
                                    bitrate=self.cc.bitrate)
            except (can.CanError, OSError, ValueError, ImportError, NotImplementedError) as exc:
                raise DriverError(f"cannot open CAN interface {self.cc.interface!r} channel "
                                  f"{self.cc.channel!r}: {exc}") from None
        driver = self

        class _Listener(can.Listener):
            boosted = False

            def on_message_received(self, msg) -> None:
                try:
                    if not self.boosted:   # runs in the Notifier's thread
                        self.boosted = True
                        if driver.cc.realtime:
                            # a receiver preempted while it holds the GIL would stall the streamer
                            _realtime_thread(priority=15)
                    driver._on_message(msg)
                except BaseException as exc:  # noqa: BLE001 - must reach the caller
                    driver._set_fault(exc)

            def on_error(self, exc: Exception) -> None:
                driver._set_fault(DriverError(f"CAN receive failed: {exc}"))

        self._notifier = can.Notifier(self._bus, [_Listener()], timeout=0.005)
        return self

    def _set_fault(self, exc: BaseException) -> None:
        with self._fault_lock:
            if self._fault is None:
                self._fault = exc

    def _on_message(self, msg) -> None:
        if msg.is_extended_id or msg.is_error_frame:
            return
        # AK replies carry the motor id in byte 0 (the arbitration id is the master id, 0 by default)
        data = bytes(msg.data)
        if len(data) not in (6, 8):
            self.unknown_frames += 1
            return
        m = self.by_id.get(data[0])
        if m is None:
            self.unknown_frames += 1
            self.unknown_ids.add(data[0])
            return
        r = mit.unpack_reply(data, m.limits)
        m.last, m.last_time = r, time.perf_counter()
        m.unanswered_since = None
        m.replies += 1
        if len(data) == 6:
            m.short_replies += 1
        m.got_reply.set()
        if r.error:
            raise DriverError(f"{m.name} reports error {r.error}: {r.error_text}")
        if r.temperature is not None and r.temperature > self.rc.max_temperature:
            raise DriverError(f"{m.name} is over temperature: {r.temperature:.0f} degC > "
                              f"robot.max_temperature = {self.rc.max_temperature:.0f} degC")

    def _send(self, m: _Motor, data: bytes) -> None:
        can = _can()
        msg = can.Message(arbitration_id=m.motor_id, is_extended_id=False, data=data)
        try:
            with self._send_lock:
                self._bus.send(msg, timeout=0.01)
        except (can.CanError, OSError, ValueError) as exc:
            raise DriverError(f"{m.name}: CAN send failed: {exc}") from None

    def _check_fault(self) -> None:
        if self._fault is not None:
            exc = self._fault
            if isinstance(exc, DriverError):
                raise exc
            raise DriverError(f"CAN receiver failed: {type(exc).__name__}: {exc}") from exc

    def enter(self) -> None:
        """Enter motor mode on every motor and wait for each one's reply; a motor that does
        not answer, reports an error code or is over temperature raises DriverError (its
        last reply, if any, stays in ``motors[arm].last``)."""
        self._enter_all()

    def probe(self, ids, wait: float | None = None) -> list[int]:
        """Send exit-motor-mode (motor limp: a command safe for any AK motor) to each CAN id
        in ``ids`` that no configured motor has, and return the ids that answered, sorted:
        finds a motor whose id is not the configured one."""
        ids = {int(i) for i in ids} - set(self.by_id)
        self.unknown_ids.clear()
        for i in sorted(ids):
            self._send(_Motor("probe", i, mit.MitLimits(), 1, 0.0, 0.0, 0.0), mit.EXIT)
        time.sleep(self.enter_timeout if wait is None else wait)
        return sorted(self.unknown_ids & ids)

    @property
    def enter_timeout(self) -> float:
        """How long :meth:`enter` waits for each motor's first reply (s)."""
        return max(0.2, 4 * self.cc.reply_timeout)

    def _enter_all(self) -> None:
        wait = self.enter_timeout
        for m in self.motors.values():
            m.got_reply.clear()
            self._send(m, mit.ENTER)
        self._enabled = True
        for m in self.motors.values():
            if not m.got_reply.wait(wait):
                self._check_fault()
                raise DriverError(f"{m.name} did not answer enter-motor-mode within {wait:.2f} s "
                                  "(powered? right id and bit rate? MIT mode selected?)")
        self._check_fault()

    def set_zero(self) -> None:
        """Make the motors' current positions their zero (the arms must rest at angle 0)."""
        for m in self.motors.values():
            self._send(m, mit.ZERO)

    # --------------------------------------------------------------------- safety

    def safe_stop(self) -> list[str]:
        """Zero torque, then exit motor mode, for every motor.  Never raises; returns the
        problems it met (also when the bus is gone)."""
        problems = []
        if self._bus is None:
            return problems
        for data_of in (lambda m: mit.pack_command(
                            mit.Command(m.last.position if m.last else 0.0), m.limits),
                        lambda m: mit.EXIT):
            for m in self.motors.values():
                try:
                    self._send(m, data_of(m))
                except Exception as exc:  # noqa: BLE001
                    problems.append(f"{m.name}: {exc}")
        self._enabled = False
        return problems

    def close(self) -> None:
        """Stop every motor safely and release the bus.  Idempotent."""
        try:
            if self._bus is not None:
                self.safe_stop()
        finally:
            if self._notifier is not None:
                self._notifier.stop(timeout=0.5)
                self._notifier = None
            if self._bus is not None and self._own_bus:
                self._bus.shutdown()
            self._bus = None
            if self._sim is not None:
                self._sim.close()
                self._sim = None

    # ----------------------------------------------------------------- streaming

    def lead_time(self, plan, t_begin: float) -> float:
        """Seconds from calling ``perform`` until pattern time ``t_begin`` is commanded."""
        prep = self._prepared
        if prep is not None and prep[0] is plan and prep[1] == t_begin:
            return 0.005 + prep[3][3] * prep[3][0]      # the prepared approach: n_lead periods
        arms = [a for a in self.motors if a in plan.arms]
        first = {a: float(plan.evaluate(a, t_begin)[0]) for a in arms}
        return 0.005 + self._lead(first, arms)

    def _lead(self, first: dict[str, float], arms: list[str]) -> float:
        """How long to approach the start angles: ``robot.lead``, longer when an arm is far
        from its start angle (peak approach speed at most half ``robot.max_velocity``)."""
        lead = self.rc.lead
        for a in arms:
            m = self.motors[a]
            if m.last is None:
                continue
            here = m.to_arm(m.last.position)
            if not self.rc.min_angle - 0.2 <= here <= self.rc.max_angle + 0.2:
                raise DriverError(f"{m.name} is at arm angle {here:.3f} rad, outside the limits "
                                  f"[{self.rc.min_angle:.3g}, {self.rc.max_angle:.3g}] rad; move it "
                                  "by hand or check robot.can.motors zero and direction")
            lead = max(lead, abs(first[a] - here) * np.pi / self.rc.max_velocity)
        return lead

    def _check(self, plan, t_begin: float, t_end: float) -> None:
        missing = [a for a in plan.arms if a not in self.motors]
        if missing:
            raise DriverError(f"the plan plays arm(s) {missing} that have no motor in robot.can.motors")
        check_plan_limits(plan, self.rc, t_begin, t_end)

    def _build(self, plan, t_begin: float, t_end: float) -> tuple:
        """Every setpoint of the take and its packed frame, approach included."""
        period = 1.0 / self.cc.rate
        arms = [a for a in self.motors if a in plan.arms]
        first = {a: float(plan.evaluate(a, t_begin)[0]) for a in arms}
        lead = self._lead(first, arms)
        n_lead = int(round(lead / period))
        n = int(np.floor((t_end - t_begin) / period + 1e-9)) + 1 + n_lead
        t = t_begin + period * (np.arange(n) - n_lead)
        frames, cmd_angle = {}, {}
        for a in arms:
            m = self.motors[a]
            angle, vel, _ = plan.evaluate(a, t)
            if n_lead:  # approach the start angle from where the arm is, cosine-blended
                here = m.to_arm(m.last.position) if m.last is not None else first[a]
                u = 0.5 - 0.5 * np.cos(np.pi * np.arange(n_lead) / n_lead)
                angle[:n_lead] = here + (first[a] - here) * u
                vel[:n_lead] = (first[a] - here) * 0.5 * np.pi / lead * np.sin(np.pi * np.arange(n_lead) / n_lead)
            cmd_angle[a] = angle
            pos, v = m.to_motor(angle), m.direction * vel
            if np.max(np.abs(pos)) > m.limits.p_max or np.max(np.abs(v)) > m.limits.v_max:
                raise DriverError(
                    f"{m.name}: setpoints reach {np.max(np.abs(pos)):.3f} rad and {np.max(np.abs(v)):.2f} rad/s, "
                    f"beyond its MIT ranges +-{m.limits.p_max:g} rad, +-{m.limits.v_max:g} rad/s "
                    "(check zero, model and the *_max overrides); nothing was sent")
            frames[a] = [mit.pack_command(mit.Command(float(p), float(w), m.kp, m.kd), m.limits)
                         for p, w in zip(pos, v)]
        return period, arms, lead, n_lead, n, t, frames, cmd_angle

    def prepare(self, plan, t_begin: float, t_end: float) -> None:
        """Check ``plan`` and pack its frames now, so that ``perform`` only has to stream
        them (the rig calls this before it starts recording: the take then needs no
        slack for the packing, however slow the machine)."""
        if self._bus is None:
            raise DriverError("the CAN driver is not open")
        self._prepared = None
        self._check(plan, t_begin, t_end)
        if self._enabled:
            self._prepared = (plan, t_begin, t_end, self._build(plan, t_begin, t_end))

    def perform(self, plan, t_begin: float, t_end: float,
                on_start: Callable[[float], None] | None = None) -> dict[str, Any]:
        """Stream ``plan`` over pattern time ``[t_begin, t_end]``; returns telemetry.

        ``telemetry["start"]`` is the perf_counter deadline of pattern time ``t_begin``;
        setpoint ``k`` (pattern time ``t[k]``) is due at ``start + t[k] - t_begin``.
        ``sent[k]`` tells whether it was sent, ``sent_at[k]`` when its tick woke (NaN
        when skipped).  A tick that wakes more than half a period late is a miss; more
        than a period late, the setpoints already overdue are skipped and the one due
        now is sent, so every sent setpoint leaves within one period of its deadline
        (the last one excepted) and ``sent.sum() + skipped == len(t)``.
        """
        if self._bus is None:
            raise DriverError("the CAN driver is not open")
        prep, self._prepared = self._prepared, None
        built = prep[3] if prep is not None and prep[0] is plan and prep[1:3] == (t_begin, t_end) else None
        if built is None:
            self._check(plan, t_begin, t_end)
        self._check_fault()
        if not self._enabled:
            self._enter_all()
            built = None     # the motors' positions are known again: approach from there
        if built is None:
            built = self._build(plan, t_begin, t_end)
        period, arms, lead, n_lead, n, t, frames, cmd_angle = built
        meas = {a: np.full((n, 4), np.nan) for a in arms}   # angle, velocity, current, temp
        ticks = np.zeros(n)
        state = {"k": 0, "misses": 0, "skipped": 0, "error": None, "realtime": False}
        stop = threading.Event()
        stream_start = time.perf_counter() + 0.005
        start = stream_start + n_lead * period   # perf_counter time of pattern time t_begin
        for a in arms:
            self.motors[a].unanswered_since = None

        def stream() -> None:
            k = 0
            state["realtime"] = self.cc.realtime and _realtime_thread()
            spin = 0.0005 if state["realtime"] else 0.0015
            wait = self._wait or (lambda deadline: sleep_until(deadline, spin))
            try:
                while k < n and not stop.is_set():
                    deadline = stream_start + k * period
                    now = wait(deadline)
                    late = now - deadline
                    if late > 0.5 * period:
                        state["misses"] += 1
                        if late > period:  # fell behind: jump to the setpoint that is due now
                            k2 = min(n - 1, int((now - stream_start) / period))
                            state["skipped"] += k2 - k
                            k = k2
                    ticks[k] = now
                    for a in arms:
                        m = self.motors[a]
                        if m.unanswered_since is None:
                            m.unanswered_since = now
                        self._send(m, frames[a][k])
                    self._check_fault()
                    for a in arms:
                        m = self.motors[a]
                        asked = m.unanswered_since
                        if asked is not None and now - asked > self.cc.reply_timeout:
                            raise DriverError(f"{m.name} did not reply for "
                                              f"{1e3 * (now - asked):.0f} ms (robot.can.reply_timeout "
                                              f"= {1e3 * self.cc.reply_timeout:.0f} ms)")
                        r = m.last
                        if r is not None:
                            meas[a][k] = (m.to_arm(r.position), m.direction * r.velocity, r.current,
                                          np.nan if r.temperature is None else r.temperature)
                    k += 1
                    state["k"] = k
            except BaseException as exc:  # noqa: BLE001 - handed to the caller
                state["error"] = exc

        if on_start is not None:
            on_start(start)
        th = threading.Thread(target=stream, name="zrob-can-stream", daemon=True)
        # The GIL hand-over interval bounds how late the woken streaming thread can run
        # while another Python thread is busy: 5 ms by default, far above the period.
        switch = sys.getswitchinterval()
        sys.setswitchinterval(min(switch, 1e-4))
        gc_was_on = gc.isenabled()
        gc.disable()  # a full collection holds the GIL for milliseconds
        th.start()
        try:
            while th.is_alive():
                th.join(0.2)
        except BaseException as exc:  # Ctrl-C in the caller: stop the motors first
            stop.set()
            th.join(1.0)
            problems = self.safe_stop()
            if isinstance(exc, KeyboardInterrupt):
                raise
            raise DriverError(f"performance aborted ({type(exc).__name__}: {exc}); motors stopped"
                              + (f"; {problems}" if problems else "")) from exc
        finally:
            sys.setswitchinterval(switch)
            if gc_was_on:
                gc.enable()
        if state["error"] is not None:
            exc = state["error"]
            problems = self.safe_stop()
            tail = f" (safe stop problems: {'; '.join(problems)})" if problems else "; motors commanded safe"
            if isinstance(exc, DriverError):
                raise DriverError(f"{exc}{tail}") from exc
            raise DriverError(f"CAN streaming failed: {type(exc).__name__}: {exc}{tail}") from exc
        done = ticks[: state["k"]]
        stats = period_stats(done[done > 0], period)
        tel = {"start": start, "t_begin": t_begin, "period": period, "misses": state["misses"],
               "skipped": state["skipped"], "realtime": state["realtime"], "lead": n_lead * period,
               **stats, "t": t, "sent": ticks > 0, "sent_at": np.where(ticks > 0, ticks, np.nan),
               "arms": {a: {"command": cmd_angle[a], "angle": meas[a][:, 0], "velocity": meas[a][:, 1],
                            "current": meas[a][:, 2], "temperature": meas[a][:, 3]} for a in arms},
               "replies": {a: self.motors[a].replies for a in arms}}
        return tel


__all__ = ["CanDriver"]
