"""Serial driver: an Arduino hosts the trajectory functions; the host uploads the plan.

Protocol: ``docs/protocol.md`` (framing and messages in :mod:`zrob_imrl.robot.protocol`).
The host opens the port (an Uno resets), waits for the READY banner, then keeps a
heartbeat (PING every ``robot.serial.heartbeat``; the board stops the motors when three
are missed) whose PONG replies also map the board's microsecond clock onto the host's
``time.perf_counter``.  ``perform`` checks the plan against the robot's limits, uploads
it (PLAN_BEGIN, PLAN_STROKES..., PLAN_END, each acknowledged, resent on timeout or NACK
up to ``robot.serial.retries`` times), sends START and waits for STARTED (the board's
start timestamp) and DONE.  An ERROR from the board, silence, the port vanishing, Ctrl-C
or any other exception sends STOP (when the port still works) and raises
:class:`DriverError`; the board's own heartbeat watchdog covers a dead link.
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Any, Callable

import numpy as np

from ..errors import DriverError
from ..trajectory import RollPlan
from . import protocol as P
from .driver import Driver, check_plan_limits


def _serial():
    try:
        import serial
    except ImportError as exc:  # pragma: no cover - pyserial is a dependency
        raise DriverError(f"pyserial is not installed ({exc})") from None
    return serial


class SerialDriver(Driver):
    """The Arduino link.  ``port``: an already open pyserial-like object (tests)."""

    def __init__(self, cfg, port=None) -> None:
        self.cfg, self.rc, self.sc = cfg, cfg.robot, cfg.robot.serial
        self.arms = tuple(cfg.arm_names)
        self.arm_index = {a: i for i, a in enumerate(self.arms)}
        self._port = port
        self._deframer = P.Deframer()
        self._seq = 0
        self._write_lock = threading.Lock()
        self._acks: dict[int, tuple[int, bytes]] = {}
        self._ack_cond = threading.Condition()
        self._events: queue.Queue = queue.Queue()
        self._fault: BaseException | None = None
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._pongs: list[tuple[float, float, int]] = []   # (host send, host recv, board us)
        self._ping_sent: dict[int, float] = {}
        self._last_rx = 0.0
        # perf_counter time of the first frame written since the board last sent anything
        # (None: it has answered): its silence counts from there, not from a heartbeat that
        # a busy host itself sent late
        self._unanswered_since: float | None = None
        self.ready_info: tuple | None = None
        self.unknown = 0
        self.board_errors: list[tuple[int, int, str]] = []
        self._telemetry: list = []
        self._prepared = None

    # ----------------------------------------------------------------- link

    @property
    def dropped(self) -> int:
        """Garbled, truncated or oversized frames dropped so far."""
        return self._deframer.dropped

    def open(self) -> "SerialDriver":
        """Open the port (:meth:`connect`), wait for READY, start the heartbeat."""
        self.connect()
        self._stop.clear()
        t = threading.Thread(target=self._reader, name="zrob-serial-rx", daemon=True)
        t.start()
        self._threads = [t]
        try:
            self._wait_ready()
        except BaseException:
            self.close()
            raise
        hb = threading.Thread(target=self._heartbeat, name="zrob-serial-heartbeat", daemon=True)
        hb.start()
        self._threads.append(hb)
        return self

    def connect(self) -> "SerialDriver":
        """Open the serial port (an Uno resets); sends nothing.  Idempotent."""
        if self._port is None:
            serial = _serial()
            if not self.sc.port:
                raise DriverError("robot.serial.port is not set (for example /dev/ttyACM0 or COM3)")
            try:
                self._port = serial.Serial(self.sc.port, self.sc.baudrate, timeout=0.02)
            except (serial.SerialException, OSError, ValueError) as exc:
                raise DriverError(f"cannot open serial port {self.sc.port!r}: {exc}") from None
        return self

    def _wait_ready(self) -> None:
        deadline = time.perf_counter() + self.sc.ready_timeout
        next_hello = time.perf_counter() + 0.5   # boards that do not reset on open get a HELLO
        while True:
            self._check_fault()
            now = time.perf_counter()
            if now >= deadline:
                raise DriverError(f"no READY banner from {self.sc.port or 'the board'} within "
                                  f"{self.sc.ready_timeout:.1f} s (firmware flashed? right port and baud rate?)")
            try:
                ev = self._events.get(timeout=min(0.05, deadline - now))
            except queue.Empty:
                if now >= next_hello:
                    self._write(P.HELLO)
                    next_hello = now + 0.5
                continue
            if ev[0] == P.READY:
                version, n_arms, max_strokes, name = ev[1]
                if version != P.VERSION:
                    raise DriverError(f"board speaks protocol version {version}, this host {P.VERSION}")
                if n_arms < len(self.arms):
                    raise DriverError(f"board {name!r} drives {n_arms} arm(s), the config has {len(self.arms)}")
                self.ready_info = ev[1]
                return

    def _write(self, type_: int, body: bytes = b"", seq: int | None = None) -> int:
        with self._write_lock:
            if seq is None:
                seq = self._seq = (self._seq + 1) & 0xFF
            data = P.encode_frame(type_, seq, body)
            if self._unanswered_since is None:
                self._unanswered_since = time.perf_counter()
            if type_ == P.PING:   # stamped before it leaves: the PONG's board time is later
                self._ping_sent[seq] = time.perf_counter()
                if len(self._ping_sent) > 64:
                    self._ping_sent.pop(next(iter(self._ping_sent)))
            try:
                self._port.write(data)
                flush = getattr(self._port, "flush", None)
                if flush is not None:
                    flush()
            except Exception as exc:  # noqa: BLE001 - SerialException, OSError, ...
                err = DriverError(f"serial port {self.sc.port or ''} write failed: {exc}".replace("  ", " "))
                self._set_fault(err)
                raise err from None
        return seq

    def _set_fault(self, exc: BaseException) -> None:
        if self._fault is None:
            self._fault = exc
        with self._ack_cond:
            self._ack_cond.notify_all()

    def _check_fault(self) -> None:
        if self._fault is not None:
            exc = self._fault
            if isinstance(exc, DriverError):
                raise exc
            raise DriverError(f"serial receiver failed: {type(exc).__name__}: {exc}") from exc

    def _reader(self) -> None:
        try:
            while not self._stop.is_set():
                data = self._port.read(256)
                if not data:
                    if getattr(self._port, "is_open", True) is False:
                        raise DriverError("serial port closed")
                    continue
                for fr in self._deframer.feed(data):
                    self._dispatch(fr)
        except BaseException as exc:  # noqa: BLE001 - handed to the caller
            if not self._stop.is_set():
                msg = str(exc) or type(exc).__name__
                self._set_fault(exc if isinstance(exc, DriverError) else
                                DriverError(f"the board vanished: serial read failed ({msg})"))

    def _dispatch(self, fr: P.Frame) -> None:
        now = time.perf_counter()
        self._last_rx = now
        self._unanswered_since = None
        try:
            if fr.type in (P.ACK, P.NACK):
                with self._ack_cond:
                    self._acks[fr.seq] = (fr.type, fr.body)
                    self._ack_cond.notify_all()
            elif fr.type == P.PONG:
                us = P.parse_u32(fr.body, "PONG")
                sent = self._ping_sent.pop(fr.seq, None)
                if sent is not None:
                    self._pongs.append((sent, now, us))
                    del self._pongs[:-32]
            elif fr.type == P.ERROR:
                code, arm, text = P.parse_error(fr.body)
                self.board_errors.append((code, arm, text))
                self._events.put((P.ERROR, (code, arm, text)))
            elif fr.type in P.PARSERS:
                self._events.put((fr.type, P.PARSERS[fr.type](fr.body), now))
            else:
                self.unknown += 1
        except P.FrameError:
            self._deframer.dropped += 1

    def _heartbeat(self) -> None:
        try:
            while not self._stop.wait(self.sc.heartbeat):
                if self._fault is not None:
                    return
                t = time.perf_counter()
                asked = self._unanswered_since   # before this PING: the board cannot have answered it yet
                self._write(P.PING)
                if asked is not None and t - asked > 3 * self.sc.heartbeat + self.sc.reply_timeout:
                    raise DriverError(f"the board stopped answering: nothing received for "
                                      f"{t - asked:.2f} s after a frame was sent")
        except BaseException as exc:  # noqa: BLE001
            self._set_fault(exc if isinstance(exc, DriverError) else DriverError(f"heartbeat failed: {exc}"))

    def request(self, type_: int, body: bytes = b"") -> bytes:
        """Send a frame and wait for its ACK (resending on timeout); NACK -> DriverError."""
        last = "no reply"
        seq = None
        for _ in range(self.sc.retries + 1):   # a resend keeps its sequence number
            self._check_fault()
            seq = self._write(type_, body, seq)
            deadline = time.perf_counter() + self.sc.reply_timeout
            with self._ack_cond:
                while seq not in self._acks and self._fault is None:
                    left = deadline - time.perf_counter()
                    if left <= 0:
                        break
                    self._ack_cond.wait(left)
                reply = self._acks.pop(seq, None)
            self._check_fault()
            if reply is None:
                continue
            kind, rbody = reply
            if kind == P.ACK:
                return rbody
            try:
                _, reason = P.parse_nack(rbody)
            except P.FrameError:
                reason = 0
            last = f"NACK: {P.NACK_REASONS.get(reason, f'reason {reason}')}"
            if reason in (1, 3, 4, 5, 6):  # the board will say the same again
                break
        raise DriverError(f"board did not accept {P.NAMES.get(type_, type_)}: {last}")

    # ------------------------------------------------------------ clock, safety

    def board_to_host(self, micros: int) -> float:
        """Host perf_counter time of a board ``micros()`` value (from the PONG exchanges)."""
        if not self._pongs:
            raise DriverError("no clock sync with the board yet (no PONG received)")
        best = min(self._pongs, key=lambda p: p[1] - p[0])
        mid = 0.5 * (best[0] + best[1])
        diff = ((micros - best[2] + 2**31) % 2**32) - 2**31   # wrap-safe board time difference
        return mid + diff * 1e-6

    def sync(self, n: int = 5, timeout: float = 1.0) -> None:
        """A few quick PINGs for the clock map."""
        have = len(self._pongs)
        for _ in range(n):
            self._write(P.PING)
            time.sleep(0.005)
        end = time.perf_counter() + timeout
        while len(self._pongs) < have + 1 and time.perf_counter() < end:
            self._check_fault()
            time.sleep(0.005)
        if not self._pongs:
            raise DriverError("the board answers no PING")

    def safe_stop(self) -> list[str]:
        """Tell the board to stop the motors (best effort, never raises)."""
        if self._port is None:
            return ["port closed"]
        try:
            self._write(P.STOP)
            return []
        except Exception as exc:  # noqa: BLE001
            return [str(exc)]

    def close(self) -> None:
        if self._port is None:
            return
        try:
            self._stop.set()    # no heartbeat after the STOP
            for t in self._threads:
                if t is not threading.current_thread():
                    t.join(1.0)
            if self._fault is None:
                self.safe_stop()
                time.sleep(0.01)
        finally:
            try:
                self._port.close()
            except Exception:  # noqa: BLE001
                pass
            self._port = None

    # ------------------------------------------------------------- performing

    def upload(self, plan) -> None:
        """PLAN_BEGIN, then PLAN_STROKES frames (a :class:`Plan`) or one PLAN_ROLL (a
        :class:`~zrob_imrl.trajectory.RollPlan`), then PLAN_END with the CRC."""
        missing = [a for a in plan.arms if a not in self.arm_index]
        if missing:
            raise DriverError(f"the plan plays arm(s) {missing} the board does not drive")
        if isinstance(plan, RollPlan):   # its arms are the board's first two, in order
            if [self.arm_index[a] for a in plan.arms] != [0, 1]:
                raise DriverError(f"a roll plays arms {list(self.arms[:2])} in this order, got {list(plan.arms)}")
            hold = [float(plan.hold.get(a, 0.0)) for a in self.arms]
            body = P.plan_roll(*plan.wire())
            self.request(P.PLAN_BEGIN, P.plan_begin(len(self.arms), 0, plan.duration, hold))
            self.request(P.PLAN_ROLL, body)
            self.request(P.PLAN_END, P.plan_end(0, P.crc16(body)))
            return
        max_strokes = self.ready_info[2] if self.ready_info else 65535
        if len(plan.strokes) > max_strokes:
            raise DriverError(f"plan has {len(plan.strokes)} strokes, the board holds {max_strokes}")
        hold = [float(plan.hold.get(a, 0.0)) for a in self.arms]
        self.request(P.PLAN_BEGIN, P.plan_begin(len(self.arms), len(plan.strokes), plan.duration, hold))
        recs = P.plan_records(plan, self.arm_index)
        for i in range(0, len(recs), P.STROKES_PER_FRAME):
            self.request(P.PLAN_STROKES, P.plan_strokes(i, recs[i:i + P.STROKES_PER_FRAME]))
        self.request(P.PLAN_END, P.plan_end(len(recs), P.crc16(b"".join(recs))))

    def _next_event(self, kinds: tuple[int, ...], deadline: float, what: str):
        while True:
            self._check_fault()
            left = deadline - time.perf_counter()
            try:   # past the deadline, what already arrived still counts (a late host is no late board)
                ev = self._events.get(timeout=min(left, 0.05)) if left > 0 else self._events.get_nowait()
            except queue.Empty:
                if left <= 0:
                    raise DriverError(f"the board sent no {what} in time") from None
                continue
            if ev[0] == P.ERROR:
                code, arm, text = ev[1]
                who = f"arm {self.arms[arm]!r}" if arm < len(self.arms) else "the board"
                raise DriverError(f"{who} reports {P.ERROR_CODES.get(code, f'error {code}')}"
                                  + (f": {text}" if text else ""))
            if ev[0] in kinds:
                return ev
            if ev[0] == P.TELEMETRY:
                self._telemetry.append((ev[2], ev[1]))

    def prepare(self, plan, t_begin: float, t_end: float) -> None:
        """Check and upload ``plan`` now, so that ``perform`` only has to start it."""
        if self._port is None:
            raise DriverError("the serial driver is not open")
        check_plan_limits(plan, self.rc, t_begin, t_end)
        self._prepared = None
        self._guarded(lambda: self.upload(plan))
        self._prepared = (plan, t_begin, t_end)

    def lead_time(self, plan, t_begin: float) -> float:
        """Seconds from calling ``perform`` (after ``prepare``) until pattern time ``t_begin``."""
        return 0.05 + self.sc.reply_timeout

    def _guarded(self, action):
        """Run ``action``; on any failure stop the board and raise DriverError."""
        try:
            return action()
        except BaseException as exc:
            problems = self.safe_stop() if self._fault is None else ["link lost"]
            if isinstance(exc, KeyboardInterrupt):
                raise
            note = ("; STOP sent" if not problems else
                    "; the board's heartbeat watchdog stops the motors within "
                    f"{3 * self.sc.heartbeat:.2f} s")
            if isinstance(exc, DriverError):
                raise DriverError(f"{exc}{note}") from exc
            raise DriverError(f"serial performance failed: {type(exc).__name__}: {exc}{note}") from exc

    def perform(self, plan, t_begin: float, t_end: float,
                on_start: Callable[[float], None] | None = None) -> dict[str, Any]:
        if self._port is None:
            raise DriverError("the serial driver is not open")
        prep = self._prepared
        prepared = prep is not None and prep[0] is plan and prep[1:] == (t_begin, t_end)
        self._prepared = None
        if not prepared:
            check_plan_limits(plan, self.rc, t_begin, t_end)
        self._telemetry = []
        try:
            while True:  # stale events of an earlier take
                self._events.get_nowait()
        except queue.Empty:
            pass

        def run():
            if not prepared:
                self.upload(plan)
            if len(self._pongs) < 3:
                self.sync()
            watchdog = int(round(1e3 * 3 * self.sc.heartbeat))
            self.request(P.START, P.start(t_begin, t_end, 50, min(watchdog, 65535)))
            ev = self._next_event((P.STARTED,), time.perf_counter() + 0.05 + self.sc.reply_timeout + 0.5,
                                  "STARTED")
            start = self.board_to_host(ev[1])
            if on_start is not None:
                on_start(start)
            started_us = ev[1]
            ev = self._next_event((P.DONE,), start + (t_end - t_begin) + self.sc.reply_timeout + 1.0, "DONE")
            return start, started_us, ev[1]

        start, started_us, (end_us, overruns, max_loop) = self._guarded(run)
        # pattern times by the board's own clock from its start: one clock, no map (the
        # map's best PONG may have changed since ``start`` was mapped)
        since = lambda us: (((us - started_us + 2**31) % 2**32) - 2**31) * 1e-6  # noqa: E731 - wrap-safe
        tel_t = np.array([t_begin + since(us) for _, (us, _) in self._telemetry])
        tel_a = (np.array([a for _, (_, a) in self._telemetry], dtype=float) if self._telemetry
                 else np.zeros((0, len(self.arms))))
        return {"start": start, "t_begin": t_begin, "end": start + since(end_us),
                "board_start_us": started_us, "board_end_us": end_us,
                "overruns": overruns, "max_loop_us": max_loop, "dropped_frames": self.dropped,
                "telemetry_t": tel_t,
                "arms": {a: {"angle": tel_a[:, i]} for a, i in self.arm_index.items()}}

    def status(self) -> dict[str, Any]:
        """The board's state, clock and measured angles."""
        self.request(P.STATUS_REQ)
        ev = self._next_event((P.STATUS,), time.perf_counter() + self.sc.reply_timeout, "STATUS")
        state, micros, errors, angles = ev[1]
        return {"state": P.STATES.get(state, str(state)), "micros": micros, "errors": errors,
                "angles": dict(zip(self.arms, angles))}


__all__ = ["SerialDriver"]
