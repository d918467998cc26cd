"""The package's own exception types.

Everything a user can cause (a bad file, a bad value, a missing device) raises a
subclass of :class:`ZRobError`; the CLI prints its message on one line and exits with
status 2.  Hardware faults raise :class:`DriverError` after the motors were commanded safe.
"""

from __future__ import annotations


class ZRobError(Exception):
    """Base class of every error the package raises on purpose."""


class ConfigError(ZRobError, ValueError):
    """A config file, key or value is invalid."""


class MidiError(ZRobError, ValueError):
    """A MIDI file cannot be read or cannot be played by the arms."""


class ZRobWarning(UserWarning):
    """Base class of the package's warnings: something a user may want to fix, that still runs."""


class MidiWarning(ZRobWarning):
    """A MIDI file loads, but the arms may not play all of it (``docs/midi.md``)."""


class TrajectoryError(ZRobError, ValueError):
    """A trajectory parameter is outside Table 1, or a plan is not playable."""


class SimError(ZRobError):
    """The simulator was given inputs it cannot honour."""


class AudioError(ZRobError):
    """Audio could not be read, recorded or analysed."""


class DriverError(ZRobError):
    """A hardware fault; raised after the motors were commanded safe."""


class NotAvailableError(ZRobError):
    """A command or feature that this version does not provide yet."""


class FileError(ZRobError, OSError):
    """A file or directory cannot be read, written or created (read-only, full, not a directory).

    Also an ``OSError``, so code that caught the raw error keeps working.
    """
