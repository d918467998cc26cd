"""A fake Arduino on a pseudo-terminal: the board side of ``docs/protocol.md`` in Python.

Used by the tests and as a reference for the firmware.  ``FakeBoard()`` opens a pty
pair; the host opens ``board.port`` (a ``/dev/pts/N`` path) with pyserial like a real
board.  It boots (optionally after a delay and some bootloader noise), sends READY,
acknowledges frames, assembles uploaded plans (``board.plan`` is the rebuilt
:class:`~zrob_imrl.trajectory.Plan`), plays them in real time with TELEMETRY, watches
the host heartbeat and can be told to misbehave: corrupt replies, garbage between
frames, report an error, or vanish (close the pty) mid-performance.
"""

from __future__ import annotations

import os
import random
import select
import threading
import time
import tty

from . import protocol as P
from .idle import IdlePolls


class FakeBoard:
    def __init__(self, arms=("right", "left"), boot_delay: float = 0.05, boot_noise: bytes = b"\x13\xfe boot\r\n",
                 max_strokes: int = 64, seed: int = 0) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        self.port = os.ttyname(self.slave)
        self.arms = tuple(arms)
        self.boot_delay, self.boot_noise, self.max_strokes = boot_delay, boot_noise, max_strokes
        self.rng = random.Random(seed)
        self.t_boot = time.perf_counter()
        self.deframer = P.Deframer()
        self.seq = 0
        self.state = 0
        self.plan = None
        self._begin = None
        self._strokes: dict[int, tuple] = {}
        self._roll = None
        self._last_seq: tuple | None = None
        self._last_reply: bytes = b""
        self.received: list[P.Frame] = []
        self.motors_safe = True
        self.angles = [0.0] * len(self.arms)
        self.last_ping = time.perf_counter()
        self.watchdog_ms = 0
        # fault injection
        self.corrupt_every = 0        # corrupt the CRC of every n-th frame sent
        self.garbage_between = False  # random bytes (with zeros) between frames
        self.vanish_after: float | None = None   # close the pty this long after START
        self.error_after: tuple[float, int, int] | None = None  # (s after START, code, arm)
        self.ignore_first: set[int] = set()      # message types whose first frame goes unanswered
        self.sent_frames = 0
        self.vanished = False
        self._lock = threading.Lock()
        self._idle = IdlePolls()  # reads that found nothing from the host
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fake-board", daemon=True)
        self._thread.start()

    # ---------------------------------------------------------------- output

    def micros(self) -> int:
        return int((time.perf_counter() - self.t_boot) * 1e6) & 0xFFFFFFFF

    def send(self, type_: int, body: bytes = b"", seq: int | None = None) -> None:
        if self.vanished:
            return
        if seq is None:
            self.seq = (self.seq + 1) & 0xFF
            seq = self.seq
        data = bytearray(P.encode_frame(type_, seq, body))
        self.sent_frames += 1
        if self.corrupt_every and self.sent_frames % self.corrupt_every == 0:
            data[1] ^= 0x5A if data[1] ^ 0x5A else 0x33   # never creates a zero byte
        if self.garbage_between:
            data = bytearray(self.rng.randbytes(self.rng.randint(1, 20))) + b"\x00" + data
        try:
            os.write(self.master, bytes(data))
        except OSError:
            self.vanished = True

    def vanish(self) -> None:
        """Close the pty (a USB cable pulled).  The motors go safe by themselves."""
        self.vanished = True
        self.motors_safe = True
        self.state = 4
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass

    # ----------------------------------------------------------------- input

    def _run(self) -> None:
        time.sleep(self.boot_delay)
        if self.boot_noise:
            os.write(self.master, self.boot_noise)
        self.send(P.READY, P.ready(len(self.arms), self.max_strokes, "fakeboard"))
        while not self._stop.is_set() and not self.vanished:
            try:
                r, _, _ = select.select([self.master], [], [], 0.005)
                data = os.read(self.master, 512) if r else b""
            except OSError:
                break
            for fr in self.deframer.feed(data):
                self.received.append(fr)
                self._handle(fr)
            self._tick()
            if not data:   # a wait that began after the host wrote would have seen it
                self._idle.empty_poll()
        self._idle.stopped()

    def wait_idle(self, timeout: float = 60.0) -> bool:
        """Wait until the board has handled every byte the host wrote before this call
        (its thread, however late a loaded machine runs it, then finds nothing to read), or
        has stopped; False on timeout.  Tests call it before looking at the board's state."""
        return self._idle.wait(self._thread, timeout)

    def _reply(self, fr: P.Frame, type_: int, body: bytes) -> None:
        self._last_seq = (fr.seq, fr.type, fr.body)
        self._last_reply = bytes([type_]) + body
        self.send(type_, body, seq=fr.seq)

    def _handle(self, fr: P.Frame) -> None:
        if fr.type in self.ignore_first:
            self.ignore_first.discard(fr.type)
            return
        if fr.type == P.PING:
            self.last_ping = time.perf_counter()
            self.send(P.PONG, P.u32(self.micros()), seq=fr.seq)
            return
        if fr.type == P.HELLO:
            self.send(P.READY, P.ready(len(self.arms), self.max_strokes, "fakeboard"))
            return
        if self._last_seq == (fr.seq, fr.type, fr.body) and self._last_reply:  # a resend: answer again, do not redo
            self.send(self._last_reply[0], self._last_reply[1:], seq=fr.seq)
            return
        try:
            reply = self._execute(fr)
        except P.FrameError:
            reply = (P.NACK, P.nack(fr.type, 2))
        self._reply(fr, *reply)
        if fr.type == P.STATUS_REQ and reply[0] == P.ACK:
            self.send(P.STATUS, P.status(self.state, self.micros(), self.deframer.dropped, self.angles))

    def _execute(self, fr: P.Frame) -> tuple[int, bytes]:
        t = fr.type
        ok = (P.ACK, P.ack(t))
        if t == P.PLAN_BEGIN:
            if self.state == 2:
                return P.NACK, P.nack(t, 3)
            n_arms, n, duration, hold = P.parse_plan_begin(fr.body)
            if n > self.max_strokes:
                return P.NACK, P.nack(t, 6)
            self._begin, self._strokes, self.plan, self.state = (n_arms, n, duration, hold), {}, None, 0
            self._roll = None
            return ok
        if t == P.PLAN_ROLL:
            if self._begin is None:
                return P.NACK, P.nack(t, 3)
            if self._begin[1] != 0 or self._begin[0] != 2:
                return P.NACK, P.nack(t, 4)
            self._roll = (P.parse_plan_roll(fr.body), fr.body)
            return ok
        if t == P.PLAN_STROKES:
            if self._begin is None:
                return P.NACK, P.nack(t, 3)
            first, strokes = P.parse_plan_strokes(fr.body)
            for i, s in enumerate(strokes):
                self._strokes[first + i] = s
            return ok
        if t == P.PLAN_END:
            n, crc = P.parse_plan_end(fr.body)
            if self._roll is not None and self._begin is not None:
                return self._load_roll(n, crc)
            if self._begin is None or n != self._begin[1] or sorted(self._strokes) != list(range(n)):
                return P.NACK, P.nack(t, 4)
            recs = [P.pack_stroke(*self._strokes[i]) for i in range(n)]
            if P.crc16(b"".join(recs)) != crc:
                return P.NACK, P.nack(t, 4)
            from ..trajectory import Stroke, make_plan

            n_arms, _, duration, hold = self._begin
            try:
                strokes = [Stroke(self.arms[a], tm, f, A, B) for a, tm, f, A, B in
                           (self._strokes[i] for i in range(n))]
                self.plan = make_plan(duration, self.arms[:n_arms], strokes,
                                      dict(zip(self.arms, hold)))
            except Exception:  # noqa: BLE001 - out of Table 1: the board refuses it
                return P.NACK, P.nack(t, 5)
            self.state = 1
            return ok
        if t == P.START:
            if self.state not in (1, 3) or self.plan is None:
                return P.NACK, P.nack(t, 3)
            t_begin, t_end, delay_ms, watchdog_ms = P.parse_start(fr.body)
            self.watchdog_ms = watchdog_ms
            self._run_at = time.perf_counter() + delay_ms / 1e3
            self._window = (t_begin, t_end)
            self._started = False
            self._next_tel = 0.0
            self.state = 2
            self.motors_safe = False
            self.last_ping = time.perf_counter()
            return ok
        if t == P.STOP:
            self.state = 0 if self.state != 4 else 4
            self.motors_safe = True
            return ok
        if t == P.STATUS_REQ:
            return ok
        return P.NACK, P.nack(t, 1)

    def _load_roll(self, n: int, crc: int) -> tuple[int, bytes]:
        from ..trajectory import RollPlan, TrajectoryError

        (t0, length, f_r, f_l, A_r, A_l, B_r, B_l, phase), body = self._roll
        if n != 0 or P.crc16(body) != crc:
            return P.NACK, P.nack(P.PLAN_END, 4)
        try:
            self.plan = RollPlan(self._begin[2], self.arms[:2], f_r, f_l, A_r, A_l, B_r, B_l, phase, length, t0)
        except TrajectoryError:  # out of Table 1: the board refuses it
            return P.NACK, P.nack(P.PLAN_END, 5)
        self.state = 1
        return P.ACK, P.ack(P.PLAN_END)

    # ---------------------------------------------------------------- playing

    def _tick(self) -> None:
        if self.state != 2:
            return
        now = time.perf_counter()
        if self.watchdog_ms and now - self.last_ping > self.watchdog_ms / 1e3:
            self.state, self.motors_safe = 4, True
            self.send(P.ERROR, P.error(2, 0xFF, "heartbeat lost"))
            return
        if now < self._run_at:
            return
        t_begin, t_end = self._window
        if not self._started:
            self._started = True
            self._t_start = self._run_at
            self.send(P.STARTED, P.u32(int((self._run_at - self.t_boot) * 1e6)))
        elapsed = now - self._t_start
        if self.vanish_after is not None and elapsed >= self.vanish_after:
            self.vanish()
            return
        if self.error_after is not None and elapsed >= self.error_after[0]:
            _, code, arm = self.error_after
            self.state, self.motors_safe = 4, True
            self.send(P.ERROR, P.error(code, arm, "injected"))
            return
        t = t_begin + elapsed
        self.angles = [float(self.plan.evaluate(a, min(t, t_end))[0]) for a in self.arms]
        if elapsed >= self._next_tel:
            self._next_tel += 0.05
            self.send(P.TELEMETRY, P.telemetry(self.micros(), self.angles))
        if t >= t_end:
            self.state = 3
            self.send(P.DONE, P.done(self.micros(), 0, 120))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
        if not self.vanished:
            self.vanished = True
            for fd in (self.master, self.slave):
                try:
                    os.close(fd)
                except OSError:
                    pass

    def __enter__(self) -> "FakeBoard":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["FakeBoard"]
