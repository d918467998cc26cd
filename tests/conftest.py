"""Shared fixtures: paths of the shipped data, a fresh default config."""

from __future__ import annotations

import sys
from pathlib import Path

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
