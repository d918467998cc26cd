"""A simulated CubeMars AK motor (or several) on a python-can bus.

It implements the manual's MIT-mode protocol with its own packing code (not
``robot.mit``), so that tests of the driver check the protocol, not the driver against
itself.  Each motor follows ``tau = kp (p_des - p) + kd (v_des - v) + tau_ff`` through a
rotor inertia with viscous friction, heats with the square of the current and cools to
ambient, and can be told to fail: an error code, a temperature, silence, 6-byte replies.

    bus = can.Bus(interface="virtual", channel="zrob-demo")
    with SimAkMotors("zrob-demo", {1: "AK80-6", 2: "AK80-6"}):
        ...   # a CanDriver with robot.can.interface=virtual, channel=zrob-demo talks to them

Usable as a demo: ``--set robot.can.interface=virtual --set robot.can.sim_motors=true``
makes :class:`~zrob_imrl.robot.can.CanDriver` start them in its own process (a virtual
bus exists only inside one process).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

from .driver import clock_offset
from .idle import IdlePolls

# The manual's ranges, written out again on purpose (independent of robot.mit.MODELS).
_RANGES = {  # model: (p_max, v_max, t_max, kp_max, kd_max)
    "AK80-6": (12.5, 76.0, 12.0, 500.0, 5.0),
    "AK60-6": (12.5, 45.0, 15.0, 500.0, 5.0),
    "AK80-9": (12.5, 50.0, 18.0, 500.0, 5.0),
    "AK70-10": (12.5, 50.0, 25.0, 500.0, 5.0),
}


def _to_float(u: int, lo: float, hi: float, nbits: int) -> float:
    return u / float(2 ** nbits - 1) * (hi - lo) + lo


def _to_uint(x: float, lo: float, hi: float, nbits: int) -> int:
    x = hi if x > hi else lo if x < lo else x
    return int((x - lo) / (hi - lo) * (2 ** nbits - 1) + 0.5)


@dataclass
class SimAkMotor:
    """State and fault switches of one simulated motor."""

    motor_id: int
    model: str = "AK80-6"
    inertia: float = 2e-3         # kg m^2 at the output (arm included)
    friction: float = 0.02        # N m s/rad
    ambient: float = 25.0         # degC
    heating: float = 0.01         # degC/s per A^2 (steady state: I^2 * heating / cooling above ambient)
    cooling: float = 0.01         # 1/s
    torque_constant: float = 0.5  # N m/A at the output
    position: float = 0.0
    velocity: float = 0.0
    torque: float = 0.0
    temperature: float = 25.0
    enabled: bool = False
    error: int = 0                # injected error code, reported in byte 7
    silent: bool = False          # stop replying
    short_replies: bool = False   # 6-byte replies (older firmware)
    # decoded (received, p, v, kp, kd, t, sent): perf_counter times at which the serving
    # thread got the frame and at which the driver put it on the bus (a real bus delivers in
    # well under a millisecond; a loaded machine may run this thread 100 ms behind)
    commands: list = field(default_factory=list)
    specials: list = field(default_factory=list)   # "enter" | "exit" | "zero"
    _last: float | None = None

    @property
    def ranges(self) -> tuple[float, float, float, float, float]:
        return _RANGES[self.model]

    def decode(self, d: bytes) -> tuple[float, float, float, float, float]:
        p_max, v_max, t_max, kp_max, kd_max = self.ranges
        word = int.from_bytes(bytes(d[:8]), "big")       # 64 bits: 16 | 12 | 12 | 12 | 12
        t = word & 0xFFF
        kd = (word >> 12) & 0xFFF
        kp = (word >> 24) & 0xFFF
        v = (word >> 36) & 0xFFF
        p = (word >> 48) & 0xFFFF
        return (_to_float(p, -p_max, p_max, 16), _to_float(v, -v_max, v_max, 12),
                _to_float(kp, 0.0, kp_max, 12), _to_float(kd, 0.0, kd_max, 12),
                _to_float(t, -t_max, t_max, 12))

    def encode_reply(self) -> bytes:
        p_max, v_max, t_max, _, _ = self.ranges
        p = _to_uint(self.position, -p_max, p_max, 16)
        v = _to_uint(self.velocity, -v_max, v_max, 12)
        i = _to_uint(self.torque, -t_max, t_max, 12)
        body = (self.motor_id & 0xFF).to_bytes(1, "big") + ((p << 24) | (v << 12) | i).to_bytes(5, "big")
        if self.short_replies:
            return body
        temp = max(-128, min(127, int(round(self.temperature)))) & 0xFF
        return body + bytes([temp, self.error & 0xFF])

    def advance(self, now: float, target: tuple[float, float, float, float, float] | None) -> None:
        """Integrate the motor from the last call to ``now`` under the last command."""
        if self._last is None:
            self._last = now
            return
        dt = min(max(now - self._last, 0.0), 0.05)
        self._last = now
        steps = max(1, int(dt / 2e-4))
        h = dt / steps
        t_max = self.ranges[2]
        for _ in range(steps):
            if self.enabled and target is not None and self.error == 0:
                p_des, v_des, kp, kd, t_ff = target
                tau = kp * (p_des - self.position) + kd * (v_des - self.velocity) + t_ff
                tau = max(-t_max, min(t_max, tau))
            else:
                tau = 0.0
            self.torque = tau
            acc = (tau - self.friction * self.velocity) / self.inertia
            self.velocity += acc * h
            self.position += self.velocity * h
        current = self.torque / self.torque_constant
        self.temperature += dt * (self.heating * current * current
                                  - self.cooling * (self.temperature - self.ambient))


class SimAkMotors:
    """Simulated motors answering on one python-can bus, served by one thread."""

    def __init__(self, channel: str, motors: dict[int, str] | None = None,
                 interface: str = "virtual", realtime: bool = False, **motor_kwargs) -> None:
        import can

        self.bus = can.Bus(interface=interface, channel=channel, receive_own_messages=False)
        self.motors = {mid: SimAkMotor(mid, model, **motor_kwargs)
                       for mid, model in (motors or {1: "AK80-6", 2: "AK80-6"}).items()}
        self._targets: dict[int, tuple | None] = {mid: None for mid in self.motors}
        self._stop = threading.Event()
        self._idle = IdlePolls()  # receive polls that found the bus empty
        self._thread = threading.Thread(target=self._serve, name="sim-ak-motors", daemon=True)
        self.error: BaseException | None = None
        self.realtime = realtime   # SCHED_FIFO for the serving thread, like hardware that is never late
        self._thread.start()

    def __getitem__(self, motor_id: int) -> SimAkMotor:
        return self.motors[motor_id]

    def wait_idle(self, timeout: float = 60.0) -> bool:
        """Wait until every frame sent before this call has been handled (the serving
        thread, however late a loaded machine runs it, then finds the bus empty); False
        on timeout.  Tests call it before reading ``commands`` of a finished take."""
        return self._idle.wait(self._thread, timeout)

    def _serve(self) -> None:
        import can

        if self.realtime:
            import os

            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
            except (AttributeError, OSError):
                pass
        wall_minus_perf = clock_offset(time.time, pairs=20)   # the virtual bus stamps frames with time.time()
        try:
            while not self._stop.is_set():
                msg = self.bus.recv(timeout=0.01)
                now = time.perf_counter()
                for mid, m in self.motors.items():
                    m.advance(now, self._targets[mid])
                if msg is None:   # a poll that began after a frame was sent would have got it
                    self._idle.empty_poll()
                    continue
                if msg.is_extended_id or msg.arbitration_id not in self.motors:
                    continue  # extended frames are not MIT frames: a real motor ignores them
                m = self.motors[msg.arbitration_id]
                d = bytes(msg.data)
                if len(d) != 8:
                    continue
                if d[:7] == b"\xff" * 7 and d[7] in (0xFC, 0xFD, 0xFE):
                    kind = {0xFC: "enter", 0xFD: "exit", 0xFE: "zero"}[d[7]]
                    m.specials.append(kind)
                    if kind == "enter":
                        m.enabled = True
                    elif kind == "exit":
                        m.enabled = False
                        self._targets[m.motor_id] = None
                    else:
                        m.position = 0.0
                else:
                    cmd = m.decode(d)
                    sent = min(now, msg.timestamp - wall_minus_perf)   # the bus stamps frames at send
                    m.commands.append((now, *cmd, sent))
                    if m.enabled:
                        self._targets[m.motor_id] = cmd
                if not m.silent:
                    self.bus.send(can.Message(arbitration_id=m.motor_id, is_extended_id=False,
                                              data=m.encode_reply()))
        except BaseException as exc:  # noqa: BLE001 - reported to whoever inspects the sim
            self.error = exc
        finally:
            self._idle.stopped()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        self.bus.shutdown()

    def __enter__(self) -> "SimAkMotors":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["SimAkMotor", "SimAkMotors"]
