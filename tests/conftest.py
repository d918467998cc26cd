"""Shared fixtures: paths of the shipped data, a fresh default config; system packages.

A test that needs a system library marks itself ``@pytest.mark.needs("portaudio")``
(names in ``SYSTEM``).  Where the library is missing the test is skipped with the
Debian package that provides it (``bash scripts/system-deps.sh`` installs them all), except
under CI (``CI`` set), where a missing library fails the test: CI runs every test.
"""

from __future__ import annotations

import ctypes.util
import os
import shutil
import sys
from pathlib import Path
from typing import Callable

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests/midibytes.py


@pytest.fixture
def root() -> Path:
    return ROOT


@pytest.fixture
def cfg():
    from zrob_imrl import load_config

    return load_config()


#: what a test can need: name -> (Debian package, is it present?)
SYSTEM: dict[str, tuple[str, Callable[[], bool]]] = {
    "portaudio": ("libportaudio2", lambda: ctypes.util.find_library("portaudio") is not None),
    "hydrogen": ("hydrogen-drumkits", lambda: Path("/usr/share/hydrogen/data/drumkits").is_dir()),
    "make": ("make", lambda: shutil.which("make") is not None),
}


def pytest_configure(config) -> None:
    config.addinivalue_line("markers", "needs(name): the test needs a system package (conftest.SYSTEM)")


def missing_system(name: str) -> str | None:
    """None when ``name`` is present, else the reason a test that needs it cannot run."""
    package, present = SYSTEM[name]
    if present():
        return None
    return f"needs the system package {package} (install it with: bash scripts/system-deps.sh)"


def require_system(name: str) -> None:
    """Skip (or, under CI, fail) the running test when ``name`` is missing."""
    reason = missing_system(name)
    if reason is None:
        return
    if os.environ.get("CI"):
        pytest.fail(f"CI runs every test: {reason}")
    pytest.skip(reason)


def pytest_runtest_setup(item) -> None:
    for mark in item.iter_markers("needs"):
        for name in mark.args:
            require_system(name)
