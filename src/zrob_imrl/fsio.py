"""File-system writes that are whole or absent, and file-system errors as :class:`FileError`.

Every file the package writes for a reader to pick up (run.json, best.json, config.yaml,
checkpoints, plots, WAVs, exported MIDI) goes through :func:`atomic_file`: the bytes go
to a hidden temporary file in the target's directory, which is flushed and ``fsync``-ed,
then ``os.replace``-d over the target (atomic on POSIX and Windows), then the directory
is ``fsync``-ed.  A crash or a full disk at any point leaves the old file or the new one,
never a mix, and the temporary file is removed.

An ``OSError`` from this work becomes a :class:`FileError` whose message names the path
and the reason (``cannot write 'x.png': Read-only file system``), so the CLI prints one
line and exits with status 2.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import BinaryIO, Iterator

from .errors import FileError


def reason(exc: OSError) -> str:
    """The human part of an OSError (``Read-only file system``), without errno and path."""
    return exc.strerror or str(exc) or type(exc).__name__


def file_error(exc: OSError, verb: str, path: str | os.PathLike) -> FileError:
    """``cannot <verb> '<path>': <reason>`` as a :class:`FileError`."""
    return FileError(f"cannot {verb} {str(path)!r}: {reason(exc)}")


def make_dir(path: str | os.PathLike) -> Path:
    """Create directory ``path`` and its parents (fine if it exists); :class:`FileError` if not possible."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        blocker = next((p for p in (path, *path.parents) if p.exists() and not p.is_dir()), path)
        why = "it exists as a file" if blocker == path else f"{str(blocker)!r} is a file"
        raise FileError(f"cannot create directory {str(path)!r}: {why}") from None
    except OSError as exc:
        raise file_error(exc, "create directory", path) from None
    return path


def read_text(path: str | os.PathLike) -> str:
    """The text of ``path``; :class:`FileError` naming the path if it cannot be read."""
    try:
        return Path(path).read_text()
    except (OSError, UnicodeDecodeError) as exc:
        why = reason(exc) if isinstance(exc, OSError) else "not a text file"
        raise FileError(f"cannot read {str(path)!r}: {why}") from None


def _new_file_mode(target: Path) -> int:
    """The mode a plain ``open(target, "w")`` would give: the target's own, else 0o666 minus umask."""
    try:
        return target.stat().st_mode & 0o7777
    except OSError:
        return 0o666 & ~_umask()


def _umask() -> int:
    """The process umask, read without changing it where /proc allows (no race with threads)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextmanager
def atomic_file(path: str | os.PathLike, durable: bool = True) -> Iterator[BinaryIO]:
    """A binary file object whose bytes replace ``path`` when the block ends without error.

    Parent directories are created.  If the block raises, ``path`` is left as it was and the
    temporary file is removed; an ``OSError`` is raised as :class:`FileError`.  A symlink
    at ``path`` is followed (its target is replaced, the link stays).  ``durable=False``
    skips the two fsyncs: the file is still whole or absent after a process is killed
    (the rename is atomic), but a power cut may lose it; the caller makes it durable
    later (:func:`fsync_path`), as the take recorder does once per episode.
    """
    path = Path(path)
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    directory = target.parent if str(target.parent) else Path(".")
    make_dir(directory)
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as exc:
        raise file_error(exc, "write", path) from None
    f = os.fdopen(fd, "w+b")
    try:
        try:
            os.fchmod(fd, _new_file_mode(target))
        except (AttributeError, OSError):  # no fchmod on Windows
            pass
        yield f  # type: ignore[misc]
        f.flush()
        if durable:
            os.fsync(fd)
        f.close()
        os.replace(tmp, target)
    except BaseException as exc:
        try:
            f.close()
        except OSError:
            pass
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError) and not isinstance(exc, FileError):
            raise file_error(exc, "write", path) from None
        raise
    if durable:
        _fsync_dir(directory)


def fsync_path(path: str | os.PathLike) -> None:
    """Make a file written with ``atomic_file(durable=False)`` (or a directory) durable."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError as exc:
        if Path(path).is_dir():  # e.g. Windows: directories cannot be opened
            return
        raise file_error(exc, "write", path) from None
    try:
        os.fsync(fd)
    except OSError as exc:
        if not Path(path).is_dir():
            raise file_error(exc, "write", path) from None
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_file`)."""
    with atomic_file(path) as f:
        f.write(data)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (see :func:`atomic_file`)."""
    atomic_write_bytes(path, text.encode("utf-8"))


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # e.g. Windows: directories cannot be opened; replace is durable there
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


__all__ = ["FileError", "atomic_file", "atomic_write_bytes", "atomic_write_text", "file_error",
           "make_dir", "read_text", "reason"]
