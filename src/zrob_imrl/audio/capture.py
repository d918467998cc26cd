"""Microphone capture with sounddevice (PortAudio), located in time by ADC timestamps.

A :class:`Recorder` keeps one input stream open.  :meth:`Recorder.take` collects a
fixed number of samples into a preallocated buffer from the stream's callback and
returns a :class:`Recording` whose first sample carries the ADC time that PortAudio
reported for it (``inputBufferAdcTime``, on the stream's clock, the same clock as
:meth:`Recorder.now`).  A rig starts the take, waits the pre-roll, starts the plan,
notes the start on the same clock, and aligns the take to pattern time from the two.

An input overflow (samples lost because the host was late) marks the recording bad;
callers retake it instead of learning from it.
"""

from __future__ import annotations

import re
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import AudioError


def _sd():
    """sounddevice, imported on use so that ``import zrob_imrl`` needs no PortAudio."""
    try:
        import sounddevice as sd
    except OSError as exc:  # the PortAudio library itself is missing
        raise AudioError(f"PortAudio is not available ({exc}); install libportaudio2") from None
    return sd


def input_devices() -> list[dict[str, Any]]:
    """Audio input devices as ``{"index", "name", "channels", "default_samplerate", "hostapi"}``."""
    sd = _sd()
    apis = sd.query_hostapis()
    out = []
    for i, d in enumerate(sd.query_devices()):
        if d["max_input_channels"] > 0:
            out.append({"index": i, "name": d["name"], "channels": int(d["max_input_channels"]),
                        "default_samplerate": float(d["default_samplerate"]),
                        "hostapi": apis[d["hostapi"]]["name"]})
    return out


def find_input_device(device: str | int | None) -> int | None:
    """An input device index from an index, a name (case-insensitive substring) or None (default)."""
    if device is None or device == "":
        return None
    devices = input_devices()
    listing = "; ".join(f"{d['index']}: {d['name']}" for d in devices) or "none"
    if isinstance(device, int) or (isinstance(device, str) and device.strip().isdigit()):
        idx = int(device)
        if any(d["index"] == idx for d in devices):
            return idx
        raise AudioError(f"no audio input device with index {idx}; available inputs: {listing}")
    exact = [d for d in devices if d["name"].lower() == str(device).lower()]
    hits = exact or [d for d in devices if str(device).lower() in d["name"].lower()]
    if len(hits) == 1:
        return int(hits[0]["index"])
    if not hits:
        raise AudioError(f"no audio input device named {device!r}; available inputs: {listing}")
    raise AudioError(f"audio input name {device!r} is ambiguous: "
                     + "; ".join(f"{d['index']}: {d['name']}" for d in hits))


@dataclass
class Recording:
    """A take: ``audio`` (frames, channels) float32 at ``sr``; ``t0`` the ADC time of sample 0."""

    audio: np.ndarray
    sr: int
    t0: float
    overflows: int = 0

    @property
    def bad(self) -> bool:
        """True when samples were lost (input overflow): retake, never learn from it."""
        return self.overflows > 0

    @property
    def duration(self) -> float:
        return len(self.audio) / self.sr

    def time_of(self, index: int | np.ndarray) -> float | np.ndarray:
        """Stream time (s) of a sample index."""
        return self.t0 + np.asarray(index) / self.sr

    def index_at(self, t: float) -> int:
        """Sample index at stream time ``t`` (may lie outside the take)."""
        return int(round((t - self.t0) * self.sr))

    def save(self, path: str | Path) -> Path:
        """Write WAV or FLAC (by the file extension) with soundfile."""
        return save_audio(path, self.audio, self.sr)


#: how ``save_audio`` writes the pattern time of the first sample into the file's comment
#: (RIFF LIST/INFO ICMT in a WAV, a Vorbis comment in a FLAC; libsndfile reads both back)
T0_TAG = "zrob-imrl pattern time of the first sample"
_T0_RE = re.compile(re.escape(T0_TAG) + r": t0=([-+0-9.eE]+) s")


def save_audio(path: str | Path, audio: np.ndarray, sr: int, *, t0: float | None = None,
               durable: bool = True) -> Path:
    """Write ``audio`` to WAV or FLAC, chosen by the extension of ``path``.

    ``t0``: the pattern time (s) of the first sample (a take's ``Take.t0``).  It is
    stored in the file's comment so that ``zrob onsets FILE --midi M`` can place the
    onsets in pattern time without being told (:func:`audio_t0` reads it back).
    ``durable=False``: no fsync (see ``fsio.atomic_file``; the take recorder syncs once
    per episode).
    """
    import soundfile as sf

    path = Path(path)
    fmt = {".wav": "WAV", ".flac": "FLAC"}.get(path.suffix.lower())
    if fmt is None:
        raise AudioError(f"cannot save {str(path)!r}: use a .wav or .flac file name")
    from ..fsio import atomic_file

    data = np.clip(np.asarray(audio, dtype=np.float32), -1.0, 1.0)
    channels = 1 if data.ndim == 1 else data.shape[1]
    try:
        with atomic_file(path, durable) as out:  # whole or absent; FileError if it cannot be written
            with sf.SoundFile(out, "w", int(sr), channels, format=fmt,
                              subtype="PCM_24" if fmt == "FLAC" else "FLOAT") as f:
                if t0 is not None:
                    f.comment = f"{T0_TAG}: t0={float(t0):.6f} s"
                f.write(data)
    except RuntimeError as exc:  # LibsndfileError is a RuntimeError
        raise AudioError(f"cannot write {str(path)!r}: {exc}") from None
    return path


def audio_t0(path: str | Path) -> float | None:
    """The pattern time of the first sample that :func:`save_audio` stored in ``path``, or None."""
    import soundfile as sf

    try:
        with sf.SoundFile(str(path)) as f:
            comment = f.comment or ""
    except (OSError, RuntimeError):
        return None
    m = _T0_RE.search(comment)
    if m is None:
        return None
    try:
        t0 = float(m.group(1))
    except ValueError:
        return None
    return t0 if np.isfinite(t0) else None


class _Take:
    """One take being filled by the stream callback."""

    def __init__(self, frames: int, channels: int, open_end: bool = False) -> None:
        self.buf = np.zeros((frames, channels), dtype=np.float32)
        self.frames = frames      # the take ends here unless ``open_end`` (then: when told)
        self.open_end = open_end
        self.filled = 0
        self.t0: float | None = None
        self.overflows = 0
        self.done = threading.Event()

    def add(self, block: np.ndarray) -> None:
        """Append a block; an open-ended take grows its buffer instead of dropping the rest."""
        if self.open_end and self.filled + len(block) > len(self.buf):
            grown = np.zeros((max(2 * len(self.buf), self.filled + len(block)), self.buf.shape[1]), np.float32)
            grown[:self.filled] = self.buf[:self.filled]
            self.buf = grown
        n = min(len(block), len(self.buf) - self.filled)
        self.buf[self.filled:self.filled + n] = block[:n]
        self.filled += n
        if not self.open_end and self.filled >= self.frames:
            self.done.set()

    def end_at(self, frames: int) -> None:
        """Close an open-ended take at ``frames`` samples (at least its planned length)."""
        self.frames = max(self.frames, frames)
        self.open_end = False
        if self.filled >= self.frames:
            self.done.set()


class Recorder:
    """An open input stream that records takes of a fixed length.

    ``device``: index, name or None for the default input.  Use as a context manager,
    or call :meth:`open` and :meth:`close`.
    """

    def __init__(self, device: str | int | None = None, sr: int = 44100, channels: int = 1,
                 latency: str | float = "low", blocksize: int = 0) -> None:
        self.device, self.sr, self.channels = device, int(sr), int(channels)
        self.latency, self.blocksize = latency, blocksize
        self._stream = None
        self._take: _Take | None = None
        self._lock = threading.Lock()
        self.callback_error: BaseException | None = None

    def open(self) -> "Recorder":
        sd = _sd()
        index = find_input_device(self.device)
        try:
            self._stream = sd.InputStream(device=index, samplerate=self.sr, channels=self.channels,
                                          dtype="float32", latency=self.latency,
                                          blocksize=self.blocksize, callback=self._callback)
            self._stream.start()
        except sd.PortAudioError as exc:
            self._stream = None
            raise AudioError(f"cannot open audio input {self.device or 'default'!s} at "
                             f"{self.sr} Hz, {self.channels} channel(s): {exc}") from None
        return self

    def close(self) -> None:
        if self._stream is not None:
            try:
                self._stream.stop()
            finally:
                self._stream.close()
                self._stream = None

    def __enter__(self) -> "Recorder":
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def now(self) -> float:
        """The stream's clock (s), the clock of the ADC timestamps."""
        if self._stream is None:
            raise AudioError("the recorder is not open")
        return float(self._stream.time)

    def _callback(self, indata, frames, time_info, status) -> None:
        try:
            with self._lock:
                take = self._take
                if take is None or take.done.is_set():
                    return
                if status.input_overflow:
                    take.overflows += 1
                if take.t0 is None:
                    take.t0 = float(time_info.inputBufferAdcTime)
                take.add(indata[:frames])
        except BaseException as exc:  # an exception in a PortAudio callback would be lost
            self.callback_error = exc
            if self._take is not None:
                self._take.done.set()

    def start_take(self, duration: float, open_end: bool = False) -> None:
        """Begin collecting ``duration`` seconds from the next block on.

        ``open_end=True``: keep collecting past ``duration`` until :meth:`finish_take`
        says where the take ends (``until``), so that a take whose end is known only
        later (a driver that started late) loses no samples."""
        if self._stream is None:
            raise AudioError("the recorder is not open")
        with self._lock:
            self._take = _Take(max(1, int(round(duration * self.sr))), self.channels, open_end)

    def finish_take(self, timeout: float | None = None, until: float | None = None) -> Recording:
        """Wait until the take is full and return it (raises if the stream stalls).

        ``until``: a stream time (:meth:`now`'s clock) the take must reach; it ends
        there or at its planned length, whichever is later.  Without it an open-ended
        take ends at its planned length."""
        take = self._take
        if take is None:
            raise AudioError("no take was started")
        with self._lock:
            if take.open_end:
                frames = take.frames
                if until is not None:
                    t0 = take.t0 if take.t0 is not None else self.now()
                    frames = int(np.ceil((float(until) - t0) * self.sr))
                take.end_at(frames)
        wait = timeout if timeout is not None else max(take.frames - take.filled, 0) / self.sr + 2.0
        if not take.done.wait(wait):
            raise AudioError(f"audio input stalled: {take.filled} of {take.frames} samples "
                             f"after {wait:.1f} s")
        if self.callback_error is not None:
            err, self.callback_error = self.callback_error, None
            raise AudioError(f"audio callback failed: {err}") from err
        with self._lock:
            self._take = None
        return Recording(take.buf[:take.frames], self.sr, float(take.t0 or 0.0), take.overflows)

    def cancel_take(self) -> None:
        """Drop the take being collected (its caller failed and will not finish it)."""
        with self._lock:
            self._take = None

    def record(self, duration: float, timeout: float | None = None) -> Recording:
        """Record ``duration`` seconds now (blocking)."""
        self.start_take(duration)
        return self.finish_take(timeout)
