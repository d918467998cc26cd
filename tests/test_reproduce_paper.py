"""The paper-reproduction script's double-stroke metric (``benchmarks/reproduce_paper.py``)."""

import runpy
from pathlib import Path

import numpy as np

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "reproduce_paper.py"
multi_strokes = runpy.run_path(str(SCRIPT))["multi_strokes"]
NOTES = np.array([0.0, 0.125, 0.25])


def test_a_next_note_played_early_is_not_a_double_stroke():
    # every note matched, the second and third strokes 13 and 15 ms early: nothing extra
    onsets = np.array([0.0, 0.112, 0.235])
    assert multi_strokes(onsets, [(0, 0), (1, 1), (2, 2)], NOTES) == 0


def test_extra_onsets_after_a_note_are_double_strokes():
    # a rebound 40 ms after the first note, one 60 ms after the last, and an extra onset
    # 8 ms before the second note (not a rebound: it is that note's flam)
    onsets = np.array([0.0, 0.040, 0.117, 0.125, 0.25, 0.31])
    assert multi_strokes(onsets, [(0, 0), (1, 3), (2, 4)], NOTES) == 2
    # a rebound 130 ms after a note is too late to count
    assert multi_strokes(np.array([0.0, 0.13]), [(0, 0)], NOTES[:1]) == 0
