"""An ALSA ``file`` PCM as a microphone: a test's signal played to PortAudio, no sound card.

The asoundrc under ``home`` defines ``zrobtest``, whose capture side reads ``signal`` (raw
float32) over ALSA's ``null`` device; a process started with ``HOME=home`` opens it through
the real PortAudio/ALSA path.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np


def write_asoundrc(home: Path, signal) -> Path:
    """``home/.asoundrc`` with the ``zrobtest`` PCM reading ``signal``; returns ``home``."""
    raw = home / "in.raw"
    np.asarray(signal, dtype="<f4").tofile(raw)
    (home / ".asoundrc").write_text(textwrap.dedent(f"""
        pcm.zrobtest {{
            type file
            slave.pcm "null"
            file "/dev/null"
            infile "{raw}"
            format "raw"
            hint {{ show on description "zrob test input" }}
        }}
    """))
    return home
