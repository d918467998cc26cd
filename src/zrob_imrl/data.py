"""Every take of a run, recorded as a dataset: Parquet tables and FLAC audio.

A run on the real arms is the most expensive data the project sees; what was
commanded, heard, detected and rewarded is needed later to re-score takes with a better
onset detector, to fit the simulator to the rig and to show what happened.  Under a run
directory (``docs/data.md`` has the schema)::

    takes/e0001.parquet          one row per take of episode 1 (written when the episode ends)
    takes/.pending/e0002_s003.arrow     takes of the episode in progress, one file each (Arrow IPC)
    telemetry/e0001.parquet      hardware takes: one row per tick and arm
    audio/e0001_s001.flac        what the microphone heard, pattern time of sample 0 inside

``pandas.read_parquet(RUN / "takes")`` (or DuckDB, polars) reads the finished episodes:
readers skip names that start with ``.`` or ``_``.  :func:`read_takes` adds the
episode in progress.  Every file is written to a temporary name and renamed, so a
SIGKILL at any point leaves every earlier take readable (a take's own files are fsynced
once per episode, when the episode is merged, before the checkpoint); takes recorded after the
run's last checkpoint are moved to ``takes/_interrupted/`` when the run resumes (they
are redone), never deleted.

:class:`TakeRecorder` writes in a process of its own (FLAC encoding and Parquet tables
would hold the loop's GIL for milliseconds if they ran on a thread of the loop's
process): the training loop hands a take over (references appended to a queue) and goes on;
:meth:`TakeRecorder.flush` waits for the disk (the trainer calls it before each
checkpoint, so a checkpoint never covers a take that is not on disk).
"""

from __future__ import annotations

import collections
import os
import pickle
import struct
import subprocess
import threading
import time
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from .errors import ZRobError

TAKES, TELEMETRY, AUDIO = "takes", "telemetry", "audio"
PENDING, INTERRUPTED = ".pending", "_interrupted"
PART = ".arrow"   # a pending take's file


class DataError(ZRobError):
    """A recorded dataset is missing, unreadable or does not fit."""


def _pa():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:  # pragma: no cover - a declared dependency
        raise DataError("recording takes needs pyarrow (pip install pyarrow)") from None
    return pa, pq


def take_name(episode: int, step: int) -> str:
    """``e0001_s001``: episode and step counted from 1, as everywhere a person reads them."""
    return f"e{episode:04d}_s{step:03d}"


def takes_schema(arms: Iterable[str]):
    """The table of takes for a rig with these arms (``docs/data.md``)."""
    pa, _ = _pa()
    fields = [
        ("episode", pa.int32()), ("step", pa.int32()), ("take", pa.int64()), ("rig", pa.string()),
        ("action", pa.list_(pa.float32())),
    ]
    for arm in arms:
        fields += [(f"f_{arm}", pa.float64()), (f"A_{arm}", pa.float64()), (f"B_{arm}", pa.float64())]
    stroke = pa.struct([("arm", pa.string()), ("time", pa.float64()), ("f", pa.float64()),
                        ("A", pa.float64()), ("B", pa.float64()), ("velocity", pa.int32())])
    fields += [
        ("strokes", pa.list_(stroke)),
        ("onset_times", pa.list_(pa.float64())), ("onset_strengths", pa.list_(pa.float32())),
        ("r_ext", pa.float64()), ("r_int", pa.float64()), ("r", pa.float64()),
        ("extra", pa.int32()), ("missed", pa.int32()), ("timing_error_ms", pa.float64()),
        ("latency", pa.float64()), ("t0", pa.float64()), ("sr", pa.int32()),
        ("retakes", pa.int32()), ("audio", pa.string()),
        ("hit_times", pa.list_(pa.float64())), ("hit_arms", pa.list_(pa.string())),
    ]
    return pa.schema(fields)


def take_row(episode: int, step: int, take: Any, plan: Any, onsets: Any, cfg: Any,
             params: dict[str, tuple[float, float]], retakes: int = 0, take_no: int | None = None,
             **rewards: Any) -> dict[str, Any]:
    """A take's row of the schema (:func:`takes_schema`) from what the rig returned
    (``take``), what was commanded (``plan``, ``params``: each arm's (f, A)) and what was
    detected (``onsets``, in pattern time); ``rewards``: the training columns (``action``,
    ``r_ext``, ...), which a take played outside training leaves out."""
    row: dict[str, Any] = {
        "episode": episode, "step": step,
        "take": int(getattr(take, "telemetry", {}).get("take", step if take_no is None else take_no)),
        "rig": cfg.rig, "action": [], "onset_times": [float(t) for t in onsets.times],
        "onset_strengths": [float(x) for x in onsets.strengths],
        "latency": cfg.audio.latency, "t0": float(take.t0), "sr": int(take.sr), "retakes": int(retakes),
        "hit_times": [float(h.time) for h in take.hits], "hit_arms": [h.arm for h in take.hits]}
    row.update(rewards)
    for arm, (f, A) in params.items():
        row.update({f"f_{arm}": f, f"A_{arm}": A, f"B_{arm}": cfg.arm(arm).B})
    if plan is not None:
        row["strokes"] = [{"arm": st.arm, "time": st.time, "f": st.f, "A": st.A, "B": st.B,
                           "velocity": int(st.velocity)} for st in plan.strokes]
    return row


TELEMETRY_COLUMNS = ("episode", "step", "arm", "t", "command", "angle", "velocity", "current", "temperature")


def telemetry_table(episode: int, step: int, tel: dict[str, Any]):
    """Per-tick telemetry of a hardware take as a table (None for a take without any).

    Accepts the CAN driver's form (``t`` and ``arms[arm]`` arrays of ``command``,
    ``angle``, ``velocity``, ``current``, ``temperature``); a missing quantity is NaN.
    """
    pa, _ = _pa()
    arms = tel.get("arms") if isinstance(tel, dict) else None
    t = tel.get("t") if isinstance(tel, dict) else None
    if not arms or t is None:
        return None
    t = np.asarray(t, np.float64)
    cols: dict[str, list] = {c: [] for c in TELEMETRY_COLUMNS}
    for arm, d in arms.items():
        n = len(t)
        cols["episode"].append(np.full(n, episode, np.int32))
        cols["step"].append(np.full(n, step, np.int32))
        cols["arm"].append(np.full(n, arm, object))
        cols["t"].append(t)
        for key in ("command", "angle", "velocity", "current", "temperature"):
            v = d.get(key)
            cols[key].append(np.full(n, np.nan) if v is None else np.asarray(v, np.float64)[:n])
    return pa.table({c: np.concatenate(v) for c, v in cols.items()})


def _write_part(table, path: Path) -> None:
    """A pending take's table as an Arrow IPC file, atomically and without fsync: read
    back once, when its episode is merged, it needs none of Parquet's encoding (a tenth of
    the CPU of a one-row Parquet file; ``benchmarks/bench_record.py``)."""
    import pyarrow as pa

    from .fsio import atomic_file

    with atomic_file(path, durable=False) as f:   # creates the directory
        with pa.ipc.new_file(f, table.schema) as out:
            out.write_table(table)


def _pending_parts(root: Path, pattern: str = "e*_s*") -> list[Path]:
    """``root/.pending``'s take files matching ``pattern``, in name order: Arrow IPC, and
    the Parquet of runs recorded before (a run cut short then and resumed now)."""
    return sorted(p for suffix in (PART, ".parquet") for p in (root / PENDING).glob(pattern + suffix))


def _read_part(path: Path):
    """One table file of a run (Parquet, or a pending take's Arrow IPC); DataError naming
    the file if it cannot be read."""
    pa, pq = _pa()
    try:
        if path.suffix == ".parquet":
            return pq.read_table(path)
        return pa.ipc.open_file(pa.py_buffer(path.read_bytes())).read_all()
    except (OSError, pa.ArrowException) as exc:
        raise DataError(f"cannot read {str(path)!r}: {exc}") from None


def _write_table(table, path: Path, durable: bool = True) -> None:
    """Atomically (``fsio.atomic_file``): whole or absent, an OSError as FileError."""
    from .fsio import atomic_file

    _, pq = _pa()
    with atomic_file(path, durable) as f:   # creates the directory
        pq.write_table(table, f)


class TakeRecorder:
    """Writes each take of a run (row, FLAC audio, telemetry) in a writer process of its own.

    :meth:`add` runs on the training loop's thread and only appends references to a
    deque: no copy, no lock, no wait, and no thread woken (a woken thread can preempt
    the loop on a busy machine and then wait for its GIL, for milliseconds).  A feeder
    thread looks at the deque every ``POLL`` seconds or so (at once for a flush), pickles the
    take (its arrays out of band, as their own bytes) and writes it to the writer's pipe
    with the GIL released; the writer process encodes the FLAC and builds the Parquet
    tables with a GIL and a CPU share of its own, at a lower priority than the loop and
    the CAN streaming thread.  (On a thread of the loop's process that work held the loop's GIL
    for milliseconds.)  The arrays handed over are read until they are in the pipe, so
    they must not be changed after :meth:`add` (every rig returns a fresh take).

    The writer dies with the process that started it (SIGKILL included) and ignores
    Ctrl-C (the trainer closes it after its last checkpoint); every file it writes is
    whole or absent.
    """

    POLL = 0.05   # s: how often the feeder looks for takes, up to 8x as long when idle (a take on the arms lasts ~1.3 s)

    def __init__(self, run_path: str | Path, arms: Iterable[str], audio: bool = True) -> None:
        self.path = Path(run_path)
        self.arms = list(arms)
        self.schema = takes_schema(self.arms)
        self.audio = audio
        self._pending: collections.deque = collections.deque()   # appends and pops are atomic
        self._wake = threading.Event()
        self._error: BaseException | None = None
        self._stats = {"takes": 0, "writer_cpu": 0.0, "startup_cpu": 0.0, "feeder_cpu": 0.0}
        self._closed = False
        self._pending.append(("open", (str(self.path), self.arms, audio)))
        started = threading.Event()
        self._thread = threading.Thread(target=self._feed, args=(started,), name="zrob-recorder", daemon=True)
        self._thread.start()
        started.wait()
        if self._proc is None:
            self._closed = True
            self._raise()

    # ------------------------------------------------------------ the loop side

    def add(self, row: dict[str, Any], audio: np.ndarray | None = None, sr: int = 0, t0: float = 0.0,
            telemetry: Any = None) -> None:
        """Hand one take over (returns at once); ``row`` holds the schema's columns."""
        if self._error is not None or self._closed:
            self._raise()
            raise DataError("the take recorder is closed")
        self._pending.append(("take", (row, audio, sr, t0, telemetry)))

    def flush(self) -> None:
        """Wait until every take handed over is on disk; raise what the writer hit."""
        self._request("flush")

    def end_episode(self, episode: int) -> None:
        """Make the episode durable: fsync its FLAC files, merge its pending rows into
        ``takes/eNNNN.parquet`` (and telemetry), fsynced.  A take's own files are written
        without fsync (whole or absent after a kill; one sync per episode for a power cut).

        The FLAC files are synced here, on the caller's side, once the writer has caught up
        (at the checkpoint, between takes: a full disk is met by the process that then keeps
        its checkpoint); the merge, which costs CPU, is the writer's."""
        from .fsio import fsync_path

        self.flush()
        audio = sorted((self.path / AUDIO).glob(f"e{episode:04d}_s*.flac")) if self.audio else []
        for p in audio:
            fsync_path(p)
        if audio:
            fsync_path(self.path / AUDIO)
        self._request("end", int(episode))

    def close(self) -> None:
        """Write what was handed over, stop the writer process and the feeder thread."""
        try:
            if not self._closed:
                self._request("close")
        finally:
            self._closed = True
            if self._proc is not None and not self._proc.stdin.closed:
                self._thread.join(timeout=60)
                if self._proc.poll() is None:  # pragma: no cover - a writer stuck in the kernel
                    self._proc.kill()
                    self._proc.wait()
                for f in (self._proc.stdin, self._proc.stdout, self._proc.errors):
                    f.close()
        self._raise()

    def stats(self) -> dict[str, float]:
        """``takes`` written, CPU seconds of the writer process (``writer_cpu``, after its
        start-up, ``startup_cpu``) and of the feeder thread (``feeder_cpu``), as of the
        last flush, episode end or close."""
        return dict(self._stats)

    def _request(self, kind: str, arg: Any = None) -> None:
        if self._closed:
            self._raise()
            raise DataError("the take recorder is closed")
        done = threading.Event()
        self._pending.append((kind, (arg, done)))
        self._wake.set()
        while not done.wait(1.0):
            if not self._thread.is_alive():  # the writer went away meanwhile
                self._raise()
                raise DataError("the take recorder is closed")
        self._raise()

    def _raise(self) -> None:
        if self._error is not None:
            exc, self._error = self._error, None
            raise exc

    # --------------------------------------------------- the feeder thread side

    def _feed(self, started: threading.Event) -> None:
        """Start the writer process, send it what the loop hands over, read its replies.

        The process is started here because Linux ties its death signal to the thread
        that started it: this thread lives as long as the recorder."""
        try:
            self._proc = _start_writer()
        except OSError as exc:
            self._proc, self._error = None, DataError(f"cannot start the take recorder's writer process: {exc}")
            return
        finally:
            started.set()
        _grow_pipe(self._proc.stdin.fileno())
        out, inp = self._proc.stdin.fileno(), self._proc.stdout
        poll = self.POLL
        while True:
            if not self._pending:
                self._wake.wait(poll)
                self._wake.clear()
                poll = min(2 * poll, 8 * self.POLL)   # idle between takes: look less often
                continue
            poll = self.POLL
            kind, payload = self._pending.popleft()
            done = payload[1] if kind in ("flush", "end", "close") else None
            try:
                if self._proc.returncode is None:  # else the writer is gone and said so
                    if kind == "take" and isinstance(payload[4], dict):   # what telemetry_table reads
                        tel = payload[4]
                        payload = payload[:4] + ({"t": tel.get("t"), "arms": tel.get("arms")},)
                    _send(out, (kind, payload[0] if done else payload))
                    if done:
                        self._replies(inp, until=kind)
                    elif _readable(inp.fileno()):
                        self._replies(inp, until=None)
            except (OSError, EOFError):  # a broken pipe: the writer process is gone
                self._gone()
                kind = "close"
            except Exception as exc:  # noqa: BLE001 - a take that does not pickle
                self._error = self._error or DataError(f"recording a take failed: {type(exc).__name__}: {exc}")
            finally:
                if done:
                    self._stats["feeder_cpu"] = time.thread_time()
                    done.set()
            if kind == "close":   # wait for it here: its death signal goes with this thread
                try:
                    self._proc.wait(timeout=60)
                except subprocess.TimeoutExpired:  # pragma: no cover - a writer stuck in the kernel
                    pass
                return

    def _replies(self, inp, until: str | None) -> None:
        """Read the writer's messages: those waiting (``until`` None) or up to ``until``'s reply."""
        while until is not None or _readable(inp.fileno()):
            kind, value = _recv(inp)
            if kind == "error":
                self._error = self._error or _rebuild_error(value)
            else:
                self._stats.update({k: v for k, v in value.items() if k != "request"})
                if value.get("request") == until:
                    return

    def _gone(self) -> None:
        """The writer process ended: say so once, with its exit status and last words."""
        try:
            code = self._proc.wait(timeout=10)
        except subprocess.TimeoutExpired:  # pragma: no cover - pipes closed, process alive
            self._proc.kill()
            code = self._proc.wait()
        if self._error is None:
            self._proc.errors.seek(0)
            last = [ln for ln in self._proc.errors.read().decode(errors="replace").splitlines() if ln.strip()]
            self._error = DataError(f"the take recorder's writer process ended (exit status {code})"
                                    + (f": {last[-1].strip()}" if last else ""))
        self._closed = True


# ------------------------------------------------------------ the writer process
#
# A message is a header (pickle length, number of out-of-band buffers, their lengths),
# a pickle (protocol 5) and the buffers: numpy arrays travel as their own bytes, so the
# loop's side neither copies nor holds the GIL over them.

_HEAD = struct.Struct("<QI")
_LEN = struct.Struct("<Q")


def _frame(obj: Any) -> list[memoryview]:
    bufs: list[pickle.PickleBuffer] = []
    data = pickle.dumps(obj, protocol=5, buffer_callback=bufs.append)
    raws = [b.raw() for b in bufs]
    head = _HEAD.pack(len(data), len(raws)) + b"".join(_LEN.pack(r.nbytes) for r in raws)
    return [memoryview(head), memoryview(data), *raws]


def _readable(fd: int) -> bool:
    import select

    return bool(select.select([fd], [], [], 0)[0])


def _grow_pipe(fd: int) -> None:
    """Let the pipe hold a few takes (Linux: up to ``fs.pipe-max-size``), so that the
    feeder seldom waits for a writer a little behind."""
    try:
        import fcntl

        with open("/proc/sys/fs/pipe-max-size") as f:
            size = min(int(f.read()), 8 << 20)
        fcntl.fcntl(fd, fcntl.F_SETPIPE_SZ, size)
    except (OSError, ValueError, AttributeError):  # pragma: no cover - not Linux, or not allowed
        pass


def _start_writer() -> subprocess.Popen:
    """``python -c`` running :func:`_writer_main` (a plain child: no ``multiprocessing``
    bootstrapping, so a script without a main guard can train), in a session of its own
    (the terminal's Ctrl-C goes to the loop's process only).  Its own stdout is moved
    to stderr before anything is imported; the replies have a descriptor of their own."""
    import sys
    import tempfile

    pkg_parent = str(Path(__file__).resolve().parent.parent)
    code = ("import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); "
            "fd = os.dup(1); os.dup2(2, 1); sys.path.insert(0, %r); "
            "from zrob_imrl.data import _writer_main; _writer_main(fd, %d)" % (pkg_parent, os.getpid()))
    errors = tempfile.TemporaryFile()   # its last words, read if it ends unexpectedly
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=errors, bufsize=0, close_fds=True, start_new_session=True)
    proc.errors = errors
    return proc


def _rebuild_error(value: tuple[bytes | None, str]) -> BaseException:
    """The writer's exception as the loop raises it: a ZRobError (a FileError names the
    file and the reason) as itself, anything else as a DataError."""
    blob, text = value
    if blob is not None:
        try:
            exc = pickle.loads(blob)
            if isinstance(exc, ZRobError):
                return exc
        except Exception:  # noqa: BLE001 - an exception that does not unpickle: its text
            pass
    return DataError(f"recording a take failed: {text}")


def _die_with_parent(parent: int) -> None:
    """SIGKILL this process when the thread that started it dies (Linux; its process
    dying included), and ignore Ctrl-C sent to it (the trainer closes the writer itself)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not Linux: the getppid check below
        pass
    if os.getppid() != parent:  # died before the prctl
        os._exit(0)


def _recv(f) -> Any:
    """The next message from the loop (``f`` a raw binary file), or EOFError."""
    def exact(n: int) -> bytearray:
        b, got = bytearray(n), 0
        view = memoryview(b)
        while got < n:
            k = f.readinto(view[got:])
            if not k:
                raise EOFError
            got += k
        return b

    n, k = _HEAD.unpack(exact(_HEAD.size))
    lengths = [_LEN.unpack(exact(_LEN.size))[0] for _ in range(k)]
    data = exact(n)
    return pickle.loads(data, buffers=[exact(m) for m in lengths])


def _send(fd: int, obj: Any) -> None:
    for part in _frame(obj):
        while part:
            part = part[os.write(fd, part):]


def _writer_main(fd: int, parent: int) -> None:
    """The writer process: read takes and requests from stdin, answer on ``fd``."""
    import sys

    _die_with_parent(parent)
    try:
        os.nice(10)   # the loop and the CAN streaming thread come first
    except (OSError, AttributeError):  # pragma: no cover - not allowed, or no nice()
        pass
    inp = sys.stdin.buffer.raw
    writer = None
    start = time.process_time()
    while True:
        try:
            kind, arg = _recv(inp)
        except EOFError:  # the loop's process is gone without closing: nothing more to do
            return
        if os.getppid() != parent:
            os._exit(0)
        try:
            if kind == "open":
                path, arms, audio = arg
                writer = _Writer(Path(path), arms, audio)
                start = time.process_time()
            elif kind == "take":
                writer.write(*arg)
            elif kind == "end":
                for sub in (TAKES, TELEMETRY):
                    compact_episode(Path(writer.path) / sub, arg)
        except BaseException as exc:  # noqa: BLE001 - handed to the loop at its next call
            try:
                blob = pickle.dumps(exc) if isinstance(exc, ZRobError) else None
            except Exception:  # noqa: BLE001
                blob = None
            _send(fd, ("error", (blob, f"{type(exc).__name__}: {exc}"[:2000])))
        if kind not in ("take", "open"):
            _send(fd, ("done", {"request": kind, "takes": writer.takes if writer else 0,
                                "writer_cpu": time.process_time() - start, "startup_cpu": start}))
        if kind == "close":
            return


class _Writer:
    """What the writer process does with a take (and :func:`compact_episode` at an episode's end)."""

    def __init__(self, path: Path, arms: list[str], audio: bool) -> None:
        self.path, self.audio = path, audio
        self.schema = takes_schema(arms)
        self.takes = 0

    def write(self, row: dict[str, Any], audio: np.ndarray | None, sr: int, t0: float, telemetry: Any) -> None:
        pa, _ = _pa()
        name = take_name(int(row["episode"]), int(row["step"]))
        if self.audio and audio is not None:
            from .audio.capture import save_audio

            row = dict(row, audio=f"{AUDIO}/{name}.flac")
            save_audio(self.path / row["audio"], audio, int(sr), t0=float(t0), durable=False)
        cols = {f.name: [row.get(f.name)] for f in self.schema}
        _write_part(pa.Table.from_pydict(cols, schema=self.schema), self.path / TAKES / PENDING / f"{name}{PART}")
        if telemetry is not None:
            table = telemetry_table(int(row["episode"]), int(row["step"]), telemetry)
            if table is not None:
                _write_part(table, self.path / TELEMETRY / PENDING / f"{name}{PART}")
        self.takes += 1


def compact_episode(root: Path, episode: int) -> Path | None:
    """``root/.pending/eNNNN_s*.arrow`` -> ``root/eNNNN.parquet`` (atomic), then drop them.

    Rerunning it after a crash between the two steps is safe: the merged file is made
    again from the pending ones.
    """
    pa, _ = _pa()
    parts = _pending_parts(root, f"e{episode:04d}_s*")
    if not parts:
        return None
    out = root / f"e{episode:04d}.parquet"
    _write_table(pa.concat_tables([_read_part(p) for p in parts], promote_options="default"), out)
    for p in parts:
        p.unlink()
    return out


def set_aside_after(run_path: str | Path, episode: int, step: int = 0) -> int:
    """On resume from a checkpoint taken after ``step`` takes of ``episode`` (both from 1;
    ``step`` 0 at an episode's start): the takes recorded after it are redone, so move
    their files into ``_interrupted/`` (kept, not read by default) and finish any
    compaction a crash cut short.  Returns how many takes were set aside."""
    run = Path(run_path)

    def covered(ep: int, st: int) -> bool:
        return ep < episode or (ep == episode and st <= step)

    def aside(p: Path, sub: str) -> None:
        dest = run / sub / INTERRUPTED / p.name
        dest.parent.mkdir(parents=True, exist_ok=True)
        p.replace(dest)

    moved = 0
    for sub in (TAKES, TELEMETRY):
        for p in sorted((run / sub).glob("e*.parquet")):
            if int(p.name[1:5]) >= episode:  # compacted, but the checkpoint after it was not written
                aside(p, sub)
        for p in _pending_parts(run / sub):
            ep, st = int(p.name[1:5]), int(p.name[7:10])
            if not covered(ep, st):
                aside(p, sub)
                moved += sub == TAKES
        finished = {int(p.name[1:5]) for p in _pending_parts(run / sub)} - {episode}
        for ep in sorted(finished):         # episodes the checkpoint covers whose compaction was cut short
            compact_episode(run / sub, ep)
    return moved


def read_takes(run_path: str | Path, pending: bool = True):
    """Every recorded take of a run as one pyarrow Table, in (episode, step) order.

    ``pending``: include the takes of the episode in progress (or cut short).  Use
    ``.to_pandas()`` for a DataFrame.
    """
    return _read(Path(run_path) / TAKES, pending)


def read_telemetry(run_path: str | Path, pending: bool = True):
    """Every recorded tick of a run's hardware takes (empty table for simulated runs)."""
    return _read(Path(run_path) / TELEMETRY, pending)


def _read(root: Path, pending: bool):
    pa, _ = _pa()
    files = sorted(root.glob("e*.parquet"))
    if pending:  # a crash between a compaction's rename and its clean-up leaves both: the merged file wins
        merged = {f.name[:5] for f in files}
        files += [f for f in _pending_parts(root) if f.name[:5] not in merged]
    if not files:
        if root.name == TAKES and not root.is_dir():
            raise DataError(f"{str(root.parent)!r} has no recorded takes ({TAKES}/ is missing)")
        return pa.table({})
    parts = [_read_part(f) for f in files]
    try:
        table = pa.concat_tables(parts, promote_options="default")
    except pa.ArrowException as exc:
        raise DataError(f"cannot read the takes under {str(root)!r}: {exc}") from None
    keys = ["episode", "step"]
    return table.sort_by([(k, "ascending") for k in keys]) if set(keys) <= set(table.column_names) else table


__all__ = ["DataError", "TakeRecorder", "compact_episode", "read_takes", "read_telemetry",
           "set_aside_after", "take_name", "takes_schema", "telemetry_table"]
