"""Every take of a run, recorded as a dataset: Parquet tables and FLAC audio.

A run on the real arms is the most expensive data the project sees; what was
commanded, heard, detected and rewarded is needed later to re-score takes with a better
onset detector, to fit the simulator to the rig and to show what happened.  Under a run
directory (``docs/data.md`` has the schema)::

    takes/e0001.parquet          one row per take of episode 1 (written when the episode ends)
    takes/.pending/e0002_s003.parquet   takes of the episode in progress, one file each
    telemetry/e0001.parquet      hardware takes: one row per tick and arm
    audio/e0001_s001.flac        what the microphone heard, pattern time of sample 0 inside

``pandas.read_parquet(RUN / "takes")`` (or DuckDB, polars) reads the finished episodes:
readers skip names that start with ``.`` or ``_``.  :func:`read_takes` adds the
episode in progress.  Every file is written to a temporary name and renamed, so a
SIGKILL at any point leaves every earlier take readable (a take's own files are fsynced
once per episode, when the episode is merged, before the checkpoint); takes recorded after the
run's last checkpoint are moved to ``takes/_interrupted/`` when the run resumes (they
are redone), never deleted.

:class:`TakeRecorder` writes on a thread of its own: the training loop hands a take
over (a queue put) and goes on; :meth:`TakeRecorder.flush` waits for the disk (the
trainer calls it before each checkpoint, so a checkpoint never covers a take that is
not on disk).
"""

from __future__ import annotations

import queue
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from .errors import ZRobError

TAKES, TELEMETRY, AUDIO = "takes", "telemetry", "audio"
PENDING, INTERRUPTED = ".pending", "_interrupted"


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


def _write_table(table, path: Path, durable: bool = True) -> None:
    """Atomically (``fsio.atomic_file``): whole or absent, an OSError as FileError."""
    from .fsio import atomic_file

    _, pq = _pa()
    with atomic_file(path, durable) as f:   # creates the directory
        pq.write_table(table, f)


@dataclass
class _Item:
    name: str
    row: dict[str, Any]
    audio: np.ndarray | None
    sr: int
    t0: float
    telemetry: Any


class TakeRecorder:
    """Writes each take of a run (row, FLAC audio, telemetry) on its own thread."""

    def __init__(self, run_path: str | Path, arms: Iterable[str], audio: bool = True) -> None:
        self.path = Path(run_path)
        self.schema = takes_schema(list(arms))
        self.audio = audio
        self._queue: queue.Queue[_Item | None] = queue.Queue()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="zrob-recorder", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------ the loop side

    def add(self, row: dict[str, Any], audio: np.ndarray | None = None, sr: int = 0, t0: float = 0.0,
            telemetry: Any = None) -> None:
        """Hand one take over (returns at once); ``row`` holds the schema's columns."""
        self._raise()
        name = take_name(int(row["episode"]), int(row["step"]))
        if self.audio and audio is not None:
            row = dict(row, audio=f"{AUDIO}/{name}.flac")
        self._queue.put(_Item(name, row, None if audio is None else np.array(audio, np.float32, copy=True),
                              int(sr), float(t0), telemetry))

    def flush(self) -> None:
        """Wait until every take handed over is on disk; raise what the writer hit."""
        self._queue.join()
        self._raise()

    def end_episode(self, episode: int) -> None:
        """Make the episode durable: fsync its FLAC files, merge its pending rows into
        ``takes/eNNNN.parquet`` (and telemetry), fsynced.  A take's own files are written
        without fsync (whole or absent after a kill; one sync per episode for a power cut)."""
        from .fsio import fsync_path

        self.flush()
        audio = sorted((self.path / AUDIO).glob(f"e{episode:04d}_s*.flac")) if self.audio else []
        for p in audio:
            fsync_path(p)
        if audio:
            fsync_path(self.path / AUDIO)
        for sub in (TAKES, TELEMETRY):
            compact_episode(self.path / sub, episode)

    def close(self) -> None:
        self._queue.put(None)
        self._thread.join(timeout=60)
        self._raise()

    def _raise(self) -> None:
        if self._error is not None:
            exc, self._error = self._error, None
            if isinstance(exc, ZRobError):  # a FileError already names the file and the reason
                raise exc
            raise DataError(f"recording a take failed: {type(exc).__name__}: {exc}") from exc

    # ---------------------------------------------------------- the writer side

    def _work(self) -> None:
        while True:
            item = self._queue.get()
            try:
                if item is None:
                    return
                if self._error is None:
                    self._write(item)
            except BaseException as exc:  # noqa: BLE001 - handed to the loop at its next call
                self._error = exc
            finally:
                self._queue.task_done()

    def _write(self, item: _Item) -> None:
        pa, _ = _pa()
        if self.audio and item.audio is not None:
            from .audio.capture import save_audio

            save_audio(self.path / item.row["audio"], item.audio, item.sr, t0=item.t0, durable=False)
        row = {f.name: [item.row.get(f.name)] for f in self.schema}
        _write_table(pa.Table.from_pydict(row, schema=self.schema),
                     self.path / TAKES / PENDING / f"{item.name}.parquet", durable=False)
        if item.telemetry is not None:
            table = telemetry_table(int(item.row["episode"]), int(item.row["step"]), item.telemetry)
            if table is not None:
                _write_table(table, self.path / TELEMETRY / PENDING / f"{item.name}.parquet", durable=False)


def compact_episode(root: Path, episode: int) -> Path | None:
    """``root/.pending/eNNNN_s*.parquet`` -> ``root/eNNNN.parquet`` (atomic), then drop them.

    Rerunning it after a crash between the two steps is safe: the merged file is made
    again from the pending ones.
    """
    _, pq = _pa()
    import pyarrow as pa

    parts = sorted((root / PENDING).glob(f"e{episode:04d}_s*.parquet"))
    if not parts:
        return None
    out = root / f"e{episode:04d}.parquet"
    _write_table(pa.concat_tables([pq.read_table(p) for p in parts]), out)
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
        for p in sorted((run / sub / PENDING).glob("e*_s*.parquet")):
            ep, st = int(p.name[1:5]), int(p.name[7:10])
            if not covered(ep, st):
                aside(p, sub)
                moved += sub == TAKES
        finished = {int(p.name[1:5]) for p in (run / sub / PENDING).glob("e*_s*.parquet")} - {episode}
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
    pa, pq = _pa()
    files = sorted(root.glob("e*.parquet"))
    if pending:  # a crash between a compaction's rename and its clean-up leaves both: the merged file wins
        merged = {f.name[:5] for f in files}
        files += [f for f in sorted((root / PENDING).glob("e*_s*.parquet")) if f.name[:5] not in merged]
    if not files:
        if root.name == TAKES and not root.is_dir():
            raise DataError(f"{str(root.parent)!r} has no recorded takes ({TAKES}/ is missing)")
        return pa.table({})
    try:
        table = pa.concat_tables([pq.read_table(f) for f in files], promote_options="default")
    except (OSError, pa.ArrowInvalid) as exc:
        raise DataError(f"cannot read the takes under {str(root)!r}: {exc}") from None
    keys = ["episode", "step"]
    return table.sort_by([(k, "ascending") for k in keys]) if set(keys) <= set(table.column_names) else table


__all__ = ["DataError", "TakeRecorder", "compact_episode", "read_takes", "read_telemetry",
           "set_aside_after", "take_name", "takes_schema", "telemetry_table"]
