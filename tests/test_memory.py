"""The process keeps the memory a take frees for the next take (``zrob_imrl.memory``)."""

from __future__ import annotations

import platform
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc",
                                reason="the thresholds are glibc's")


def _faults(script: str, *args: str) -> float:
    """Run ``script`` in a fresh interpreter; the number it prints (page faults)."""
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(script), *args], capture_output=True, text=True,
                         cwd=ROOT, check=True, timeout=600)
    return float(out.stdout.split()[-1])


ROUNDS = """
    import resource, sys
    import numpy as np
    from zrob_imrl.memory import hold_freed_memory
    if sys.argv[1] == "hold":
        assert hold_freed_memory()
    def take():  # what a take does to the heap: a few megabytes allocated, written and freed
        arrays = [np.ones(1 << 18) for _ in range(20)]
        del arrays
    for _ in range(3):
        take()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(10):
        take()
    print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 10)
"""


def test_freed_blocks_stay_in_the_heap_for_the_next_take():
    default = _faults(ROUNDS, "default")
    if default < 1000:  # pragma: no cover - another glibc that keeps them anyway
        pytest.skip(f"this C library keeps the blocks by default ({default:.0f} faults a round)")
    held = _faults(ROUNDS, "hold")
    assert held < 50, (default, held)   # 40 MB a round: about 10 000 pages faulted again without it


def test_a_training_loop_does_not_fault_its_pages_in_again_every_take(tmp_path):
    # the detector's arrays in a training run: about 700 page faults a take with glibc's own
    # thresholds (docs/performance.md), none once Trainer.train has set them
    held = _faults(f"""
        import resource
        import zrob_imrl.train as train_mod
        step = train_mod.Trainer._one_step
        seen = []
        def counted(self, *a, **k):
            r0 = resource.getrusage(resource.RUSAGE_THREAD).ru_minflt
            out = step(self, *a, **k)
            seen.append(resource.getrusage(resource.RUSAGE_THREAD).ru_minflt - r0)
            return out
        train_mod.Trainer._one_step = counted
        train_mod.train(midi="midi/straight_eighths.mid", intrinsic=True, episodes=4, steps=10, seed=0, quiet=True,
                        overrides=["train.runs_dir={tmp_path}", "train.record=false"])
        print(sum(seen[10:]) / len(seen[10:]))
    """)
    assert held < 20
